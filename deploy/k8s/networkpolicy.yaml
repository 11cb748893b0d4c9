# Who may reach the blendseg pods. Without a NetworkPolicy every pod in the
# cluster can call the gRPC port and read /metrics (which names the load and
# the memory budget); with this one:
#   - the gRPC port (50051) only from pods labelled
#     blendseg.io/client: "true", in any namespace (narrow the
#     namespaceSelector to the client namespaces where that label is not
#     controlled);
#   - the metrics port (9090) only from the namespace `monitoring` (where
#     Prometheus runs; kubernetes.io/metadata.name is set by Kubernetes on
#     every namespace since 1.22). Rename it to your Prometheus namespace;
#   - nothing outbound: the server dials no one (no DNS either).
# The kubelet's probes come from the node, which NetworkPolicy always lets
# through. Needs a network plugin that enforces NetworkPolicy (Calico,
# Cilium, ...); others ignore it silently.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: blendseg
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: blendseg
      app.kubernetes.io/component: server
  policyTypes: [Ingress, Egress]
  ingress:
    - from:
        - namespaceSelector: {}
          podSelector:
            matchLabels:
              blendseg.io/client: "true"
      ports:
        - port: grpc
          protocol: TCP
    - from:
        - namespaceSelector:
            matchLabels:
              kubernetes.io/metadata.name: monitoring
      ports:
        - port: metrics
          protocol: TCP
  egress: []
