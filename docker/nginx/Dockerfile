# nginx in front of the replicas (Debian's nginx; the configuration is docker/nginx.conf).
# Build context: the repository root.
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends nginx \
    && rm -rf /var/lib/apt/lists/* /etc/nginx/sites-enabled/*
COPY docker/nginx.conf /etc/nginx/nginx.conf
# Replica discovery: the entrypoint writes the upstream's servers (/tmp/nginx-upstreams.conf) and
# keeps them current while nginx runs (docker/nginx/upstreams.sh; WG_UPSTREAM_* configure it).
COPY docker/nginx/upstreams.sh /usr/local/bin/nginx-upstreams
COPY docker/nginx/entrypoint.sh /usr/local/bin/nginx-entrypoint
USER 33:33
EXPOSE 8080
STOPSIGNAL SIGQUIT
HEALTHCHECK --interval=10s --timeout=3s --retries=3 CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080"]
ENTRYPOINT ["nginx-entrypoint"]
CMD ["nginx", "-g", "daemon off;"]
