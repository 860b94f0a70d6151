# HTTP/JSON and gRPC of the ready pods. gRPC clients that keep one HTTP/2 connection should
# balance per call (a headless Service and client-side round robin, or a mesh), since a
# ClusterIP Service balances connections.
apiVersion: v1
kind: Service
metadata:
  name: tpdg
spec:
  selector:
    app.kubernetes.io/component: serve
  ports:
    - name: http
      port: 8080
      targetPort: http
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
