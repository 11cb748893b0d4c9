# deploy/Dockerfile: the blendseg service image.
#
#   docker build -f deploy/Dockerfile -t blendseg .      (from the repository root)
#   docker run --rm -p 50051:50051 blendseg [--workers N] [--max-faces N] ...
#   docker exec CONTAINER blendseg health --server 127.0.0.1:50051
#
# With podman, build with --format docker: the default OCI image format has no
# healthcheck field and drops the HEALTHCHECK below. deploy/container-smoke.sh
# builds this file with podman from Debian packages alone (base images made
# with debootstrap, no registry) and checks the image and a running container.
#
# Arguments after the image name are extra blendseg-server flags. On
# `docker stop` the server gets SIGTERM and lets running jobs finish for
# --shutdown-grace-ms (default 10000); give docker stop at least that long
# (docker stop -t 15, or pass a shorter --shutdown-grace-ms).
#
# deploy/check-dockerfile.sh (ctest deploy_dockerfile_runtime_packages) keeps
# this file honest: the runtime stage must install exactly the Debian packages
# that own the shared libraries the two binaries load, and the build stage
# must get its toolchain from deploy/install-deps.sh.

# ---- build stage --------------------------------------------------------------
FROM debian:bookworm AS build
WORKDIR /src
# The dependencies first, so that this layer is reused while only the sources
# change.
COPY deploy/install-deps.sh deploy/install-deps.sh
RUN bash deploy/install-deps.sh
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DBLENDSEG_BUILD_TESTS=OFF \
 && cmake --build /build --target blendseg-server blendseg

# ---- runtime stage ------------------------------------------------------------
FROM debian:bookworm-slim AS runtime
# Exactly the packages owning the libraries that ldd lists for the two
# binaries (libc6, libgcc-s1, libstdc++6 and zlib1g are already in the base
# image; they are named so that the list is complete by itself).
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libabsl20220623 \
      libc-ares2 \
      libc6 \
      libdraco7 \
      libfmt9 \
      libcivetweb1 \
      libgcc-s1 \
      libgmp10 \
      libgrpc++1.51 \
      libgrpc29 \
      libmpfr6 \
      libprometheus-cpp-core1.0 \
      libprometheus-cpp-pull1.0 \
      libprotobuf32 \
      libre2-9 \
      libspdlog1.10 \
      libssl3 \
      libstdc++6 \
      libtbb12 \
      zlib1g \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 blendseg \
 && useradd --system --uid 10001 --gid blendseg --no-create-home \
      --home-dir /nonexistent --shell /usr/sbin/nologin blendseg
COPY --from=build /build/bin/blendseg-server /build/bin/blendseg /usr/local/bin/
# Numeric, so that runtimes can verify runAsNonRoot without /etc/passwd.
USER 10001:10001
# 50051: gRPC; 9090: Prometheus /metrics when started with --metrics-listen
# HOST:9090 (none by default; deploy/k8s binds it to the pod's IP).
EXPOSE 50051 9090
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
  CMD ["blendseg", "health", "--server", "127.0.0.1:50051", "--timeout", "3"]
ENTRYPOINT ["blendseg-server", "--listen", "0.0.0.0:50051"]
