# Headless: DNS answers every ready pod's address, so a client with round-robin balancing
# (gRPC target dns:///mixmatch-server.NAMESPACE.svc.cluster.local:50051 and the service config
# {"loadBalancingConfig": [{"round_robin": {}}]}; mixmatch --lb round_robin) spreads its
# streams over the replicas. A ClusterIP Service would pin every stream of one HTTP/2
# connection to one pod.
apiVersion: v1
kind: Service
metadata:
  name: mixmatch-server
  labels:
    app.kubernetes.io/name: mixmatch-server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: mixmatch-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
