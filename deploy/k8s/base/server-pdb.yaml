# Voluntary disruptions (node drains) take one streaming replica at a time; its streams get
# the drain of server-deployment.yaml and reconnect to the others.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: mixmatch-server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: mixmatch-server
