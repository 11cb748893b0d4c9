#!/usr/bin/env bash
# check-k8s.sh: checks the Kubernetes manifests in deploy/k8s offline, against
# the built server and deploy/Dockerfile (ctest deploy_k8s_manifests and
# deploy_k8s_check_selftest).
#
# Usage: bash deploy/check-k8s.sh [--self-test] [SERVER_BIN]
#   SERVER_BIN   the built blendseg-server (default build/bin/blendseg-server);
#                only run with --help, to list and parse the flags.
#   --self-test  instead, break copies of deploy/k8s in a temporary folder,
#                one way at a time, and require the check to report each.
# Environment: KUBECTL=PATH to cross-check the rendering with
#   `PATH kustomize` (default: kubectl on PATH, if any); KUBECTL=none skips it.
#
# The check itself is tests/deploy/check_k8s.py (what it checks is listed
# there); it needs python3 with PyYAML (Debian: python3-yaml). kubectl is
# optional: `kubectl apply/create --dry-run=client` need an API server for
# discovery even with --validate=false, so only `kubectl kustomize` is used.
# Exit status: 0 when every check passes, 1 otherwise (all problems listed),
# 77 when a tool is missing (python3, PyYAML or SERVER_BIN; ctest reports it
# as skipped).
set -euo pipefail

repo="$(cd "$(dirname "$0")/.." && pwd)"
mode=check
if [[ "${1:-}" == "--self-test" ]]; then
  mode=self-test
  shift
fi
if [[ $# -gt 1 || "${1:-}" == -* ]]; then
  echo "usage: $0 [--self-test] [SERVER_BIN]" >&2
  exit 1
fi
server_bin="${1:-${repo}/build/bin/blendseg-server}"

skip() {
  echo "check-k8s: SKIP: $*" >&2
  exit 77
}
command -v python3 >/dev/null 2>&1 || skip "python3 is not installed"
python3 -c 'import yaml' 2>/dev/null \
  || skip "PyYAML is not installed (apt-get install python3-yaml)"
[[ -x "${server_bin}" ]] \
  || skip "${server_bin} is not built (cmake --build BUILD --target blendseg-server)"

kubectl_args=()
kubectl="${KUBECTL:-$(command -v kubectl || true)}"
if [[ -z "${kubectl}" || "${kubectl}" == none ]]; then
  kubectl_args=(--no-kubectl)
else
  kubectl_args=(--kubectl "${kubectl}")
fi

args=(--k8s-dir "${repo}/deploy/k8s" --dockerfile "${repo}/deploy/Dockerfile"
      --server-bin "${server_bin}" "${kubectl_args[@]}")
if [[ "${mode}" == self-test ]]; then
  exec python3 "${repo}/tests/deploy/check_k8s_selftest.py" "${args[@]}"
fi
exec python3 "${repo}/tests/deploy/check_k8s.py" "${args[@]}"
