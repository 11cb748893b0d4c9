# A regular ClusterIP Service: one virtual IP, balanced per *connection* by
# kube-proxy. A gRPC channel keeps one HTTP/2 connection, so a client that
# dials blendseg.blendseg.svc.cluster.local:50051 stays on one pod until the
# server's --max-connection-age-ms closes it. For spreading one client's calls
# over all pods, dial the headless Service with round_robin
# (service-headless.yaml).
apiVersion: v1
kind: Service
metadata:
  name: blendseg
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
