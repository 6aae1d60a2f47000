# Settings of the service (WORLDGEN_* variables, docs/server.md), read by the Deployment.
apiVersion: v1
kind: ConfigMap
metadata:
  name: worldgen
  labels: {app.kubernetes.io/name: worldgen, app.kubernetes.io/part-of: voxel-worldgen}
data:
  WORLDGEN_HOST: "0.0.0.0"
  WORLDGEN_PORT: "8000"
  WORLDGEN_FORWARDED_ALLOW_IPS: "*"   # the Ingress/proxy sets X-Forwarded-For; pods are not reachable otherwise
  WORLDGEN_WORKERS: "1"            # one pool process per pod: scale out with pods (HPA), 1 CPU each
  WORLDGEN_CACHE_BYTES: "268435456"
  WORLDGEN_REDIS_URL: "redis://worldgen-redis:6379/0"
  WORLDGEN_REDIS_TIMEOUT: "0.1"
  WORLDGEN_LOG_LEVEL: "warning"
  WORLDGEN_JSON_LOGS: "true"
