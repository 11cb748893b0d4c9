# Scales the Deployment on CPU against its request (2 cores = 2 busy
# workers). Jobs are CPU-bound, so CPU follows the number of running jobs;
# queue length is only visible on /metrics (README.md, "Scaling").
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: blendseg
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: blendseg
  # Two at least, so that one pod can be drained (pdb.yaml) while the other
  # serves.
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      # A removed pod drains its running jobs (up to --shutdown-grace-ms), so
      # scale down slowly and one pod at a time.
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 120
