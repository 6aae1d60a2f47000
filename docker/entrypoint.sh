#!/bin/sh
# Container entrypoint: put the numba kernels compiled at build time where numba can use them (its
# cache directory must be writable, and the root filesystem may be read-only), then run `worldgen`.
set -eu
src=/opt/numba-cache
if [ -n "${NUMBA_CACHE_DIR:-}" ] && [ "$NUMBA_CACHE_DIR" != "$src" ] && [ -d "$src" ]; then
  if mkdir -p "$NUMBA_CACHE_DIR" 2>/dev/null && [ -w "$NUMBA_CACHE_DIR" ]; then
    cp -a "$src/." "$NUMBA_CACHE_DIR/"
  else
    echo "worldgen-entrypoint: NUMBA_CACHE_DIR=$NUMBA_CACHE_DIR is not writable (mount a tmpfs at /tmp)" >&2
    exit 1
  fi
fi
exec worldgen "$@"
