# A headless Service: DNS answers with one A record per ready pod, which is
# what client-side load balancing needs:
#   blendseg segment part.stl --out out/ --lb round_robin \
#     --server dns:///blendseg-headless.blendseg.svc.cluster.local:50051
# Pods that are not ready (starting, draining) are left out of DNS. The
# metrics port is here so that a Prometheus ServiceMonitor can select this
# Service and scrape every pod (README.md, "Observing").
apiVersion: v1
kind: Service
metadata:
  name: blendseg-headless
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
    - name: metrics
      port: 9090
      targetPort: metrics
      protocol: TCP
