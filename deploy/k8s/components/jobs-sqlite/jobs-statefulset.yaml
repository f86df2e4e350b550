# Augmentation jobs (GenerateAugmentedSet) on one pod with the job queue in an SQLite file on
# its volume, for a site without PostgreSQL: exactly one replica (a StatefulSet of 1: never two
# pods on the file, even during an update) runs the job workers. Jobs survive a restart (leases resume
# them). Streams stay on mixmatch-server; this pod takes none (--max-sessions=1 is the
# smallest the server accepts).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: mixmatch-jobs
  labels:
    app.kubernetes.io/name: mixmatch-jobs
spec:
  replicas: 1
  serviceName: mixmatch-jobs
  selector:
    matchLabels:
      app.kubernetes.io/name: mixmatch-jobs
  template:
    metadata:
      labels:
        app.kubernetes.io/name: mixmatch-jobs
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
      containers:
        - name: jobs
          image: mixmatch:dev
          imagePullPolicy: IfNotPresent
          args:
            - --models=/opt/mixmatch/models
            - --host=0.0.0.0
            - --port=50051
            - --metrics-host=0.0.0.0
            - --metrics-port=9464
            - --tokens-file=/etc/mixmatch/tokens/tokens.txt
            - --jobs-db=/var/lib/mixmatch/jobs.db
            - --job-workers=1
            - --sbu-dir=/data/sbu
            - --max-sessions=1
            - --drain-timeout=20s
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9464
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tokens
              mountPath: /etc/mixmatch/tokens
              readOnly: true
            - name: jobs
              mountPath: /var/lib/mixmatch
            - name: sbu
              mountPath: /data/sbu
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tokens
          secret:
            secretName: mixmatch-tokens
            defaultMode: 0440
        # The SBU data set (the jobs' leader sequences): an overlay points this at a volume
        # holding it (its authors' terms keep it out of images).
        - name: sbu
          emptyDir: {}
        - name: tmp
          emptyDir: {}
  volumeClaimTemplates:
    - metadata:
        name: jobs
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
