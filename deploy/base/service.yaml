# REST (with /metrics) and gRPC behind one ClusterIP.
apiVersion: v1
kind: Service
metadata:
  name: cobra-ppm
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 8000
      targetPort: http
      protocol: TCP
      appProtocol: http
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
---
# gRPC keeps one HTTP/2 connection open, so through the ClusterIP a client sticks to
# one pod. Clients that want per-request balancing resolve this headless Service
# (dns:///cobra-ppm-headless.cobra-ppm:50051) with the round_robin policy.
apiVersion: v1
kind: Service
metadata:
  name: cobra-ppm-headless
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
