#!/usr/bin/env bash
# sanitize.sh: builds the unit tests with AddressSanitizer + UBSan
# (-DBLENDSEG_SANITIZE=ON, gcc, Release -O2) in their own build dir and runs
# them with ctest, the accuracy suites excepted (minutes of geometry each,
# nothing the sanitizers see that the unit tests do not). Any sanitizer
# report aborts its test, so the run fails naming it. A developer script: CI
# does not run it (a build from scratch alone takes longer than CI's budget
# on 2 cores; see tests/fuzz/README.md for the sanitized fuzz build CI runs).
#
# Usage: bash deploy/sanitize.sh [extra ctest arguments]
#   e.g. bash deploy/sanitize.sh -L server          (only the server tests)
#        BLENDSEG_SANITIZE_TEST_DIRS="mesh;curvature" bash deploy/sanitize.sh
# Environment:
#   BLENDSEG_ASAN_BUILD_DIR     build dir (default build-asan)
#   BLENDSEG_SANITIZE_TEST_DIRS test folders to build (BLENDSEG_TEST_DIRS;
#                               default every folder but accuracy)
#   BLENDSEG_SANITIZE_TARGETS   build only these targets (default all)
#   BLENDSEG_JOBS               build parallelism (default: the core count)
# ccache is used when installed.
set -euo pipefail

cd "$(dirname "$0")/.."
build_dir="${BLENDSEG_ASAN_BUILD_DIR:-build-asan}"
jobs="${BLENDSEG_JOBS:-$(nproc)}"
test_dirs="${BLENDSEG_SANITIZE_TEST_DIRS:-mesh;curvature;labelling;superfacets;fitting;blend_fitting;editing;pipeline;server;client;deploy;fuzz}"

launcher=()
if command -v ccache > /dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release -DBLENDSEG_BUILD_TESTS=ON \
  -DBLENDSEG_SANITIZE=ON "-DBLENDSEG_TEST_DIRS=${test_dirs}" "${launcher[@]}"
# shellcheck disable=SC2086  # a list of targets
cmake --build "${build_dir}" -j "${jobs}" ${BLENDSEG_SANITIZE_TARGETS:+--target ${BLENDSEG_SANITIZE_TARGETS}}

# Leaks count; UBSan stops at the first report (it only warns by default).
export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1:strict_string_checks=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
ctest --test-dir "${build_dir}" --output-on-failure -j2 -LE accuracy "$@" ||
  { echo "sanitize.sh: failed tests above (each sanitizer report names its test)" >&2; exit 1; }
