# Optional: bearer-token authentication of every call (--auth-token-file).
# Enable it in ../../kustomization.yaml (`components:`); it needs the Secret
# blendseg-auth (key token; see ../../secret-example.yaml), which kustomize
# does not create. Without components/tls the token crosses the network in
# plaintext: use both, or a service mesh that encrypts pod traffic.
#
# The gRPC probes stay: the kubelet sends no token, and the server answers
# grpc.health.v1 (and reflection) without one.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
patches:
  - target:
      group: apps
      version: v1
      kind: Deployment
      name: blendseg
    patch: |-
      - op: test
        path: /spec/template/spec/containers/0/name
        value: blendseg-server
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --auth-token-file=/etc/blendseg/auth/token
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value:
          name: auth
          mountPath: /etc/blendseg/auth
          readOnly: true
      - op: add
        path: /spec/template/spec/volumes/-
        value:
          name: auth
          secret:
            secretName: blendseg-auth
            defaultMode: 0440
            items:
              - {key: token, path: token}
