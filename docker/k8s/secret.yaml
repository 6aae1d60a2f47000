# The shared cache's secrets: Redis's password (requirepass, read by the Redis pod) and the key the
# replicas sign and verify their Redis values with (keyed BLAKE2b over key and body). The values
# here are PLACEHOLDERS, refused by both (Redis and the replicas will not start with them): replace
# them before deploying, and keep the real ones out of version control, e.g.
#
#   kubectl create secret generic worldgen-redis \
#     --from-literal=redis-password="$(python3 -c 'import secrets; print(secrets.token_hex(32))')" \
#     --from-literal=mac-key="$(python3 -c 'import secrets; print(secrets.token_hex(32))')"
#
# (or a sealed/external secret). Both pods mount it read-only at /run/secrets; see docs/deploy.md.
apiVersion: v1
kind: Secret
metadata:
  name: worldgen-redis
  labels: {app.kubernetes.io/name: worldgen-redis, app.kubernetes.io/part-of: voxel-worldgen}
type: Opaque
stringData:
  redis-password: REPLACE-ME-with-a-random-password
  mac-key: REPLACE-ME-with-a-random-key-of-at-least-16-characters
