#!/usr/bin/env bash
# install-deps.sh: installs the Debian 12 (bookworm) packages needed to build
# and test blendseg. Non-interactive and idempotent: when every package is
# already installed it touches nothing (no apt-get update), so repeated runs
# take well under a second. Runs apt as root directly, otherwise through sudo.
#
# Usage: bash deploy/install-deps.sh [--print]
#   --print   list the packages and exit (used by the Dockerfile check and docs)
set -euo pipefail

# Build: compiler, CMake, Ninja. Libraries: gRPC/protobuf (+ their compilers,
# which libgrpc++-dev does not pull in), Abseil, CGAL (header-only; needs
# Boost, GMP, MPFR), Eigen, Draco, spdlog (with fmt), TBB. Tests: GoogleTest
# and gMock. grpc-proto provides /usr/share/grpc-proto/grpc/health/v1/
# health.proto for the health client; python3-numpy runs the evaluator
# (/work/shared/tools/eval). prometheus-cpp-dev serves the server's /metrics
# endpoint; python3-yaml runs the Kubernetes manifest check
# (deploy/check-k8s.sh). Fuzzing (deploy/fuzz.sh, which deploy/test.sh runs):
# clang, its libFuzzer and sanitizer runtimes (libclang-rt-14-dev; clang
# 14 is bookworm's) and llvm-14 for llvm-symbolizer, which names the frames
# of a crash's stack. The result viewer (`blendseg view`) embeds three.js from
# libjs-three; its browser tests and `view --png` run chromium-headless-shell.
PACKAGES=(
  build-essential
  cmake
  ninja-build
  pkg-config
  libgrpc++-dev
  protobuf-compiler-grpc
  libprotobuf-dev
  protobuf-compiler
  libabsl-dev
  libcgal-dev
  libeigen3-dev
  libdraco-dev
  libspdlog-dev
  libgtest-dev
  libgmock-dev
  libtbb-dev
  libboost-dev
  libgmp-dev
  libmpfr-dev
  grpc-proto
  python3-numpy
  prometheus-cpp-dev
  python3-yaml
  clang
  libclang-rt-14-dev
  llvm-14
  libjs-three
  chromium-headless-shell
)

if [[ "${1:-}" == "--print" ]]; then
  printf '%s\n' "${PACKAGES[@]}"
  exit 0
fi
if [[ $# -gt 0 ]]; then
  echo "usage: $0 [--print]" >&2
  exit 2
fi

missing=()
for pkg in "${PACKAGES[@]}"; do
  status="$(dpkg-query -W -f='${db:Status-Status}' "${pkg}" 2>/dev/null || true)"
  if [[ "${status}" != "installed" ]]; then
    missing+=("${pkg}")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#PACKAGES[@]} packages are installed"
  exit 0
fi

if [[ "$(id -u)" -eq 0 ]]; then
  as_root=()
elif command -v sudo >/dev/null 2>&1; then
  as_root=(sudo)
else
  echo "error: need root (or sudo) to install: ${missing[*]}" >&2
  exit 1
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q
"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive \
  apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: done"
