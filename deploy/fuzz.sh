#!/usr/bin/env bash
# fuzz.sh: builds the libFuzzer targets of tests/fuzz (clang, ASan + UBSan) in
# their own build dir, seeds their corpora from real meshes and runs each
# target for a fixed time. Exits non-zero when any target crashes (or leaks,
# times out, runs out of memory); the offending inputs are copied to
# tests/fuzz/regressions/<target>/, which the fuzz_replay_* ctests replay.
#
# Usage: bash deploy/fuzz.sh [SECONDS_PER_TARGET]      (default 60)
# Environment:
#   BLENDSEG_FUZZ_BUILD_DIR  build dir (default build-fuzz)
#   BLENDSEG_FUZZ_TARGETS    space-separated subset, e.g. "read_ply mesh_repair"
#   BLENDSEG_SHARED_DIR      data for the seeds (default ../shared; its
#                            data/gt/*.ply are cropped to SEED_FACES faces)
#   BLENDSEG_JOBS            build parallelism (default: the number of cores)
#   BLENDSEG_FUZZ_FLAGS      extra libFuzzer flags, e.g. "-malloc_limit_mb=8192"
# Needs clang, libclang-rt-14-dev (the libFuzzer runtime) and llvm-14 (its
# llvm-symbolizer names the frames of a crash's stack). The corpora grow across runs in
# <build dir>/fuzz-corpus/<target>/; logs are in <build dir>/fuzz-logs/.
set -euo pipefail

cd "$(dirname "$0")/.."
root="$(pwd)"
seconds="${1:-60}"
if ! [[ "${seconds}" =~ ^[1-9][0-9]*$ ]]; then
  echo "usage: bash deploy/fuzz.sh [SECONDS_PER_TARGET]  (a positive integer, got '${seconds}')" >&2
  exit 2
fi
build_dir="${BLENDSEG_FUZZ_BUILD_DIR:-build-fuzz}"
jobs="${BLENDSEG_JOBS:-$(nproc)}"
shared_dir="${BLENDSEG_SHARED_DIR:-${root}/../shared}"
targets="${BLENDSEG_FUZZ_TARGETS:-draco_decode read_ply read_obj read_off read_stl mesh_repair segment_request}"
seed_faces=300   # small seeds mutate fast; a few hundred faces keep real topology
seed_meshes=4

# Fail early, with the fix, when clang or the libFuzzer runtime is missing.
probe='extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }'
if ! command -v clang++ > /dev/null ||
   ! clang++ -x c++ -fsanitize=fuzzer,address,undefined -o /dev/null - <<< "${probe}" 2> /dev/null; then
  echo "fuzz.sh: clang++ cannot link -fsanitize=fuzzer; apt-get install clang libclang-rt-14-dev llvm-14" >&2
  exit 2
fi

cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_COMPILER=clang++ -DBLENDSEG_BUILD_TESTS=OFF -DBLENDSEG_BUILD_FUZZERS=ON
cmake --build "${build_dir}" -j "${jobs}" --target blendseg_fuzzers
bin="${build_dir}/bin"

# Generated seeds: the smallest gt meshes, cropped, in every format.
generated="${build_dir}/fuzz-seeds"
rm -rf "${generated}"
meshes=()
if compgen -G "${shared_dir}/data/gt/*.ply" > /dev/null; then
  mapfile -t meshes < <(ls -S "${shared_dir}"/data/gt/*.ply | tail -n "${seed_meshes}")
else
  echo "fuzz.sh: no meshes in ${shared_dir}/data/gt; seeding from tests/fuzz/seeds only" >&2
fi
"${bin}/fuzz_make_seeds" "${generated}" "${seed_faces}" "${meshes[@]}"

export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1:symbolize=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"

logs="${build_dir}/fuzz-logs"
mkdir -p "${logs}"
failed=()
summary=()
for target in ${targets}; do
  fuzzer="${bin}/fuzz_${target}"
  if [[ ! -x "${fuzzer}" ]]; then
    echo "fuzz.sh: unknown target '${target}' (no ${fuzzer})" >&2
    exit 2
  fi
  corpus="${build_dir}/fuzz-corpus/${target}"
  artifacts="${build_dir}/fuzz-artifacts/${target}"
  regressions="tests/fuzz/regressions/${target}"
  mkdir -p "${corpus}" "${artifacts}"
  rm -f "${artifacts}"/*
  # The first directory receives the new inputs; the others only seed it.
  seed_dirs=()
  for dir in "tests/fuzz/seeds/${target}" "${generated}/${target}" "${regressions}"; do
    [[ -d "${dir}" ]] && seed_dirs+=("${dir}")
  done
  echo "== fuzz_${target}: ${seconds} s"
  status=0
  "${fuzzer}" -max_total_time="${seconds}" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="${artifacts}/" ${BLENDSEG_FUZZ_FLAGS:-} \
    "${corpus}" "${seed_dirs[@]}" > "${logs}/${target}.log" 2>&1 || status=$?
  # The last status line: "#<execs> DONE cov: .. ft: .. corp: .. exec/s: ..".
  line="$(grep -E '^#[0-9]+' "${logs}/${target}.log" | tail -n 1 || true)"
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "${logs}/${target}.log")"
  rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "${logs}/${target}.log")"
  cov="$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<< "${line}")"
  crashes=0
  if [[ "${status}" -ne 0 ]]; then
    mkdir -p "${regressions}"
    for input in "${artifacts}"/*; do
      [[ -f "${input}" ]] || continue
      cp "${input}" "${regressions}/"
      crashes=$((crashes + 1))
    done
    failed+=("${target}")
    echo "fuzz_${target} FAILED (exit ${status}); inputs copied to ${regressions}/; log:" >&2
    grep -E -A40 '^==[0-9]+== ?ERROR|runtime error|fuzz invariant failed|deadly signal' \
      "${logs}/${target}.log" | head -n 60 >&2 || true
  fi
  summary+=("$(printf '%-16s execs %-10s exec/s %-7s cov %-6s crashes %s' \
    "${target}" "${execs:-?}" "${rate:-?}" "${cov:-?}" "${crashes}")")
done

echo "== summary (${seconds} s per target; logs in ${logs})"
printf '%s\n' "${summary[@]}"
if [[ "${#failed[@]}" -gt 0 ]]; then
  echo "fuzz.sh: crashes in: ${failed[*]}" >&2
  exit 1
fi
