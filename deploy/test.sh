#!/usr/bin/env bash
# test.sh: the "pass the tests" command (CI runs it through .ci/run). Installs
# the dependencies, configures and builds Release into build/, runs every
# registered test with ctest, then fuzzes every libFuzzer target briefly
# (deploy/fuzz.sh: its own clang ASan + UBSan build in build-fuzz/, corpora in
# build-fuzz/fuzz-corpus/). A failed test or a fuzzer crash fails the run; a
# crash names the target and the input.
#
# Usage: bash deploy/test.sh [extra ctest arguments]
#   e.g. bash deploy/test.sh -L client       (only tests labelled client)
#        bash deploy/test.sh -R MeshIo       (tests whose name matches)
# Environment: BLENDSEG_BUILD_DIR (default build), BLENDSEG_JOBS (default: the
# number of cores) for the builds and the fuzzers run side by side;
# BLENDSEG_FUZZ_SECONDS per target (default 30: with 9 targets two at a time,
# about 2.5 minutes after the ~4-minute fuzz build); BLENDSEG_SKIP_FUZZ=1 skips
# fuzzing (local runs only: CI always fuzzes). deploy/fuzz.sh lists more.
set -euo pipefail

cd "$(dirname "$0")/.."
build_dir="${BLENDSEG_BUILD_DIR:-build}"
jobs="${BLENDSEG_JOBS:-$(nproc)}"
fuzz_seconds="${BLENDSEG_FUZZ_SECONDS:-30}"

bash deploy/install-deps.sh
cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release -DBLENDSEG_BUILD_TESTS=ON
cmake --build "${build_dir}" -j "${jobs}"
ctest --test-dir "${build_dir}" --output-on-failure -j2 "$@"

if [[ "${BLENDSEG_SKIP_FUZZ:-0}" == 1 ]]; then
  echo "test.sh: fuzzing skipped (BLENDSEG_SKIP_FUZZ=1)"
  exit 0
fi
if ! BLENDSEG_JOBS="${jobs}" BLENDSEG_FUZZ_JOBS="${BLENDSEG_FUZZ_JOBS:-${jobs}}" \
     bash deploy/fuzz.sh "${fuzz_seconds}"; then
  echo "test.sh: deploy/fuzz.sh failed (above: each crash with its target and input)" >&2
  exit 1
fi
