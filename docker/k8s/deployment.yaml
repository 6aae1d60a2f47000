# Stateless replicas of the service. Readiness is /readyz (the pool has warmed its kernels: a
# new pod gets traffic only then, a second or two after start with the kernels compiled into the
# image); liveness is /healthz. Non-root, read-only root filesystem; /tmp is a memory-backed
# emptyDir (the numba cache is copied there from the image at start). The shared cache's secrets
# (secret.yaml: Redis's password, the MAC key) are mounted read-only at /run/secrets, where the
# ConfigMap's WORLDGEN_REDIS_*_FILE point.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: worldgen
  labels: {app.kubernetes.io/name: worldgen, app.kubernetes.io/part-of: voxel-worldgen}
spec:
  replicas: 2
  revisionHistoryLimit: 3
  selector:
    matchLabels: {app.kubernetes.io/name: worldgen}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxSurge: 1, maxUnavailable: 0}
  template:
    metadata:
      labels: {app.kubernetes.io/name: worldgen, app.kubernetes.io/part-of: voxel-worldgen}
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels: {app.kubernetes.io/name: worldgen}
      containers:
        - name: worldgen
          image: registry.example.com/voxel-worldgen:0.1.0   # built by scripts/docker-build, pushed
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          envFrom:
            - configMapRef: {name: worldgen}
          ports:
            - {name: http, containerPort: 8000, protocol: TCP}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 3
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          startupProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 1
            failureThreshold: 60
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "1", memory: 1Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: secrets, mountPath: /run/secrets, readOnly: true}
      volumes:
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 256Mi}
        - name: secrets
          secret:
            secretName: worldgen-redis
            items:
              - {key: redis-password, path: redis_password}
              - {key: mac-key, path: redis_mac_key}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: worldgen
  labels: {app.kubernetes.io/name: worldgen, app.kubernetes.io/part-of: voxel-worldgen}
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: worldgen}
