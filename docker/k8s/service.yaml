# The replicas behind one ClusterIP. Put nginx (docker/nginx.conf) or an Ingress with caching, and a
# CDN, in front: chunk URLs are immutable. nginx's image finds its upstream's servers by name
# (WG_UPSTREAM_NAME, docker/nginx/upstreams.sh) and keeps connections alive: give it a headless
# Service (clusterIP: None) of these pods, whose name resolves to every ready pod (docs/deploy.md).
apiVersion: v1
kind: Service
metadata:
  name: worldgen
  labels: {app.kubernetes.io/name: worldgen, app.kubernetes.io/part-of: voxel-worldgen}
spec:
  type: ClusterIP
  selector: {app.kubernetes.io/name: worldgen}
  ports:
    - {name: http, port: 8000, targetPort: http, protocol: TCP}
