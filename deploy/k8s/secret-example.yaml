# EXAMPLE ONLY: the shape of the Secrets that components/tls and
# components/auth mount. The values are placeholders, not keys; this file is
# not in kustomization.yaml and must not be applied as it is. Create the real
# Secrets from files instead:
#
#   kubectl -n blendseg create secret generic blendseg-tls \
#     --from-file=tls.crt=server.crt --from-file=tls.key=server.key \
#     --from-file=ca.crt=client-ca.crt
#   kubectl -n blendseg create secret generic blendseg-auth \
#     --from-file=token=token.txt
#
# or with cert-manager (a Certificate with secretName blendseg-tls writes
# tls.crt, tls.key and ca.crt). The server certificate must name what clients
# dial: blendseg.blendseg.svc.cluster.local and
# blendseg-headless.blendseg.svc.cluster.local (subjectAltName DNS entries).
# Pods read the files at start; after a rotation, restart them:
#   kubectl -n blendseg rollout restart deployment/blendseg
apiVersion: v1
kind: Secret
metadata:
  name: blendseg-tls
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
type: Opaque
stringData:
  tls.crt: "PLACEHOLDER: PEM server certificate chain"
  tls.key: "PLACEHOLDER: PEM private key of the server certificate"
  ca.crt: "PLACEHOLDER: PEM CA certificate(s) that sign client certificates (mutual TLS)"
---
apiVersion: v1
kind: Secret
metadata:
  name: blendseg-auth
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
type: Opaque
stringData:
  # --auth-token-file: the accepted bearer tokens, one per line.
  token: "PLACEHOLDER: one token per line"
