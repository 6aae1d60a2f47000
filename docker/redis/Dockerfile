# Redis as the replicas' shared second-level cache (Debian's redis-server). Nothing is persisted:
# every entry can be rebuilt, so the server runs with no snapshots and an LRU memory cap.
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
HEALTHCHECK --interval=10s --timeout=3s --retries=3 CMD ["redis-cli", "ping"]
CMD ["redis-server", "--bind", "0.0.0.0", "--protected-mode", "no", "--save", "", "--appendonly", "no", \
     "--maxmemory", "512mb", "--maxmemory-policy", "allkeys-lru", "--dir", "/tmp"]
