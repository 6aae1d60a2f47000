# Redis as the shared second-level cache: no persistence (every entry can be rebuilt), an LRU memory
# cap. Losing it costs rebuilds, never requests (the replicas' circuit breaker). It requires the
# password of the worldgen-redis Secret (secret.yaml), mounted at /run/secrets: the image's
# entrypoint turns it into `requirepass` (in a file on /tmp, never on the command line) and refuses
# to start without it; protected mode is on, and networkpolicy.yaml admits only the replicas.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: worldgen-redis
  labels: {app.kubernetes.io/name: worldgen-redis, app.kubernetes.io/part-of: voxel-worldgen}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: worldgen-redis}
  template:
    metadata:
      labels: {app.kubernetes.io/name: worldgen-redis, app.kubernetes.io/part-of: voxel-worldgen}
    spec:
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10002
        runAsGroup: 10002
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: redis
          image: registry.example.com/voxel-worldgen-redis:0.1.0   # docker/redis/Dockerfile
          # redis-server options (the image's entrypoint adds the config file with requirepass)
          args: ["--bind", "0.0.0.0", "--protected-mode", "yes", "--save", "", "--appendonly", "no",
                 "--maxmemory", "512mb", "--maxmemory-policy", "allkeys-lru", "--dir", "/tmp"]
          env:
            - {name: REDIS_PASSWORD_FILE, value: /run/secrets/redis_password}
          ports:
            - {name: redis, containerPort: 6379, protocol: TCP}
          readinessProbe:
            exec:
              command: ["sh", "-c", "REDISCLI_AUTH=\"$(cat \"$REDIS_PASSWORD_FILE\")\" redis-cli ping | grep -qx PONG"]
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: redis}
            periodSeconds: 10
          resources:
            requests: {cpu: 100m, memory: 600Mi}
            limits: {memory: 768Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: secrets, mountPath: /run/secrets, readOnly: true}
      volumes:
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 16Mi}
        - name: secrets
          secret:
            secretName: worldgen-redis
            items:
              - {key: redis-password, path: redis_password}
---
apiVersion: v1
kind: Service
metadata:
  name: worldgen-redis
  labels: {app.kubernetes.io/name: worldgen-redis, app.kubernetes.io/part-of: voxel-worldgen}
spec:
  selector: {app.kubernetes.io/name: worldgen-redis}
  ports:
    - {name: redis, port: 6379, targetPort: redis, protocol: TCP}
