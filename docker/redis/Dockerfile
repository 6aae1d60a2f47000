# Redis as the replicas' shared second-level cache (Debian's redis-server). Nothing is persisted:
# every entry can be rebuilt, so the server runs with no snapshots and an LRU memory cap.
#
# It never runs without a password: the entrypoint reads it from $REDIS_PASSWORD_FILE (a compose,
# swarm or Kubernetes secret mounted at /run/secrets/redis_password) and refuses to start without
# one. The password goes into a config file on the /tmp tmpfs (mode 600), never into the command
# line (where `ps` would show it); protected mode stays on. The arguments (CMD, or Kubernetes
# `args`) are redis-server options. The health check authenticates through REDISCLI_AUTH.
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}
# hadolint ignore=DL3008
RUN useradd --system --uid 10002 --user-group --home-dir /var/lib/redis --shell /usr/sbin/nologin redis \
    && apt-get update \
    && apt-get install -y --no-install-recommends redis-server \
    && rm -rf /var/lib/apt/lists/*
USER 10002:10002
WORKDIR /tmp
EXPOSE 6379
HEALTHCHECK --interval=10s --timeout=3s --retries=3 CMD ["sh", "-c", \
    "REDISCLI_AUTH=\"$(cat \"${REDIS_PASSWORD_FILE:-/run/secrets/redis_password}\")\" redis-cli ping | grep -qx PONG"]
ENTRYPOINT ["sh", "-c", \
    "set -eu; f=${REDIS_PASSWORD_FILE:-/run/secrets/redis_password}; if [ ! -s \"$f\" ]; then echo \"redis: no password in $f (mount the redis_password secret): refusing to start\" >&2; exit 64; fi; pw=$(cat \"$f\"); case $pw in ''|REPLACE-ME*|*[!A-Za-z0-9._~+=-]*) echo \"redis: the password in $f must be a real one (not empty, not the REPLACE-ME placeholder) and may only use A-Z a-z 0-9 . _ ~ + = -\" >&2; exit 64;; esac; conf=${TMPDIR:-/tmp}/redis-auth.conf; umask 077; printf 'requirepass %s\\n' \"$pw\" > \"$conf\"; exec redis-server \"$conf\" \"$@\"", \
    "redis-server"]
CMD ["--bind", "0.0.0.0", "--protected-mode", "yes", "--save", "", "--appendonly", "no", \
     "--maxmemory", "512mb", "--maxmemory-policy", "allkeys-lru", "--dir", "/tmp"]
