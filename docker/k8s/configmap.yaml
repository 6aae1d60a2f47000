# Settings of the service (WORLDGEN_* variables, docs/server.md), read by the Deployment.
apiVersion: v1
kind: ConfigMap
metadata:
  name: worldgen
  labels: {app.kubernetes.io/name: worldgen, app.kubernetes.io/part-of: voxel-worldgen}
data:
  WORLDGEN_HOST: "0.0.0.0"
  WORLDGEN_PORT: "8000"
  # Only the proxy in front (nginx with docker/nginx.conf, or the Ingress controller) may name the
  # client in X-Forwarded-For, and it must overwrite that header, not append to it. Set this to the
  # pod CIDR (or addresses) of those proxy pods; 10.244.0.0/16 is kubeadm/flannel's and kind's
  # default pod network. Never "*": a client could then pick its own address.
  WORLDGEN_FORWARDED_ALLOW_IPS: "10.244.0.0/16"
  WORLDGEN_WORKERS: "1"            # one pool process per pod: scale out with pods (HPA), 1 CPU each
  WORLDGEN_CACHE_BYTES: "268435456"
  WORLDGEN_REDIS_URL: "redis://worldgen-redis:6379/0"
  WORLDGEN_REDIS_PASSWORD_FILE: "/run/secrets/redis_password"   # the worldgen-redis Secret (secret.yaml)
  WORLDGEN_REDIS_MAC_KEY_FILE: "/run/secrets/redis_mac_key"
  WORLDGEN_REDIS_TIMEOUT: "0.1"
  WORLDGEN_LOG_LEVEL: "warning"
  WORLDGEN_JSON_LOGS: "true"
