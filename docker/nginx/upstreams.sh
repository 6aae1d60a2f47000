#!/bin/sh
# Replica discovery for nginx (docker/nginx.conf's `upstream worldgen`). nginx 1.22 resolves an
# upstream block's servers only when it loads its configuration, so this keeps them current: it
# looks the replicas up, writes one `server` line per address to the file the upstream includes,
# and reloads nginx (gracefully: requests in progress finish on the old workers) when the set
# changes. Installed in the nginx image as nginx-upstreams and started by its entrypoint.
#
#   nginx-upstreams once    one lookup, write the file (before nginx starts: no reload)
#   nginx-upstreams watch   a lookup every WG_UPSTREAM_INTERVAL s; rewrite and reload on a change;
#                           ends when the process that started it (nginx, after the entrypoint's
#                           exec) has gone
#
# Environment (default):
#   WG_UPSTREAM_NAME      the name to look up (tasks.worldgen: every swarm task, every compose
#                         container through its network alias)
#   WG_UPSTREAM_PORT      the replicas' port (8000)
#   WG_UPSTREAM_FILE      the file the upstream includes (/tmp/nginx-upstreams.conf)
#   WG_UPSTREAM_INTERVAL  seconds between lookups (1)
#   WG_UPSTREAM_RESOLVE   the lookup: a shell command printing lines whose first field is an IPv4
#                         address (getent ahostsv4 NAME); tests feed it addresses from a file
#   WG_UPSTREAM_RELOAD    the reload command (nginx -q -e stderr -s reload)
#
# A lookup that finds nothing keeps the servers nginx has (a DNS hiccup must not take every replica
# out; dead ones are retried past per request, docker/nginx.conf); until one resolves, the file
# holds a single server marked down, so nginx answers 502 at once.
set -u

name=${WG_UPSTREAM_NAME:-tasks.worldgen}
port=${WG_UPSTREAM_PORT:-8000}
file=${WG_UPSTREAM_FILE:-/tmp/nginx-upstreams.conf}
interval=${WG_UPSTREAM_INTERVAL:-1}
resolve=${WG_UPSTREAM_RESOLVE:-getent ahostsv4 $name}
reload=${WG_UPSTREAM_RELOAD:-nginx -q -e stderr -s reload}

log() { echo "nginx-upstreams: $*" >&2; }

# The addresses found now: IPv4 only, each once, sorted (the same set always makes the same file).
lookup() {
    sh -c "$resolve" 2>/dev/null | while read -r addr _; do
        case $addr in
            *[!0-9.]* | "") ;;
            *.*.*.*) echo "$addr" ;;
        esac
    done | LC_ALL=C sort -u
}

# The file's text for the addresses given as arguments.
render() {
    echo "# nginx-upstreams: $name (rewritten when that changes; do not edit)"
    [ $# -gt 0 ] || echo "server 127.0.0.1:$port down;  # nothing resolves yet: 502 at once"
    for addr; do
        echo "server $addr:$port max_fails=0;"
    done
}

# Replace the file in one rename: nginx may read it at any moment.
write() {
    printf '%s\n' "$1" >"$file.tmp" && mv -f "$file.tmp" "$file"
}

case ${1:-} in
    once)
        # shellcheck disable=SC2046  # one argument per address
        write "$(render $(lookup))"
        ;;
    watch)
        current=$(cat "$file" 2>/dev/null || true)
        placeholder=$(render)
        kept=""
        while kill -0 "$PPID" 2>/dev/null; do
            addrs=$(lookup)
            if [ -z "$addrs" ] && [ -n "$current" ] && [ "$current" != "$placeholder" ]; then
                [ -n "$kept" ] || log "$name resolves to nothing: keeping the servers nginx has"
                kept=1
            else
                kept=""
                # shellcheck disable=SC2086  # one argument per address
                new=$(render $addrs)
                if [ "$new" != "$current" ]; then
                    if write "$new" && sh -c "$reload"; then
                        current=$new
                        log "servers now:" $addrs
                    else
                        log "could not write $file or reload nginx; trying again"
                    fi
                fi
            fi
            sleep "$interval"
        done
        ;;
    *)
        echo "usage: $0 once|watch" >&2
        exit 2
        ;;
esac
