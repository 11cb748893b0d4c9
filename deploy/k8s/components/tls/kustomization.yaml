# Optional: TLS, and with --tls-client-ca mutual TLS, on the gRPC port.
# Enable it in ../../kustomization.yaml (`components:`); it needs the Secret
# blendseg-tls (keys tls.crt, tls.key, ca.crt; see ../../secret-example.yaml),
# which kustomize does not create. For server-only TLS, delete the two
# --tls-client-ca entries and ca.crt below.
#
# The kubelet's gRPC probes speak plaintext only, so with TLS the probes fall
# back to TCP connects: they show that the server listens, not that it is
# SERVING. Draining still works, because a terminating pod leaves the
# endpoints at once.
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
        value: --tls-cert=/etc/blendseg/tls/tls.crt
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-key=/etc/blendseg/tls/tls.key
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-client-ca=/etc/blendseg/tls/ca.crt
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value:
          name: tls
          mountPath: /etc/blendseg/tls
          readOnly: true
      - op: add
        path: /spec/template/spec/volumes/-
        value:
          name: tls
          secret:
            secretName: blendseg-tls
            # Readable by the pod's fsGroup (10001) only.
            defaultMode: 0440
            items:
              - {key: tls.crt, path: tls.crt}
              - {key: tls.key, path: tls.key}
              - {key: ca.crt, path: ca.crt}
      - op: replace
        path: /spec/template/spec/containers/0/startupProbe
        value:
          tcpSocket: {port: grpc}
          periodSeconds: 2
          failureThreshold: 30
      - op: replace
        path: /spec/template/spec/containers/0/readinessProbe
        value:
          tcpSocket: {port: grpc}
          periodSeconds: 5
          timeoutSeconds: 3
          failureThreshold: 2
      - op: replace
        path: /spec/template/spec/containers/0/livenessProbe
        value:
          tcpSocket: {port: grpc}
          periodSeconds: 10
          timeoutSeconds: 5
          failureThreshold: 3
