# Node drains take one jobs replica at a time; its running job goes back to the queue (the
# drain releases it between batches) and another replica continues it.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: mixmatch-jobs
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: mixmatch-jobs
