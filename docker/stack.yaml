# The same deployment on Docker Swarm (multi-host): `docker stack deploy`.
#
#   docker swarm init --advertise-addr <this host>
#   docker stack deploy --resolve-image never -c docker/stack.yaml worldgen
#   docker service scale worldgen_worldgen=6
#   docker stack rm worldgen
#
# Every service uses endpoint_mode: dnsrr (DNS round robin, no virtual IP): swarm's VIP load
# balancing and its ingress routing mesh need IPVS, which some kernels (this machine's) lack. The
# nginx image's watcher looks tasks.worldgen up on Docker's DNS every second and reloads nginx with
# the tasks' addresses when they change (docker/nginx/upstreams.sh), and nginx spreads requests over
# them, so tasks that are added, moved or replaced are picked up. nginx's port is
# published in mode: host on the nodes that run it (swarm cannot bind it to one address: firewall
# it, or put a load balancer / CDN in front). On several hosts the images must come from a registry
# every node can pull from (set WORLDGEN_IMAGE, NGINX_IMAGE, REDIS_IMAGE). The secrets (Redis's
# password, the replicas' MAC key) are read from WORLDGEN_SECRETS (default ./secrets/dev: published
# development values, never for production) into swarm secrets; see docs/deploy.md.
version: "3.8"

services:
  worldgen:
    image: ${WORLDGEN_IMAGE:-voxel-worldgen:latest}
    environment:
      WORLDGEN_REDIS_URL: redis://redis:6379/0
      WORLDGEN_REDIS_PASSWORD_FILE: /run/secrets/redis_password
      WORLDGEN_REDIS_MAC_KEY_FILE: /run/secrets/redis_mac_key
      # Trust X-Forwarded-For only from the backend network (nginx overwrites it with the address
      # that connected to it); anything else that reaches a replica is counted as itself.
      WORLDGEN_FORWARDED_ALLOW_IPS: ${WORLDGEN_SUBNET:-10.86.0.0/20}
      WORLDGEN_WORKERS: "1"
      WORLDGEN_CACHE_BYTES: "268435456"
      WORLDGEN_LOG_LEVEL: warning
    read_only: true
    volumes:
      - type: tmpfs
        target: /tmp
        tmpfs:
          size: 268435456
    cap_drop: [ALL]
    secrets: [redis_password, redis_mac_key]
    networks: [backend]
    deploy:
      replicas: 2
      endpoint_mode: dnsrr
      restart_policy:
        condition: any
        delay: 1s
      update_config:
        parallelism: 1
        order: start-first
      resources:
        limits:
          cpus: "1.0"
          memory: 1g

  redis:
    image: ${REDIS_IMAGE:-voxel-worldgen-redis:latest}
    read_only: true
    volumes:
      - type: tmpfs
        target: /tmp
        tmpfs:
          size: 16777216
    cap_drop: [ALL]
    secrets: [redis_password]  # the image's entrypoint refuses to start without it
    networks: [backend]
    deploy:
      replicas: 1
      endpoint_mode: dnsrr
      resources:
        limits:
          memory: 768m

  nginx:
    image: ${NGINX_IMAGE:-voxel-worldgen-nginx:latest}
    ports:
      - target: 8080
        published: ${WORLDGEN_HTTP_PORT:-8080}
        protocol: tcp
        mode: host
    configs:
      - source: nginx_conf
        target: /etc/nginx/nginx.conf
    read_only: true
    volumes:
      - type: tmpfs   # pid, temp files and the proxy cache (max_size 1800m)
        target: /tmp
        tmpfs:
          size: 2306867200
    cap_drop: [ALL]
    networks: [backend]
    deploy:
      replicas: 1
      endpoint_mode: dnsrr

configs:
  nginx_conf:
    file: ./nginx.conf

secrets:
  redis_password:
    file: ${WORLDGEN_SECRETS:-./secrets/dev}/redis_password
  redis_mac_key:
    file: ${WORLDGEN_SECRETS:-./secrets/dev}/redis_mac_key

networks:
  backend:
    driver: overlay
    # A fixed subnet, so that the replicas can trust exactly this network's X-Forwarded-For
    # (WORLDGEN_FORWARDED_ALLOW_IPS above). Set WORLDGEN_SUBNET if it overlaps one in use.
    ipam:
      config:
        - subnet: ${WORLDGEN_SUBNET:-10.86.0.0/20}
