# The namespace of the blendseg service. The Pod Security admission labels
# enforce the "restricted" profile, which deployment.yaml meets (non-root,
# no privilege escalation, all capabilities dropped, seccomp RuntimeDefault).
apiVersion: v1
kind: Namespace
metadata:
  name: blendseg
  labels:
    app.kubernetes.io/name: blendseg
    pod-security.kubernetes.io/enforce: restricted
    pod-security.kubernetes.io/warn: restricted
