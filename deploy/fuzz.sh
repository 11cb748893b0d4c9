#!/usr/bin/env bash
# fuzz.sh: builds the libFuzzer targets of tests/fuzz (clang, ASan + UBSan) in
# their own build dir, seeds their corpora from real meshes and runs each
# target for a fixed time. Exits non-zero when any target crashes (or leaks,
# times out, runs out of memory), naming the target and the input; the
# offending inputs are copied to tests/fuzz/regressions/<target>/, which the
# fuzz_replay_* ctests replay, and printed in base64 (up to 16 KB) so that a
# CI log alone is enough to recover them. deploy/test.sh runs it after ctest.
#
# Usage: bash deploy/fuzz.sh [SECONDS_PER_TARGET]      (default 60)
# Environment:
#   BLENDSEG_FUZZ_BUILD_DIR  build dir (default build-fuzz)
#   BLENDSEG_FUZZ_TARGETS    space-separated subset, e.g. "read_ply mesh_repair"
#   BLENDSEG_FUZZ_JOBS       targets run at the same time (default 1)
#   BLENDSEG_SHARED_DIR      data for the seeds (default ../shared; its
#                            data/gt/*.ply are cropped to SEED_FACES faces)
#   BLENDSEG_JOBS            build parallelism (default: the number of cores)
#   BLENDSEG_FUZZ_FLAGS      extra libFuzzer flags, e.g. "-malloc_limit_mb=8192"
# Needs clang, libclang-rt-14-dev (the libFuzzer runtime) and llvm-14 (its
# llvm-symbolizer names the frames of a crash's stack); deploy/install-deps.sh
# installs them. The corpora grow across runs in <build dir>/fuzz-corpus/<target>/
# (never in the repository); logs are in <build dir>/fuzz-logs/.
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
fuzz_jobs="${BLENDSEG_FUZZ_JOBS:-1}"
if ! [[ "${fuzz_jobs}" =~ ^[1-9][0-9]*$ ]]; then
  echo "fuzz.sh: BLENDSEG_FUZZ_JOBS must be a positive integer, got '${fuzz_jobs}'" >&2
  exit 2
fi
shared_dir="${BLENDSEG_SHARED_DIR:-${root}/../shared}"
targets="${BLENDSEG_FUZZ_TARGETS:-draco_decode read_ply read_obj read_off read_stl mesh_repair segment_request edit_request pipeline}"
seed_faces=300   # small seeds mutate fast; a few hundred faces keep real topology
seed_meshes=4
max_printed_bytes=16384

# Fail early, with the fix, when clang or the libFuzzer runtime is missing.
probe='extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }'
if ! command -v clang++ > /dev/null ||
   ! clang++ -x c++ -fsanitize=fuzzer,address,undefined -o /dev/null - <<< "${probe}" 2> /dev/null; then
  echo "fuzz.sh: clang++ cannot link -fsanitize=fuzzer; run bash deploy/install-deps.sh" \
       "(clang libclang-rt-14-dev llvm-14)" >&2
  exit 2
fi

cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_COMPILER=clang++ -DBLENDSEG_BUILD_TESTS=OFF -DBLENDSEG_BUILD_FUZZERS=ON
cmake --build "${build_dir}" -j "${jobs}" --target blendseg_fuzzers
bin="${build_dir}/bin"
for target in ${targets}; do
  if [[ ! -x "${bin}/fuzz_${target}" ]]; then
    echo "fuzz.sh: unknown target '${target}' (no ${bin}/fuzz_${target})" >&2
    exit 2
  fi
done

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
# llvm-14 installs llvm-symbolizer-14 (the unversioned name comes with the
# "llvm" package), and the sanitizers only look for the unversioned one.
if [[ -z "${ASAN_SYMBOLIZER_PATH:-}" ]]; then
  symbolizer="$(command -v llvm-symbolizer || command -v llvm-symbolizer-14 || true)"
  if [[ -n "${symbolizer}" ]]; then
    export ASAN_SYMBOLIZER_PATH="${symbolizer}" UBSAN_SYMBOLIZER_PATH="${symbolizer}"
  fi
fi

logs="${build_dir}/fuzz-logs"
mkdir -p "${logs}"

# Runs go in the background, at most fuzz_jobs at a time; each one's exit
# status lands in <logs>/<target>.status. A run that is cut short (Ctrl-C,
# SIGTERM) takes its fuzzers with it.
declare -A running=()   # PID -> target
stop_running() {
  [[ ${#running[@]} -eq 0 ]] || kill "${!running[@]}" 2> /dev/null || true
}
trap stop_running EXIT
trap 'stop_running; exit 130' INT
trap 'stop_running; exit 143' TERM

start_target() {
  local target="$1"
  local corpus="${build_dir}/fuzz-corpus/${target}"
  local artifacts="${build_dir}/fuzz-artifacts/${target}"
  mkdir -p "${corpus}" "${artifacts}"
  rm -f "${artifacts}"/* "${logs}/${target}.status"
  # The first directory receives the new inputs; the others only seed it.
  local seed_dirs=() dir
  for dir in "tests/fuzz/seeds/${target}" "${generated}/${target}" "tests/fuzz/regressions/${target}"; do
    [[ -d "${dir}" ]] && seed_dirs+=("${dir}")
  done
  echo "== fuzz_${target}: ${seconds} s"
  "${bin}/fuzz_${target}" -max_total_time="${seconds}" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="${artifacts}/" ${BLENDSEG_FUZZ_FLAGS:-} \
    "${corpus}" "${seed_dirs[@]}" > "${logs}/${target}.log" 2>&1 &
  running[$!]="${target}"
}

# wait_one: waits for any running fuzzer and records its exit status.
wait_one() {
  local pid="" status=0
  wait -n -p pid "${!running[@]}" || status=$?
  echo "${status}" > "${logs}/${running[${pid}]}.status"
  unset "running[${pid}]"
}

for target in ${targets}; do
  [[ ${#running[@]} -lt ${fuzz_jobs} ]] || wait_one
  start_target "${target}"
done
while [[ ${#running[@]} -gt 0 ]]; do
  wait_one
done

failed=()
summary=()
for target in ${targets}; do
  log="${logs}/${target}.log"
  status="$(cat "${logs}/${target}.status" 2> /dev/null || echo "?")"
  # The last status line: "#<execs> DONE cov: .. ft: .. corp: .. exec/s: ..".
  line="$(grep -E '^#[0-9]+' "${log}" | tail -n 1 || true)"
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "${log}")"
  rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "${log}")"
  cov="$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<< "${line}")"
  corpus_files="$(find "${build_dir}/fuzz-corpus/${target}" -type f | wc -l)"
  crashes=0
  if [[ "${status}" != 0 ]]; then
    failed+=("${target}")
    regressions="tests/fuzz/regressions/${target}"
    echo "fuzz.sh: fuzz_${target} FAILED (exit ${status}); log ${log}:" >&2
    grep -E -A40 '^==[0-9]+== ?ERROR|runtime error|fuzz invariant failed|deadly signal' \
      "${log}" | head -n 60 >&2 || true
    for input in "${build_dir}/fuzz-artifacts/${target}"/*; do
      [[ -f "${input}" ]] || continue
      crashes=$((crashes + 1))
      mkdir -p "${regressions}"
      cp "${input}" "${regressions}/"
      saved="${regressions}/$(basename "${input}")"
      size="$(stat -c %s "${input}")"
      echo "fuzz.sh: fuzz_${target} failed on input ${saved} (${size} bytes);" \
           "reproduce: ${bin}/fuzz_${target} ${saved}" >&2
      if [[ "${size}" -gt 0 && "${size}" -le "${max_printed_bytes}" ]]; then
        echo "fuzz.sh: the input in base64 (base64 -d > $(basename "${input}")):" >&2
        base64 -w 76 "${input}" >&2
      fi
    done
    if [[ "${crashes}" -eq 0 ]]; then
      echo "fuzz.sh: fuzz_${target} failed without saving an input; see ${log}" >&2
    fi
  fi
  summary+=("$(printf '%-16s execs %-10s exec/s %-7s cov %-6s corpus %-6s crashes %s' \
    "${target}" "${execs:-?}" "${rate:-?}" "${cov:-?}" "${corpus_files}" "${crashes}")")
done

echo "== summary (${seconds} s per target, ${fuzz_jobs} at a time; logs in ${logs})"
printf '%s\n' "${summary[@]}"
if [[ "${#failed[@]}" -gt 0 ]]; then
  echo "fuzz.sh: crashes in: ${failed[*]}" >&2
  exit 1
fi
