# Scales on active streams per pod (mixmatch_active_sessions, through the Prometheus adapter:
# prometheus-adapter-rules.yaml). 96 is 75% of --max-sessions=128: the alert
# MixmatchSessionsNearLimit fires at 90%. Scale-down is slow because every removed pod drains
# its streams.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: mixmatch-server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: mixmatch-server
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Pods
      pods:
        metric:
          name: mixmatch_active_sessions
        target:
          type: AverageValue
          averageValue: "96"
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - type: Pods
          value: 1
          periodSeconds: 300
