#!/usr/bin/env bash
# test.sh: the "pass the tests" command (CI runs it through .ci/run). Installs
# the dependencies, configures and builds Release into build/, then runs every
# registered test with ctest.
#
# Usage: bash deploy/test.sh [extra ctest arguments]
#   e.g. bash deploy/test.sh -L client       (only tests labelled client)
#        bash deploy/test.sh -R MeshIo       (tests whose name matches)
# Environment: BLENDSEG_BUILD_DIR (default build), BLENDSEG_JOBS (default: the
# number of cores) for the build.
set -euo pipefail

cd "$(dirname "$0")/.."
build_dir="${BLENDSEG_BUILD_DIR:-build}"
jobs="${BLENDSEG_JOBS:-$(nproc)}"

bash deploy/install-deps.sh
cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release -DBLENDSEG_BUILD_TESTS=ON
cmake --build "${build_dir}" -j "${jobs}"
ctest --test-dir "${build_dir}" --output-on-failure -j2 "$@"
