# blendseg-server's tunables. blendseg-server has no config file: the
# Deployment reads each key into an environment variable (configMapKeyRef) and
# passes it as --KEY=$(VAR), so every key here is exactly one flag of
# `blendseg-server --help`. Ports are not here: they are fixed in
# deployment.yaml, next to the container ports and probes that must match.
#
# A ConfigMap edit reaches running pods only when they restart:
#   kubectl -n blendseg rollout restart deployment/blendseg
#
# Sizing (deploy/k8s/README.md, "Sizing"): peak RSS is ~40 MB plus ~500 MB per
# running 1M-face job, so 2 workers at max-faces 1M need ~1.05 GiB; the
# container's memory limit (1536Mi) and max-memory are set from that. Change
# workers, max-faces, max-memory and the Deployment's memory together
# (deploy/check-k8s.sh checks that they agree).
apiVersion: v1
kind: ConfigMap
metadata:
  name: blendseg-server
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
data:
  # Worker threads running jobs. Never 0 here: 0 means the node's core count,
  # not the pod's CPU request, and memory grows with it.
  workers: "2"
  # Jobs that may wait for a worker; one more gets RESOURCE_EXHAUSTED at once.
  # Kept short: a job queued behind two 1M-face jobs waits ~40 s, while
  # another pod may be idle.
  max-queue: "4"
  # Largest request/response message: 64 MiB holds a raw (uncompressed)
  # 1M-face mesh with 3M unshared vertices (48 MB); Draco meshes are far
  # smaller.
  max-message-bytes: "67108864"
  # Largest mesh accepted, in faces.
  max-faces: "1000000"
  # On SIGTERM, how long running jobs may finish (a 1M-face job takes ~18 s on
  # 2 cores). terminationGracePeriodSeconds in deployment.yaml must exceed the
  # preStop sleep plus this.
  shutdown-grace-ms: "30000"
  # trace, debug, info, warn, error, critical or off.
  log-level: "info"
  # Optional (omit the key and its env/args lines in deployment.yaml for a
  # server without the flag): close each client connection after this long
  # (gRPC GOAWAY), so that clients re-resolve and spread over pods the HPA
  # added. See README.md, "Scaling".
  max-connection-age-ms: "120000"
  # Optional (as above): memory budget in bytes for admitting jobs, below the
  # container limit (1536Mi = 1610612736) so that the server refuses work
  # before the kernel OOM-kills the pod and every job in it. 1280 MiB.
  max-memory: "1342177280"
