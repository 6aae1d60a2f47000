# The service as stateless replicas behind nginx, with Redis as their shared second-level cache.
#
#   scripts/docker-build [--base IMAGE]                       # the three images
#   docker-compose -f docker/compose.yaml up -d               # http://127.0.0.1:8080
#   docker-compose -f docker/compose.yaml up -d --scale worldgen=4
#   docker-compose -f docker/compose.yaml down
#
# Variables: WORLDGEN_HTTP_PORT (8080), WORLDGEN_BIND (127.0.0.1; 0.0.0.0 to serve other hosts),
# WORLDGEN_IMAGE / NGINX_IMAGE / REDIS_IMAGE (the tags scripts/docker-build makes), BASE_IMAGE for
# `docker-compose build`. Every container runs as a non-root user on a read-only root filesystem.
# WORLDGEN_SECRETS: the directory of the secrets (redis_password, redis_mac_key); the default,
# ./secrets/dev, holds published development values: never use them beyond this machine.
# See docs/deploy.md.
version: "2.4"

services:
  worldgen:
    image: ${WORLDGEN_IMAGE:-voxel-worldgen:latest}
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}
    scale: 2
    environment:
      WORLDGEN_REDIS_URL: redis://redis:6379/0
      WORLDGEN_REDIS_PASSWORD_FILE: /run/secrets/redis_password
      WORLDGEN_REDIS_MAC_KEY_FILE: /run/secrets/redis_mac_key
      # Trust X-Forwarded-For only from the stack's own network (nginx overwrites it with the address
      # that connected to it); anything else that reaches a replica is counted as itself.
      WORLDGEN_FORWARDED_ALLOW_IPS: ${WORLDGEN_SUBNET:-172.30.86.0/24}
      WORLDGEN_WORKERS: "1"
      WORLDGEN_CACHE_BYTES: "268435456"
      WORLDGEN_LOG_LEVEL: warning
    read_only: true
    tmpfs:
      - /tmp:size=256m
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    cpus: 1.0
    mem_limit: 1g
    restart: unless-stopped
    secrets: [redis_password, redis_mac_key]
    networks:
      default:
        # nginx's watcher resolves tasks.worldgen (the name swarm gives a service's tasks)
        aliases: [tasks.worldgen]

  nginx:
    image: ${NGINX_IMAGE:-voxel-worldgen-nginx:latest}
    build:
      context: ..
      dockerfile: docker/nginx/Dockerfile
      args:
        BASE_IMAGE: ${NGINX_BASE_IMAGE:-debian:bookworm-slim}
    ports:
      - "${WORLDGEN_BIND:-127.0.0.1}:${WORLDGEN_HTTP_PORT:-8080}:8080"
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
    read_only: true
    tmpfs:
      - /tmp:size=2200m   # pid, temp files and the proxy cache (max_size 1800m)
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    restart: unless-stopped
    depends_on: [worldgen]

  redis:
    image: ${REDIS_IMAGE:-voxel-worldgen-redis:latest}
    build:
      context: ..
      dockerfile: docker/redis/Dockerfile
      args:
        BASE_IMAGE: ${NGINX_BASE_IMAGE:-debian:bookworm-slim}
    read_only: true
    tmpfs:
      - /tmp:size=16m
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    mem_limit: 768m
    restart: unless-stopped
    secrets: [redis_password]  # the image's entrypoint refuses to start without it

secrets:
  # Redis's password (requirepass) and the key the replicas sign their Redis values with: files of
  # one line. Generate your own: docs/deploy.md, "Securing Redis".
  redis_password:
    file: ${WORLDGEN_SECRETS:-./secrets/dev}/redis_password
  redis_mac_key:
    file: ${WORLDGEN_SECRETS:-./secrets/dev}/redis_mac_key

networks:
  default:
    # A fixed subnet, so that the replicas can trust exactly this network's X-Forwarded-For
    # (WORLDGEN_FORWARDED_ALLOW_IPS above). Set WORLDGEN_SUBNET if it overlaps one of the host's.
    ipam:
      config:
        - subnet: ${WORLDGEN_SUBNET:-172.30.86.0/24}
