#!/usr/bin/env bash
# tsan.sh: builds server tests (tests/server) with ThreadSanitizer in their
# own build dir and runs them with ctest; a data race or lock-order
# inversion fails its test. A developer script, not part of CI (the build
# from scratch takes longer than CI's budget on 2 cores).
#
# By default only job_pool_test (the job pool's own threads, queue,
# cancellation and shutdown): gRPC, protobuf, Abseil and TBB are the Debian
# packages, not built with TSan, and TSan cannot see the ordering their own
# atomics give, so every loopback test (service_test, deadline_test, ...)
# and every pipeline stage that runs ParallelFor reports thousands of races
# in memory handed between their threads (measured: 3,060 reports in one
# service_test run). Judging those needs TSan builds of those libraries.
#
# Usage: bash deploy/tsan.sh [extra ctest arguments]    (default -R ^JobPool)
#   e.g. BLENDSEG_TSAN_TARGETS="job_pool_test service_test" bash deploy/tsan.sh -R 'JobPool|ServiceTest'
# Environment:
#   BLENDSEG_TSAN_BUILD_DIR    build dir (default build-tsan)
#   BLENDSEG_TSAN_TARGETS      targets to build (default job_pool_test)
#   BLENDSEG_JOBS              build parallelism (default: the core count)
#   TSAN_OPTIONS               default halt_on_error=1:second_deadlock_stack=1
set -euo pipefail

cd "$(dirname "$0")/.."
build_dir="${BLENDSEG_TSAN_BUILD_DIR:-build-tsan}"
jobs="${BLENDSEG_JOBS:-$(nproc)}"

launcher=()
if command -v ccache > /dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
# -O1: TSan's recommended level (its reports keep the frames; -O2 inlines
# them away), and the build is shorter. (The top-level CMakeLists forces the
# Release flags, so the level goes through RelWithDebInfo's.)
cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBLENDSEG_BUILD_TESTS=ON \
  -DBLENDSEG_TEST_DIRS=server -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -DNDEBUG" \
  "-DCMAKE_CXX_FLAGS=-fsanitize=thread -fno-omit-frame-pointer" \
  -DCMAKE_EXE_LINKER_FLAGS=-fsanitize=thread "${launcher[@]}"
# shellcheck disable=SC2086  # a list of targets
cmake --build "${build_dir}" -j "${jobs}" --target ${BLENDSEG_TSAN_TARGETS:-job_pool_test}

export TSAN_OPTIONS="${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1}"
if [[ $# -eq 0 ]]; then set -- -R '^JobPool'; fi
ctest --test-dir "${build_dir}" --output-on-failure -j2 -L server "$@" ||
  { echo "tsan.sh: failed tests above (each ThreadSanitizer report names its test)" >&2; exit 1; }
