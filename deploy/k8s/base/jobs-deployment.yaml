# Augmentation jobs (GenerateAugmentedSet) on replicas of their own, sharing one job queue in
# PostgreSQL (--jobs-db postgresql://...): any replica takes submissions, answers Get/Watch/
# Read for every job, and runs jobs (each exactly once; a lost replica's job is resumed by
# another when its lease expires, --job-lease). The database's password comes from the Secret
# mixmatch-jobs-db as PGPASSWORD (libpq reads it), never in the arguments. Streams stay on
# mixmatch-server; these pods take none (--max-sessions=1 is the smallest the server accepts).
# A site without PostgreSQL: components/jobs-sqlite (one pod, an SQLite file on a volume).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mixmatch-jobs
  labels:
    app.kubernetes.io/name: mixmatch-jobs
spec:
  replicas: 2
  revisionHistoryLimit: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: mixmatch-jobs
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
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
            - --jobs-db=postgresql://mixmatch@postgres:5432/mixmatch?sslmode=prefer
            - --job-workers=1
            - --sbu-dir=/data/sbu
            - --max-sessions=1
            - --drain-timeout=20s
          env:
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: mixmatch-jobs-db
                  key: password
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
