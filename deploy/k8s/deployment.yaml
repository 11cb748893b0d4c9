# The blendseg gRPC server. The image is deploy/Dockerfile's: ENTRYPOINT
# ["blendseg-server", "--listen", "0.0.0.0:50051"], USER 10001:10001. There
# is no `command` here, so `args` are appended to that ENTRYPOINT.
#
# Needs Kubernetes >= 1.24 for the native gRPC probes (GA in 1.27).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: blendseg
  namespace: blendseg
  labels:
    app.kubernetes.io/name: blendseg
    app.kubernetes.io/component: server
spec:
  # No `replicas`: hpa.yaml owns the count, and a value here would reset it on
  # every `kubectl apply -k`.
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: blendseg
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # Start the new pod before stopping an old one: capacity never drops.
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: blendseg
        app.kubernetes.io/component: server
      annotations:
        # For Prometheus' kubernetes_sd "pod" role with the usual relabelling
        # (README.md, "Observing"); harmless without it.
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
        prometheus.io/path: /metrics
    spec:
      serviceAccountName: blendseg
      automountServiceAccountToken: false
      # > preStop sleep (5 s) + --shutdown-grace-ms (30 s) + time to exit: the
      # kubelet SIGKILLs the container when this runs out.
      terminationGracePeriodSeconds: 45
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # Group owner of mounted secrets (components/tls, components/auth),
        # which they make readable to the group only.
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        # Replicas on different nodes where possible, so that a node drain or
        # failure takes out one of them.
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: blendseg
              app.kubernetes.io/component: server
      containers:
        - name: blendseg-server
          # Name and tag are set by kustomization.yaml (`images:`).
          image: blendseg
          imagePullPolicy: IfNotPresent
          args:
            - --workers=$(BLENDSEG_WORKERS)
            - --max-queue=$(BLENDSEG_MAX_QUEUE)
            - --max-message-bytes=$(BLENDSEG_MAX_MESSAGE_BYTES)
            - --max-faces=$(BLENDSEG_MAX_FACES)
            - --shutdown-grace-ms=$(BLENDSEG_SHUTDOWN_GRACE_MS)
            - --log-level=$(BLENDSEG_LOG_LEVEL)
            # Optional: the three flags below may be dropped (with their env
            # entries) for a server that lacks them; scaling and memory
            # safety are then weaker (README.md).
            - --max-connection-age-ms=$(BLENDSEG_MAX_CONNECTION_AGE_MS)
            - --max-memory=$(BLENDSEG_MAX_MEMORY)
            # Must match the "metrics" container port and the prometheus.io
            # annotations above. On the pod's IP, deliberately: Prometheus
            # scrapes it from another pod (the server's own default is no
            # endpoint at all), and networkpolicy.yaml admits only the
            # monitoring namespace to it. IPv4 pod IPs (an IPv6 one would
            # need [$(POD_IP)]:9090).
            - --metrics-listen=$(POD_IP):9090
          env:
            - name: POD_IP
              valueFrom:
                fieldRef: {fieldPath: status.podIP}
            - name: BLENDSEG_WORKERS
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: workers}
            - name: BLENDSEG_MAX_QUEUE
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: max-queue}
            - name: BLENDSEG_MAX_MESSAGE_BYTES
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: max-message-bytes}
            - name: BLENDSEG_MAX_FACES
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: max-faces}
            - name: BLENDSEG_SHUTDOWN_GRACE_MS
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: shutdown-grace-ms}
            - name: BLENDSEG_LOG_LEVEL
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: log-level}
            - name: BLENDSEG_MAX_CONNECTION_AGE_MS
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: max-connection-age-ms}
            - name: BLENDSEG_MAX_MEMORY
              valueFrom:
                configMapKeyRef: {name: blendseg-server, key: max-memory}
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9090
              protocol: TCP
          # grpc.health.v1 turns NOT_SERVING on SIGTERM. gRPC probes take a
          # port number, not a name. The kubelet stops liveness probes once a
          # pod is terminating, so the drain does not get the container
          # killed.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 30
          readinessProbe:
            grpc:
              port: 50051
              service: blendseg.v1.BlendSegService
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            # Health is answered on gRPC threads, not by the (possibly busy)
            # workers, so a full queue does not fail it.
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          lifecycle:
            preStop:
              # Keep serving for a few seconds after the pod is marked
              # terminating, while it leaves the Service endpoints and DNS,
              # so that new connections stop arriving before the server
              # refuses work. `sleep` is in the debian:bookworm-slim image.
              exec:
                command: ["sleep", "5"]
          resources:
            # Memory: ~40 MB + 2 workers x ~500 MB (1M faces) + queued
            # requests; request = limit, so the scheduler reserves what a
            # full pod uses. CPU: 2 workers; no CPU limit, because TBB sizes
            # its thread pool from the node's cores and a CFS quota below
            # that throttles the parallel stages. The HPA scales on the
            # request.
            requests:
              cpu: "2"
              memory: 1536Mi
            limits:
              memory: 1536Mi
          securityContext:
            allowPrivilegeEscalation: false
            privileged: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            # Nothing writes here today; with a read-only root this is where
            # a library's temporary file would go.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
