#!/usr/bin/env bash
# demo.sh: the "run the main job" command. On a fresh Debian 12 machine (as
# root, or with sudo) it installs the dependencies, builds Release, starts
# blendseg-server on a free local port, generates the sample part with
# `blendseg sample`, segments it with `blendseg segment` and prints a summary
# read from the result.json. The server is stopped (SIGTERM, exit 0 expected)
# on success and on failure.
#
# Usage: bash deploy/demo.sh
# Environment: BLENDSEG_BUILD_DIR (default build), BLENDSEG_JOBS (default: the
# number of cores) for the build.
# Output: out/sample-part/ (relative to the repository root):
#   sample.ply        the generated input (with the true segmentation)
#   result.json       the segmentation, written by `blendseg segment`
#   segmentation.ply  the input coloured by patch
#   server.log        the server's log (stderr)
#   segment.log       the client's output
set -euo pipefail

cd "$(dirname "$0")/.."
build_dir="${BLENDSEG_BUILD_DIR:-build}"
jobs="${BLENDSEG_JOBS:-$(nproc)}"
name="sample-part"
out_dir="out/${name}"
server_bin="${build_dir}/bin/blendseg-server"
client_bin="${build_dir}/bin/blendseg"

# Bounds (seconds) on every wait.
start_timeout=30   # for the "listening on" line
health_timeout=30  # for `blendseg health` to report SERVING
segment_timeout=600
stop_timeout=30    # for the server to exit after SIGTERM

server_pid=""
server_out=""  # read end of the server's stdout
server_log="${out_dir}/server.log"

say() { printf '==> %s\n' "$*"; }
die() {
  printf 'demo: error: %s\n' "$*" >&2
  exit 1
}

# show_log FILE: the last lines of FILE on stderr (after a failure).
show_log() {
  if [[ -s "$1" ]]; then
    printf -- '--- last lines of %s ---\n' "$1" >&2
    tail -n 20 "$1" >&2
    printf -- '---\n' >&2
  fi
}

# stop_server: SIGTERM, then wait (bounded) for exit status 0. The server
# holds the write end of its stdout pipe until it exits, so EOF on that pipe
# is the exit notification; `wait` then only collects the status. Returns 1
# when the server did not stop cleanly.
stop_server() {
  local pid="${server_pid}"
  server_pid=""
  [[ -n "${pid}" ]] || return 0
  kill -TERM "${pid}" 2>/dev/null || true
  local read_status=0
  if [[ -n "${server_out}" ]]; then
    while true; do
      IFS= read -r -t "${stop_timeout}" -u "${server_out}" _ || {
        read_status=$?
        break
      }
    done
  else
    read_status=142  # no pipe to wait on (cannot happen after start-up)
  fi
  if [[ "${read_status}" -gt 128 ]]; then
    kill -KILL "${pid}" 2>/dev/null || true
    wait "${pid}" 2>/dev/null || true
    printf 'demo: error: blendseg-server did not exit within %ss of SIGTERM; killed it\n' \
      "${stop_timeout}" >&2
    show_log "${server_log}"
    return 1
  fi
  local status=0
  wait "${pid}" || status=$?
  if [[ "${status}" -ne 0 ]]; then
    printf 'demo: error: blendseg-server exited with status %s (expected 0)\n' "${status}" >&2
    show_log "${server_log}"
    return 1
  fi
  say "blendseg-server stopped (exit 0)"
}

on_exit() {
  local rc=$?
  trap - EXIT
  if [[ -n "${server_pid}" ]]; then
    say "stopping blendseg-server (pid ${server_pid})"
    stop_server || { [[ "${rc}" -ne 0 ]] || rc=1; }
  fi
  if [[ "${rc}" -ne 0 ]]; then
    printf 'demo: FAILED (exit %s)\n' "${rc}" >&2
  fi
  exit "${rc}"
}
trap on_exit EXIT
trap 'printf "demo: interrupted (SIGINT)\n" >&2; exit 130' INT
trap 'printf "demo: terminated (SIGTERM)\n" >&2; exit 143' TERM

# --- 1. dependencies and build ---------------------------------------------
say "installing dependencies (deploy/install-deps.sh)"
bash deploy/install-deps.sh || die "deploy/install-deps.sh failed"

say "building Release into ${build_dir}/ (tests off)"
cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release -DBLENDSEG_BUILD_TESTS=OFF \
  || die "cmake configure failed"
cmake --build "${build_dir}" -j "${jobs}" --target blendseg-server blendseg \
  || die "build failed"
[[ -x "${server_bin}" && -x "${client_bin}" ]] \
  || die "the build did not produce ${server_bin} and ${client_bin}"
command -v python3 >/dev/null 2>&1 \
  || die "python3 not found (deploy/install-deps.sh installs it with python3-numpy)"

mkdir -p "${out_dir}" || die "cannot create ${out_dir}"
# Stale results of an earlier run must not be mistaken for this run's.
rm -f "${out_dir}"/{sample.ply,result.json,segmentation.ply,server.log,segment.log}

# --- 2. server -------------------------------------------------------------
say "starting ${server_bin} --listen 127.0.0.1:0"
# The coprocess's stdout is a pipe to this script: the server prints one line
# "blendseg-server listening on HOST:PORT" once it accepts connections (EOF
# when it dies first). Its log (stderr) goes to server.log.
coproc SERVER { exec "${server_bin}" --listen 127.0.0.1:0 2>"${server_log}"; }
# shellcheck disable=SC2153  # SERVER_PID is set by coproc
server_pid="${SERVER_PID}"
# Bash closes the coprocess's descriptors once it reaps it; read from a copy.
if [[ -n "${SERVER[0]:-}" ]]; then
  exec {server_out}<&"${SERVER[0]}"
fi
line=""
read_status=1  # as at EOF when the server is already gone
if [[ -n "${server_out}" ]]; then
  read_status=0
  read -r -t "${start_timeout}" -u "${server_out}" line || read_status=$?
fi
if [[ "${read_status}" -ne 0 ]]; then
  if [[ "${read_status}" -gt 128 ]]; then
    show_log "${server_log}"
    die "blendseg-server printed no 'listening on' line within ${start_timeout}s"
  fi
  # EOF: the server exited during start-up.
  status=0
  wait "${server_pid}" || status=$?
  server_pid=""
  show_log "${server_log}"
  die "blendseg-server exited during start-up with status ${status}"
fi
if [[ ! "${line}" =~ ^blendseg-server\ listening\ on\ (.+):([0-9]+)$ ]]; then
  show_log "${server_log}"
  die "unexpected first line from blendseg-server: '${line}'"
fi
address="${BASH_REMATCH[1]}:${BASH_REMATCH[2]}"
say "blendseg-server (pid ${server_pid}) listening on ${address}"

# The server listens once it has printed that line, so the first health check
# normally succeeds; retry briefly (bounded) in case it is still warming up.
deadline=$((SECONDS + health_timeout))
until health="$("${client_bin}" health --server "${address}" --timeout 2 2>&1)"; do
  kill -0 "${server_pid}" 2>/dev/null || {
    show_log "${server_log}"
    die "blendseg-server exited before reporting SERVING"
  }
  if ((SECONDS >= deadline)); then
    show_log "${server_log}"
    die "blendseg-server not SERVING after ${health_timeout}s: ${health}"
  fi
  sleep 0.2
done
say "health: ${health}"

# --- 3. sample part and segmentation ----------------------------------------
sample="${out_dir}/sample.ply"
say "generating the sample part"
sample_line="$("${client_bin}" sample "${sample}")" || die "blendseg sample failed"
printf '    %s\n' "${sample_line}"

say "segmenting ${sample} (blendseg segment --out ${out_dir})"
segment_log="${out_dir}/segment.log"
if ! "${client_bin}" segment "${sample}" --out "${out_dir}" --server "${address}" \
  --timeout "${segment_timeout}" >"${segment_log}" 2>&1; then
  show_log "${segment_log}"
  show_log "${server_log}"
  die "blendseg segment failed (client output: ${segment_log})"
fi

# --- 4. summary ---------------------------------------------------------------
say "summary of ${out_dir}/result.json"
python3 - "${out_dir}/result.json" <<'EOF' || die "result.json is missing or malformed"
import collections
import json
import sys

path = sys.argv[1]
try:
    with open(path, encoding="utf-8") as f:
        r = json.load(f)
    faces = r["mesh"]["faces"]
    patches = r["patches"]
    face_patch = r["face_patch"]
    timings = r["timings_ms"]
except (OSError, ValueError, KeyError, TypeError) as e:
    sys.exit(f"demo: error: cannot read {path}: {e}")

problems = []
if len(face_patch) != faces:
    problems.append(f"{len(face_patch)} face labels for {faces} faces")
if not patches:
    problems.append("no patches")
ids = {p["id"] for p in patches}
unknown = sum(1 for i in face_patch if i not in ids)
if unknown:
    problems.append(f"{unknown} faces labelled with a patch id that is not in 'patches'")
if problems:
    sys.exit(f"demo: error: {path}: " + "; ".join(problems))

per_class = collections.Counter(p["class"] for p in patches)
faces_per_class = collections.Counter()
for p in patches:
    faces_per_class[p["class"]] += p["faces"]
print(f"    mesh      {faces} faces, {r['mesh']['vertices']} vertices")
print(f"    patches   {len(patches)}")
for cls in sorted(per_class):
    print(f"      {cls:<12} {per_class[cls]:4d} patches {faces_per_class[cls]:9d} faces")
print("    server time per stage (ms)")
stage_sum = 0.0
for stage, ms in timings.items():
    if stage == "total":
        continue
    stage_sum += ms
    print(f"      {stage:<20} {ms:10.1f}")
print(f"      {'(sum)':<20} {stage_sum:10.1f}")
if "total" in timings:
    print(f"    client wall time    {timings['total']:10.1f} ms")
EOF
if [[ "${sample_line}" =~ ([0-9]+)\ true\ patches ]]; then
  printf '    reference: the sample part has %s true patches\n' "${BASH_REMATCH[1]}"
fi
printf '    files     %s %s %s\n' "${out_dir}/result.json" "${out_dir}/segmentation.ply" \
  "${server_log}"

# --- 5. stop ------------------------------------------------------------------
say "stopping blendseg-server"
stop_server || die "blendseg-server did not shut down cleanly"
say "demo finished"
