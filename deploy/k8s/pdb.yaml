# Voluntary disruptions (node drains, cluster upgrades) evict one blendseg pod
# at a time; each evicted pod drains its running jobs first (SIGTERM, then
# --shutdown-grace-ms). With minReplicas 2 in hpa.yaml a drain never blocks.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: blendseg
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: blendseg
      app.kubernetes.io/component: server
