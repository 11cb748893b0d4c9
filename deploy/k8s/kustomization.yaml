# blendseg on Kubernetes: kubectl apply -k deploy/k8s (README.md here).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
# Every object goes here; change it in one place (and in the DNS names that
# clients dial, README.md).
namespace: blendseg
resources:
  - namespace.yaml
  - serviceaccount.yaml
  - configmap.yaml
  - deployment.yaml
  - service.yaml
  - service-headless.yaml
  - hpa.yaml
  - pdb.yaml
  - networkpolicy.yaml
images:
  # Point newName at the registry the image was pushed to
  # (docker build -f deploy/Dockerfile -t REGISTRY/blendseg:0.1.0 .).
  - name: blendseg
    newName: blendseg
    newTag: "0.1.0"
# Optional, each needs its Secret first (secret-example.yaml):
# components:
#   - components/tls
#   - components/auth
