# blendseg-server never talks to the Kubernetes API: its own account, with no
# token mounted (deployment.yaml sets automountServiceAccountToken: false too).
apiVersion: v1
kind: ServiceAccount
metadata:
  name: blendseg
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
automountServiceAccountToken: false
