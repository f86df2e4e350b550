# The streaming replicas. Numbers and where they come from:
# - resources: 45-51 us of server CPU per 90 fps frame measured (docs/results/
#   2026-12-20-capacity.md: 256 streams took 0.96-1.09 cores of a 2-core AMD EPYC), i.e. about
#   4.5 millicores per 90 fps stream; --max-sessions 128 is then about 0.6 core, plus the
#   batched model steps: request 1 CPU, no CPU limit (a throttled step is a late frame).
# - drain: SIGTERM makes health NOT_SERVING (readiness fails, the pod leaves the headless
#   Service's DNS), streams get --drain-timeout 20s to end, then UNAVAILABLE "server is
#   draining ... reconnect". preStop 5 s + drain 20 s + 3 s shutdown grace + 2 s margin = the
#   30 s terminationGracePeriodSeconds.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mixmatch-server
  labels:
    app.kubernetes.io/name: mixmatch-server
spec:
  replicas: 2
  revisionHistoryLimit: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: mixmatch-server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: mixmatch-server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: mixmatch-server
      containers:
        - name: server
          image: mixmatch:dev
          imagePullPolicy: IfNotPresent
          args:
            - --models=/opt/mixmatch/models
            - --host=0.0.0.0
            - --port=50051
            - --metrics-host=0.0.0.0
            - --metrics-port=9464
            - --tokens-file=/etc/mixmatch/tokens/tokens.txt
            - --max-sessions=128
            - --drain-timeout=20s
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9464
          # grpc.health.v1 on the gRPC port (kubelet's native gRPC probe, Kubernetes >= 1.24):
          # SERVING once the models load, NOT_SERVING while draining. Health needs no token.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 1
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          lifecycle:
            preStop:
              # Readiness may still pass for a probe period: give DNS and the clients' round
              # robin time to stop sending new streams here before SIGTERM starts the drain.
              exec:
                command: ["sleep", "5"]
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tokens
              mountPath: /etc/mixmatch/tokens
              readOnly: true
            - name: models
              mountPath: /models
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tokens
          secret:
            secretName: mixmatch-tokens
            defaultMode: 0440
        # More models (<name>/<version>/) for --models=/models; empty here: the image's
        # bundled default model serves. An overlay swaps this for a volume with models.
        - name: models
          emptyDir: {}
        - name: tmp
          emptyDir: {}
