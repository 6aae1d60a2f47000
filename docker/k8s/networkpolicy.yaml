# Only the replicas reach Redis: ingress to the Redis pods is allowed from pods labelled
# app.kubernetes.io/name=worldgen (the Deployment in deployment.yaml) on the Redis port, and from
# nothing else. (Enforced by the cluster's network plugin: Calico, Cilium, ... ; a cluster without
# NetworkPolicy support ignores it, and then the password is the only guard.)
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: worldgen-redis
  labels: {app.kubernetes.io/name: worldgen-redis, app.kubernetes.io/part-of: voxel-worldgen}
spec:
  podSelector:
    matchLabels: {app.kubernetes.io/name: worldgen-redis}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {app.kubernetes.io/name: worldgen}
      ports:
        - {protocol: TCP, port: 6379}
