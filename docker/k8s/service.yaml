# The replicas behind one ClusterIP. Put nginx (docker/nginx.conf, with the upstream set to this
# Service) or an Ingress with caching, and a CDN, in front: chunk URLs are immutable.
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
