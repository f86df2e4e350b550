# The augmentation jobs' address (mixmatch.v1.Augmentation); one pod behind it.
apiVersion: v1
kind: Service
metadata:
  name: mixmatch-jobs
  labels:
    app.kubernetes.io/name: mixmatch-jobs
spec:
  selector:
    app.kubernetes.io/name: mixmatch-jobs
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
