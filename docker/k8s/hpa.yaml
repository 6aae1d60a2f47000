# Scale on CPU: a replica is CPU-bound when it builds chunks (1 pool process per pod); cache hits
# cost little. Scale down slowly: a new pod starts with an empty in-process cache (Redis helps).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: worldgen
  labels: {app.kubernetes.io/name: worldgen, app.kubernetes.io/part-of: voxel-worldgen}
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: worldgen}
  minReplicas: 2
  maxReplicas: 20
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - {type: Percent, value: 100, periodSeconds: 30}
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - {type: Pods, value: 1, periodSeconds: 60}
