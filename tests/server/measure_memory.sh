#!/usr/bin/env bash
# measure_memory.sh: the peak memory of one Segment job, as measured for the
# memory guard's estimate (server/memory_guard.h). For each mesh it starts a
# fresh blendseg-server (one worker) on 127.0.0.1:0, reads its VmHWM once it
# serves, sends the mesh with `blendseg segment`, and reads VmHWM again.
#
# Usage: tests/server/measure_memory.sh [--raw | --edit OP] BUILD_DIR MESH...
# Prints one line per mesh: faces, idle VmHWM, peak VmHWM, peak - idle, and
# the job's accounted peak (what its C++ allocations held at most, the
# figure its reservation limits; from the server's debug log), in KiB.
# --raw sends each mesh as a RawMesh with BUILD_DIR/bin/raw_segment_tool
# (cmake --build BUILD_DIR --target raw_segment_tool) instead of Draco.
# --edit OP sends `blendseg edit MESH --OP` instead (OP: sharpen, scale=2,
# radius=1, ...: the flag without its dashes, '=' before its value).
set -euo pipefail

raw=0
edit=
if [[ ${1:-} == --raw ]]; then
  raw=1
  shift
elif [[ ${1:-} == --edit ]]; then
  edit=$2
  shift 2
fi
if [[ $# -lt 2 ]]; then
  echo "usage: $0 [--raw] BUILD_DIR MESH..." >&2
  exit 2
fi
build=$1
shift
server_bin=$build/bin/blendseg-server
client_bin=$build/bin/blendseg
raw_bin=$build/bin/raw_segment_tool
work=$(mktemp -d)
server_pid=
cleanup() {
  if [[ -n $server_pid ]]; then kill "$server_pid" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

hwm_kib() { awk '/^VmHWM:/ {print $2}' "/proc/$1/status"; }

printf '%-40s %10s %12s %12s %12s %12s\n' mesh faces idle_kib peak_kib job_kib accounted_kib
for mesh in "$@"; do
  # No budget: nothing is refused, the job's account still counts.
  "$server_bin" --listen 127.0.0.1:0 --workers 1 --max-memory 0 --log-level debug \
    >"$work/listen" 2>"$work/server.log" &
  server_pid=$!
  port=
  for _ in $(seq 100); do
    port=$(sed -n 's/^blendseg-server listening on .*:\([0-9][0-9]*\)$/\1/p' "$work/listen")
    [[ -n $port ]] && break
    sleep 0.1
  done
  [[ -n $port ]] || { echo "server did not start" >&2; cat "$work/server.log" >&2; exit 1; }
  "$client_bin" health --server "127.0.0.1:$port" >/dev/null
  idle=$(hwm_kib "$server_pid")
  if [[ -n $edit ]]; then
    # shellcheck disable=SC2086
    "$client_bin" edit "$mesh" --${edit/=/ } --server "127.0.0.1:$port" --out "$work/out" \
      >/dev/null 2>&1 || echo "$(basename "$mesh"): the edit failed" >&2
    faces=$(sed -n 's/.* rpc=Edit .* faces=\([0-9]*\) .*/\1/p' "$work/server.log" | tail -1)
  elif [[ $raw == 1 ]]; then
    faces=$("$raw_bin" "$mesh" "127.0.0.1:$port")
  else
    "$client_bin" segment "$mesh" --server "127.0.0.1:$port" --out "$work/out" >/dev/null 2>&1
    faces=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["mesh"]["faces"])' \
            "$work/out/result.json")
  fi
  peak=$(hwm_kib "$server_pid")
  accounted=$(sed -n 's/.* memory peak [0-9.]* MiB (\([0-9]*\) bytes).*/\1/p' "$work/server.log" |
              tail -1)
  printf '%-40s %10s %12s %12s %12s %12s\n' "$(basename "$mesh")" "$faces" "$idle" "$peak" \
         "$((peak - idle))" "$(( ${accounted:-0} / 1024 ))"
  kill "$server_pid"
  wait "$server_pid" || true
  server_pid=
done
