#!/bin/sh
# The nginx image's entrypoint: write the replicas' upstream file from one lookup, keep it current
# in the background (nginx-upstreams, docker/nginx/upstreams.sh), then exec nginx (the command) as
# the container's main process, so that its stop signal and exit are the container's.
set -eu
nginx-upstreams once
nginx-upstreams watch &
exec "$@"
