#!/usr/bin/env bash
# lint-proto.sh: lints the public API (proto/) with buf's STANDARD rules
# (deploy/buf.yaml). A developer command, not part of CI: it fetches
# @bufbuild/buf from the npm registry through npx, which needs network access
# the first time (later runs use npm's cache).
#
# Usage: bash deploy/lint-proto.sh [extra buf lint arguments, e.g. --error-format=json]
# Exit status: 0 when the proto is clean, buf's non-zero status otherwise.
set -euo pipefail

repo_root="$(cd "$(dirname "$0")/.." && pwd)"
buf_version="1.76.0"

if ! command -v npx >/dev/null 2>&1; then
  echo "error: npx (Node.js/npm) is needed to run buf; install the nodejs and npm packages" >&2
  exit 2
fi

# The module root is proto/ itself: buf checks that package blendseg.v1 lives
# in blendseg/v1/ relative to it, as protoc's --proto_path=proto sees it.
cd "${repo_root}/proto"
npx --yes "@bufbuild/buf@${buf_version}" lint --config "${repo_root}/deploy/buf.yaml" "$@"
echo "buf lint (STANDARD): proto/ is clean"
