#!/usr/bin/env bash
# container-smoke.sh: builds the service image from deploy/Dockerfile and
# checks it end to end, with Debian packages only: no Docker engine and no
# registry. podman builds and runs the image; the two base images that the
# Dockerfile's FROM lines name are made locally with debootstrap. Slow (the
# image build compiles the project): an engineer runs it after changing the
# Dockerfile or the runtime dependencies; CI does not.
#
# Usage: bash deploy/container-smoke.sh [options]         (as root)
#   --workdir DIR     scratch space: base root filesystems, podman storage
#                     (containers-storage; kept between runs as the layer
#                     cache), the source clone and the run's logs and outputs
#                     (default /var/tmp/blendseg-container-smoke)
#   --client BIN      host-built client for the checks (default
#                     build/bin/blendseg when it exists); "image": the image's
#                     own client, in a second container on the host network
#                     (also the default when there is no build/bin/blendseg)
#   --mesh FILE       mesh to segment (default: `blendseg sample`'s part)
#   --mirror URL      Debian mirror for debootstrap and the images' sources
#                     (default http://deb.debian.org/debian; security updates
#                     come from http://deb.debian.org/debian-security)
#   --image NAME      check this image (in DIR's storage, e.g. from podman
#                     load) instead of building one; skips steps 2 and 3
#   --fresh           recreate the base images and build without layer cache
#   --purge           at the end, delete the images, the storage and every
#                     other file under DIR
#   --no-install      do not apt-get install podman and friends
#   --nice N          niceness of debootstrap and the image build (default 10,
#                     so that a shared machine stays usable)
#
# Steps: (1) apt-get install podman runc debootstrap slirp4netns (and curl,
# git, python3 for the checks); (2) debootstrap --variant=minbase bookworm,
# imported as docker.io/library/debian:bookworm and, with the files that
# debian:bookworm-slim leaves out, as docker.io/library/debian:bookworm-slim;
# both configured like the official images (deb822 sources with updates and
# security, apt's cache cleaned after each install); (3) podman build of a
# fresh `git clone` of this repository (HEAD: committed sources only) with the
# working tree's deploy/Dockerfile; (4) checks of the image, then of a running
# container, started as the Kubernetes Deployment runs it (read-only root, no
# capabilities, memory limit 1536 MiB, metrics on 9090).
#
# Checks: image config (USER 10001:10001, EXPOSE 50051 and 9090, HEALTHCHECK,
# exec-form ENTRYPOINT); no compiler, -dev package or apt cache in the image;
# ldd finds every library of both binaries; deploy/check-dockerfile.sh passes
# inside the image (its dpkg database, its binaries); the server reports
# "listening" and the image's HEALTHCHECK passes (podman healthcheck run); the
# server process is PID 1 with uid/gid 10001; `blendseg health`, `info` and
# `segment` from the host through the published port (result.json covers
# every input face); /metrics counts the Segment call and its faces, and its
# memory budget is 80 % of the container's limit; `podman stop` (SIGTERM)
# during a second Segment call: the call completes, the server exits 0 before
# the stop timeout. Prints the timings and the image size; exit status 1 when
# a check failed, 2 on a usage error.
#
# Environment quirks handled here (each found on a 2-core VM): crun 1.8 refuses
# hybrid cgroup v1/v2 hosts ("cgroups in hybrid mode not supported"), so the
# runtime is runc; without CAP_SYS_RESOURCE podman's default rlimits (nofile
# and nproc 1048576) cannot be set ("setrlimit RLIMIT_NOFILE: Operation not
# permitted"), so --ulimit passes values at or below the current hard limits;
# without iptables podman has no bridge network, so builds use the host's
# network and the container slirp4netns (ports published on 127.0.0.1).
# HEALTHCHECK only survives `podman build --format docker` (OCI images have
# no healthcheck field).
set -euo pipefail

repo="$(cd "$(dirname "$0")/.." && pwd)"
workdir=/var/tmp/blendseg-container-smoke
client_bin=""
mesh=""
given_image=""
mirror=http://deb.debian.org/debian
security_mirror=http://deb.debian.org/debian-security
fresh=0
purge=0
install=1
niceness=10

# usage [STATUS]: the option list; on stderr unless STATUS is 0.
usage() {
  local status="${1:-2}"
  if [[ "${status}" -eq 0 ]]; then
    sed -n '/^# Usage:/,/^# Steps:/{/^# Steps:/d;s/^# \{0,1\}//;p}' "$0"
  else
    sed -n '/^# Usage:/,/^# Steps:/{/^# Steps:/d;s/^# \{0,1\}//;p}' "$0" >&2
  fi
  exit "${status}"
}
while [[ $# -gt 0 ]]; do
  case "$1" in
    --workdir) [[ $# -ge 2 ]] || usage; workdir="$2"; shift 2 ;;
    --client) [[ $# -ge 2 ]] || usage; client_bin="$2"; shift 2 ;;
    --mesh) [[ $# -ge 2 ]] || usage; mesh="$2"; shift 2 ;;
    --mirror) [[ $# -ge 2 ]] || usage; mirror="$2"; shift 2 ;;
    --image) [[ $# -ge 2 ]] || usage; given_image="$2"; shift 2 ;;
    --nice) [[ $# -ge 2 && "$2" =~ ^-?[0-9]+$ ]] || usage; niceness="$2"; shift 2 ;;
    --fresh) fresh=1; shift ;;
    --purge) purge=1; shift ;;
    --no-install) install=0; shift ;;
    -h | --help) usage 0 ;;
    *) echo "container-smoke: unknown argument '$1'" >&2; usage ;;
  esac
done

# Bounds (seconds) on every wait.
listen_timeout=60    # container start to the server's "listening" line
call_timeout=600     # each client call (segment of a large mesh)
grace_ms=10000       # the server's --shutdown-grace-ms (its default)
stop_timeout=20      # podman stop: SIGTERM, then SIGKILL after this

dockerfile="${repo}/deploy/Dockerfile"
image=localhost/blendseg:smoke
base_full=docker.io/library/debian:bookworm
base_slim=docker.io/library/debian:bookworm-slim
memory_limit_mib=1536  # deploy/k8s/deployment.yaml's limit

say() { printf '==> %s\n' "$*"; }
die() {
  printf 'container-smoke: error: %s\n' "$*" >&2
  exit 1
}

failures=()
passed=0
pass() {
  passed=$((passed + 1))
  printf '  ok    %s\n' "$*"
}
fail() {
  failures+=("$*")
  printf '  FAIL  %s\n' "$*"
}
# check OK_MESSAGE FAIL_MESSAGE COMMAND...: pass or fail by COMMAND's status.
check() {
  local ok="$1" bad="$2"
  shift 2
  if "$@"; then pass "${ok}"; else fail "${bad}"; fi
}
# same_number A B: whether A and B are the same number (Prometheus may print
# 1288490188 as 1.288490188e+09); false when either is empty.
same_number() {
  [[ -n "$1" && -n "$2" ]] && awk -v a="$1" -v b="$2" 'BEGIN { exit !(a + 0 == b + 0) }'
}
# contains TEXT PART...: whether TEXT contains every PART.
contains() {
  local text="$1" part
  shift
  for part in "$@"; do
    [[ "${text}" == *"${part}"* ]] || return 1
  done
}

# Timings, from bash's microsecond clock.
now_us() { local t="${EPOCHREALTIME}"; printf '%s' "${t/./}"; }
seconds_since() { awk -v a="$1" -v b="$(now_us)" 'BEGIN { printf "%.1f", (b - a) / 1e6 }'; }
timings=()
record() { timings+=("$(printf '%-34s %8s s' "$1" "$2")"); }

[[ "$(id -u)" -eq 0 ]] || die "run as root (debootstrap and rootful podman need it)"
[[ -d /proc/sys ]] || die "needs Linux"

mkdir -p "${workdir}"
workdir="$(cd "${workdir}" && pwd)"
store="${workdir}/storage"
run_dir="${workdir}/run"   # this run's logs and outputs
src="${workdir}/src"
rootfs="${workdir}/rootfs"
# One run at a time per DIR: they would share the storage and run/.
exec {lock_fd}>"${workdir}/lock"
flock -n "${lock_fd}" || die "another container-smoke.sh is using ${workdir}"
rm -rf "${run_dir}"
mkdir -p "${run_dir}"

# --- 1. packages ------------------------------------------------------------
packages=(podman runc debootstrap slirp4netns curl git python3)
if [[ "${install}" -eq 1 ]]; then
  missing=()
  for pkg in "${packages[@]}"; do
    status="$(dpkg-query -W -f='${db:Status-Status}' "${pkg}" 2>/dev/null || true)"
    [[ "${status}" == "installed" ]] || missing+=("${pkg}")
  done
  if [[ ${#missing[@]} -gt 0 ]]; then
    say "installing ${missing[*]}"
    t="$(now_us)"
    DEBIAN_FRONTEND=noninteractive apt-get update -q >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}" \
      >"${run_dir}/apt-get.log" 2>&1 || { tail -n 20 "${run_dir}/apt-get.log" >&2; die "apt-get install failed"; }
    record "apt-get install" "$(seconds_since "${t}")"
  fi
fi
for tool in "${packages[@]}"; do
  command -v "${tool}" >/dev/null 2>&1 || die "${tool} not found (drop --no-install?)"
done

# Every podman call uses this script's own storage and state, not the
# machine's, so that it neither sees nor disturbs other containers.
podman_cmd=(podman --root "${store}/graph" --runroot "${store}/run" --tmpdir "${store}/tmp"
  --storage-driver overlay --runtime runc --cgroup-manager cgroupfs --events-backend file)
# No bridge network is used; naming netavark keeps podman from validating (and
# warning about) CNI configs whose plugins are not installed.
[[ -x /usr/lib/podman/netavark ]] && podman_cmd+=(--network-backend netavark)
pm() { "${podman_cmd[@]}" "$@"; }
# Resource limits the runtime can set: at most the current hard limits
# (podman itself lowers nproc to 32768 at start).
hard_nofile="$(ulimit -Hn)"
hard_nproc="$(ulimit -Hu)"
[[ "${hard_nofile}" == unlimited || "${hard_nofile}" -gt 1048576 ]] && hard_nofile=1048576
[[ "${hard_nproc}" == unlimited || "${hard_nproc}" -gt 32768 ]] && hard_nproc=32768
ulimits=(--ulimit "nofile=${hard_nofile}:${hard_nofile}" --ulimit "nproc=${hard_nproc}:${hard_nproc}")

container=""
logs_pid=""
cleanup() {
  local rc=$?
  trap - EXIT
  if [[ -n "${logs_pid}" ]]; then
    kill "${logs_pid}" 2>/dev/null || true
    wait "${logs_pid}" 2>/dev/null || true
  fi
  if [[ -n "${container}" ]]; then
    pm logs "${container}" >"${run_dir}/server.log" 2>&1 || true
    pm rm -f -t 0 "${container}" >>"${run_dir}/podman.log" 2>&1 || true
  fi
  # An interrupted build leaves its working containers behind; the storage
  # is this script's own, so every one of them is a leftover.
  local -a leftovers
  mapfile -t leftovers < <(pm ps -a -q --external 2>/dev/null || true)
  if [[ ${#leftovers[@]} -gt 0 ]]; then
    pm rm -f "${leftovers[@]}" >>"${run_dir}/podman.log" 2>&1 || true
  fi
  if [[ "${purge}" -eq 1 ]]; then
    say "purging ${workdir}"
    pm system reset --force >/dev/null 2>&1 || true
    rm -rf "${store}" "${rootfs}" "${rootfs}-slim" "${src}" "${run_dir}"
  fi
  exit "${rc}"
}
trap cleanup EXIT
trap 'echo "container-smoke: interrupted" >&2; exit 130' INT TERM

say "podman $(podman --version | awk '{print $3}'), $(runc --version | head -n 1), storage ${store}"

# --- 2. base images ---------------------------------------------------------
# The rootfs is configured like the official images (debuerreotype): apt
# sources with updates and security, the apt cache emptied after every
# install, no translations; the slim variant also drops documentation, man
# pages and locales, now and in packages installed later.
write_apt_config() {
  local root="$1"
  rm -f "${root}/etc/apt/sources.list"
  cat >"${root}/etc/apt/sources.list.d/debian.sources" <<EOF
Types: deb
URIs: ${mirror}
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: ${security_mirror}
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
  local clean='"rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true";'
  cat >"${root}/etc/apt/apt.conf.d/docker-clean" <<EOF
DPkg::Post-Invoke { ${clean} };
APT::Update::Post-Invoke { ${clean} };
Dir::Cache::pkgcache "";
Dir::Cache::srcpkgcache "";
EOF
  echo 'Acquire::Languages "none";' >"${root}/etc/apt/apt.conf.d/docker-no-languages"
  echo 'Acquire::GzipIndexes "true";' >"${root}/etc/apt/apt.conf.d/docker-gzip-indexes"
  echo 'Apt::AutoRemove::SuggestsImportant "false";' >"${root}/etc/apt/apt.conf.d/docker-autoremove-suggests"
  echo 'force-unsafe-io' >"${root}/etc/dpkg/dpkg.cfg.d/docker-apt-speedup"
  # Left by debootstrap; a container gets its own from the runtime.
  rm -rf "${root}"/var/cache/apt/archives/*.deb "${root}"/var/cache/apt/*.bin \
    "${root}"/var/lib/apt/lists/* "${root}/etc/resolv.conf" "${root}/etc/hostname"
  mkdir -p "${root}/var/lib/apt/lists/partial"
  find "${root}/var/log" -type f -exec truncate -s 0 {} +
}

slimify() {
  local root="$1"
  cat >"${root}/etc/dpkg/dpkg.cfg.d/docker" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/linda/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
path-exclude /usr/share/man/*
EOF
  find "${root}/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete
  find "${root}/usr/share/doc" -mindepth 1 -type d -empty -delete
  rm -rf "${root}"/usr/share/{groff,info,linda,lintian,man}/*
  find "${root}/usr/share/locale" -mindepth 1 -maxdepth 1 -not -name locale.alias -exec rm -rf {} +
}

import_rootfs() {
  local root="$1" tag="$2"
  tar --numeric-owner --xattrs -C "${root}" --exclude='./dev/*' --exclude='./proc/*' \
    --exclude='./sys/*' -c . \
    | pm import --quiet --change 'CMD ["bash"]' \
        --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        - "${tag}" >/dev/null
}

make_base_images() {
  if [[ "${fresh}" -eq 1 ]] || ! pm image exists "${base_full}" || ! pm image exists "${base_slim}"; then
    say "creating ${base_full} and ${base_slim} (debootstrap --variant=minbase bookworm ${mirror})"
    t="$(now_us)"
    rm -rf "${rootfs}" "${rootfs}-slim"
    nice -n "${niceness}" debootstrap --variant=minbase bookworm "${rootfs}" "${mirror}" \
      >"${run_dir}/debootstrap.log" 2>&1 \
      || { tail -n 20 "${run_dir}/debootstrap.log" >&2; die "debootstrap failed (${run_dir}/debootstrap.log)"; }
    write_apt_config "${rootfs}"
    cp -a "${rootfs}" "${rootfs}-slim"
    slimify "${rootfs}-slim"
    pm rmi -f "${base_full}" "${base_slim}" >/dev/null 2>&1 || true
    import_rootfs "${rootfs}" "${base_full}"
    import_rootfs "${rootfs}-slim" "${base_slim}"
    rm -rf "${rootfs}" "${rootfs}-slim"
    record "base images (debootstrap + import)" "$(seconds_since "${t}")"
  else
    say "reusing ${base_full} and ${base_slim} (--fresh recreates them)"
  fi
}

# --- 3. image build ---------------------------------------------------------
build_image() {
  # A clone, so that build trees and uncommitted edits of the working tree stay
  # out of the context; the Dockerfile under test is the working tree's.
  rm -rf "${src}"
  git clone -q "${repo}" "${src}" || die "git clone ${repo} failed"
  commit="$(git -C "${src}" rev-parse --short HEAD)"
  if ! git -C "${repo}" diff --quiet HEAD -- deploy/Dockerfile 2>/dev/null; then
    say "note: deploy/Dockerfile has uncommitted changes; building with them"
  fi
  if ! git -C "${repo}" diff --quiet HEAD -- deploy/install-deps.sh 2>/dev/null; then
    say "note: deploy/install-deps.sh has uncommitted changes; the image uses HEAD's"
  fi

  say "building ${image} from ${commit} (log: ${run_dir}/build.log)"
  t="$(now_us)"
  cache=()
  [[ "${fresh}" -eq 1 ]] && cache=(--no-cache)
  set +e
  nice -n "${niceness}" "${podman_cmd[@]}" build --format docker --pull=never --network host "${ulimits[@]}" \
    "${cache[@]}" -f "${dockerfile}" -t "${image}" "${src}" 2>&1 \
    | tee "${run_dir}/build.log" | grep --line-buffered -E '^(\[[0-9]+/[0-9]+\] )?STEP [0-9]+/[0-9]+: '
  build_status="${PIPESTATUS[0]}"
  set -e
  [[ "${build_status}" -eq 0 ]] || { tail -n 30 "${run_dir}/build.log" >&2; die "podman build failed (${run_dir}/build.log)"; }
  record "image build" "$(seconds_since "${t}")"
  # The images this build superseded (the layers it reused have children
  # and stay, as the cache of the next build).
  pm image prune -f --filter "until=$(( $(seconds_since "${t}" | cut -d. -f1) + 1 ))s" >/dev/null
}

if [[ -n "${given_image}" ]]; then
  image="${given_image}"
  pm image exists "${image}" || die "no image ${image} in ${store}"
  say "checking ${image} (--image: no base images, no build)"
else
  make_base_images
  build_image
fi

# --- 4. image checks --------------------------------------------------------
say "checking the image"
size_bytes="$(pm image inspect --format '{{.Size}}' "${image}")"
image_size="$(awk -v s="${size_bytes}" 'BEGIN { printf "%.1f MB", s / 1e6 }')"
if slim_bytes="$(pm image inspect --format '{{.Size}}' "${base_slim}" 2>/dev/null)"; then
  image_size+="$(awk -v s="${size_bytes}" -v b="${slim_bytes}" \
    'BEGIN { printf " (%.1f MB debian:bookworm-slim + %.1f MB)", b / 1e6, (s - b) / 1e6 }')"
fi

config_user="$(pm image inspect --format '{{.Config.User}}' "${image}")"
check "USER ${config_user}" "image USER is '${config_user}', expected 10001:10001" \
  [ "${config_user}" = 10001:10001 ]
ports="$(pm image inspect --format '{{json .Config.ExposedPorts}}' "${image}")"
check "EXPOSE ${ports}" "image exposes ${ports}, expected 50051/tcp and 9090/tcp" \
  contains "${ports}" '"50051/tcp"' '"9090/tcp"'
health_config="$(pm image inspect --format '{{json .HealthCheck}}' "${image}")"
check "HEALTHCHECK ${health_config}" \
  "image has no HEALTHCHECK running blendseg health (${health_config}; built without --format docker?)" \
  contains "${health_config}" '"blendseg","health"'
entrypoint="$(pm image inspect --format '{{json .Config.Entrypoint}}' "${image}")"
check "ENTRYPOINT ${entrypoint}" "ENTRYPOINT is ${entrypoint}" \
  [ "${entrypoint}" = '["blendseg-server","--listen","0.0.0.0:50051"]' ]

# in_image CMD: runs the shell command CMD as root in a throwaway container
# (root: the image's user cannot read all of apt's directories).
in_image() {
  pm run --rm --pull=never --network none --no-healthcheck --user 0:0 "${ulimits[@]}" \
    --entrypoint bash "${image}" -c "$1" 2>&1 || echo "(podman run failed: exit $?)"
}
# shellcheck disable=SC2016  # expanded by the shell in the container
toolchain="$(in_image 'for t in cc c++ gcc g++ clang cmake ninja make protoc; do command -v "$t" || true; done')"
check "no compiler or build tool in the image" "build tools in the image: ${toolchain//$'\n'/ }" \
  [ -z "${toolchain}" ]
dev_packages="$(in_image "dpkg-query -W -f '\${Package}\n' | grep -E -- '-dev(:|\$)' || true")"
check "no -dev package in the image" "-dev packages in the image: ${dev_packages//$'\n'/ }" \
  [ -z "${dev_packages}" ]
# apt's empty lock files may stay.
apt_leftovers="$(in_image 'find /var/lib/apt/lists /var/cache/apt -type f -not -name lock')"
check "no apt lists or downloaded packages left" \
  "apt files left in the image: $(wc -l <<<"${apt_leftovers}") (e.g. $(head -n 1 <<<"${apt_leftovers}"))" \
  [ -z "${apt_leftovers}" ]
unresolved="$(in_image 'ldd /usr/local/bin/blendseg-server /usr/local/bin/blendseg | grep "not found" || true')"
check "ldd resolves every library of both binaries" \
  "libraries missing in the image: ${unresolved//$'\n'/ }" [ -z "${unresolved}" ]
# The Dockerfile check against the image's own binaries and dpkg database:
# the runtime packages equal the owners of what the binaries load, here.
if check_out="$(pm run --rm --pull=never --network none --no-healthcheck "${ulimits[@]}" \
     -v "${repo}/deploy/check-dockerfile.sh:/check/check-dockerfile.sh:ro" \
     -v "${dockerfile}:/check/Dockerfile:ro" --entrypoint bash "${image}" \
     /check/check-dockerfile.sh /usr/local/bin/blendseg-server /usr/local/bin/blendseg \
     /check/Dockerfile 2>&1)"; then
  pass "deploy/check-dockerfile.sh inside the image: $(sed -n 2p <<<"${check_out}" | sed 's/^ *//')"
else
  fail "deploy/check-dockerfile.sh inside the image: ${check_out//$'\n'/ }"
fi

# --- 5. container -----------------------------------------------------------
# The Deployment's constraints: read-only root, no capabilities, no privilege
# escalation, a memory limit; ports published on loopback only, host ports
# chosen by podman.
say "starting a container (slirp4netns; read-only, --cap-drop ALL, --memory ${memory_limit_mib}m)"
t="$(now_us)"
# podman's own messages (without systemd it cannot schedule the healthcheck
# timer, and says so) go to podman.log; the checks run the healthcheck.
container="$(pm run -d --pull=never --name "blendseg-smoke-$$" --network slirp4netns \
  -p 127.0.0.1::50051 -p 127.0.0.1::9090 --read-only --cap-drop ALL \
  --security-opt no-new-privileges --memory "${memory_limit_mib}m" "${ulimits[@]}" \
  "${image}" --metrics-listen 0.0.0.0:9090 --shutdown-grace-ms "${grace_ms}" \
  2>>"${run_dir}/podman.log")" \
  || { tail -n 5 "${run_dir}/podman.log" >&2; die "podman run failed (${run_dir}/podman.log)"; }
# The server prints "blendseg-server listening on ..." once it accepts
# connections; following the log is the notification (EOF: it exited).
exec {logs_fd}< <(exec "${podman_cmd[@]}" logs -f "${container}" 2>&1)
logs_pid=$!
listening=0
deadline=$((SECONDS + listen_timeout))
while ((SECONDS < deadline)) && IFS= read -r -t "$((deadline - SECONDS))" -u "${logs_fd}" line; do
  if [[ "${line}" == "blendseg-server listening on "* ]]; then
    listening=1
    break
  fi
done
kill "${logs_pid}" 2>/dev/null || true
wait "${logs_pid}" 2>/dev/null || true
logs_pid=""
exec {logs_fd}<&-
if [[ "${listening}" -ne 1 ]]; then
  pm logs "${container}" 2>&1 | tail -n 20 >&2
  die "the server printed no 'listening on' line within ${listen_timeout}s (state: $(pm inspect --format '{{.State.Status}} exit {{.State.ExitCode}}' "${container}"))"
fi
# The image's own HEALTHCHECK command, run by podman inside the container.
if health_out="$(pm healthcheck run "${container}" 2>&1)"; then
  record "container start to healthy" "$(seconds_since "${t}")"
  pass "podman healthcheck run: ${health_out:-healthy}"
else
  fail "podman healthcheck run after 'listening': ${health_out}"
fi
health_state="$(pm inspect --format '{{.State.Health.Status}}' "${container}" 2>/dev/null || true)"
check "State.Health.Status ${health_state}" "State.Health.Status is '${health_state}', expected healthy" \
  [ "${health_state}" = healthy ]

grpc_addr="$(pm port "${container}" 50051/tcp)"
metrics_addr="$(pm port "${container}" 9090/tcp)"
say "published: gRPC ${grpc_addr}, metrics ${metrics_addr}"

proc_status="$(pm exec "${container}" cat /proc/1/status 2>&1)" || true
uid_line="$(grep '^Uid:' <<<"${proc_status}" | tr -s '[:space:]' ' ')" || true
gid_line="$(grep '^Gid:' <<<"${proc_status}" | tr -s '[:space:]' ' ')" || true
# Real, effective, saved and filesystem ids.
check "PID 1 runs as uid/gid 10001 (${uid_line% }, ${gid_line% })" \
  "PID 1 ids: '${uid_line}' '${gid_line}', expected 10001 throughout" \
  [ "${uid_line}${gid_line}" = "Uid: 10001 10001 10001 10001 Gid: 10001 10001 10001 10001 " ]
pid1="$(pm exec "${container}" cat /proc/1/comm 2>&1)" || true
check "PID 1 is blendseg-server (gets SIGTERM directly)" "PID 1 is '${pid1}', not blendseg-server" \
  [ "${pid1}" = blendseg-server ]

# The client: the host's, or the image's own on the host network.
if [[ -z "${client_bin}" && -x "${repo}/build/bin/blendseg" ]]; then
  client_bin="${repo}/build/bin/blendseg"
fi
if [[ -n "${client_bin}" && "${client_bin}" != image ]]; then
  [[ -x "${client_bin}" ]] || die "--client ${client_bin} is not executable"
  client=("${client_bin}")
  say "client: ${client_bin} (host)"
else
  client=(pm run --rm --pull=never --network host --user "$(id -u):$(id -g)" "${ulimits[@]}"
    --no-healthcheck -v "${run_dir}:${run_dir}" --entrypoint blendseg "${image}")
  say "client: the image's blendseg, in a host-network container"
fi

if out="$("${client[@]}" health --server "${grpc_addr}" --timeout 10 2>&1)"; then
  pass "blendseg health: ${out}"
else
  fail "blendseg health --server ${grpc_addr}: ${out}"
fi
if out="$("${client[@]}" info --server "${grpc_addr}" --timeout 10 2>&1)"; then
  pass "blendseg info: $(grep -m 1 '^version' <<<"${out}" | tr -s ' ')"
else
  fail "blendseg info --server ${grpc_addr}: ${out}"
fi

input="${run_dir}/input.${mesh##*.}"
if [[ -n "${mesh}" ]]; then
  [[ -r "${mesh}" ]] || die "cannot read --mesh ${mesh}"
  cp "${mesh}" "${input}"
else
  input="${run_dir}/sample.ply"
  "${client[@]}" sample "${input}" >/dev/null || die "blendseg sample failed"
fi
segment_faces=""
t="$(now_us)"
if out="$("${client[@]}" segment "${input}" --out "${run_dir}/segment" --server "${grpc_addr}" \
     --timeout "${call_timeout}" 2>&1)"; then
  segment_seconds="$(seconds_since "${t}")"
  record "segment $(basename "${mesh:-sample.ply}")" "${segment_seconds}"
  # The result must cover every input face with a patch.
  if summary="$(python3 - "${run_dir}/segment/result.json" <<'EOF'
import collections, json, sys
r = json.load(open(sys.argv[1]))
faces = r["mesh"]["faces"]
assert faces > 0 and len(r["face_patch"]) == faces, "face_patch does not cover the faces"
ids = {p["id"] for p in r["patches"]}
assert all(f in ids for f in r["face_patch"]), "face_patch names unknown patches"
kinds = collections.Counter(p["class"] for p in r["patches"])
print(f"{faces} faces, {len(ids)} patches (" +
      ", ".join(f"{n} {k}" for k, n in sorted(kinds.items())) + ")")
EOF
  )"; then
    segment_faces="${summary%% faces*}"
    pass "blendseg segment in ${segment_seconds} s: ${summary}"
  else
    fail "blendseg segment: bad result.json: ${summary}"
  fi
else
  fail "blendseg segment --server ${grpc_addr}: ${out}"
fi

if metrics="$(curl -fsS --max-time 10 "http://${metrics_addr}/metrics" 2>&1)"; then
  # Exactly one Segment call has been made; the budget is 80 % of the limit.
  requests="$(awk '/^blendseg_requests_total\{/ && /Segment/ && /OK/ { n += $NF } END { print n + 0 }' <<<"${metrics}")"
  check "/metrics: blendseg_requests_total counts the Segment call (1)" \
    "/metrics: Segment OK requests = ${requests}, expected 1: $(grep '^blendseg_requests_total' <<<"${metrics}" | tr '\n' ' ')" \
    [ "${requests}" -eq 1 ]
  faces_total="$(awk '/^blendseg_faces_processed_total/ { print $NF }' <<<"${metrics}")"
  check "/metrics: blendseg_faces_processed_total ${faces_total} = the mesh's faces" \
    "/metrics: blendseg_faces_processed_total '${faces_total}', expected '${segment_faces}'" \
    same_number "${faces_total}" "${segment_faces}"
  budget="$(awk '/^blendseg_memory_budget_bytes/ { print $NF }' <<<"${metrics}")"
  # The server's own integer arithmetic: limit / 5 * 4.
  # shellcheck disable=SC2017
  expected_budget=$((memory_limit_mib * 1024 * 1024 / 5 * 4))
  check "/metrics: memory budget ${budget} = 80 % of the ${memory_limit_mib} MiB container limit" \
    "/metrics: blendseg_memory_budget_bytes '${budget}', expected ${expected_budget} (cgroup limit not seen?)" \
    same_number "${budget}" "${expected_budget}"
else
  fail "curl http://${metrics_addr}/metrics: ${metrics}"
fi

# SIGTERM with a job in flight, as in a rollout: the server refuses new work,
# finishes the running job within --shutdown-grace-ms, then exits 0 (podman
# stop would SIGKILL it, exit 137, after --time). The client's progress lines
# tell when the job runs; its exit status comes last, after a marker.
status_marker="container-smoke: client exit status"
exec {drain_fd}< <("${client[@]}" segment "${input}" --out "${run_dir}/drain" \
  --server "${grpc_addr}" --timeout "${call_timeout}" 2>&1; echo "${status_marker} $?")
drain_pid=$!
client_status=""
deadline=$((SECONDS + call_timeout))
while ((SECONDS < deadline)) && IFS= read -r -t "$((deadline - SECONDS))" -u "${drain_fd}" line; do
  [[ "${line}" == "stage curvature started"* ]] && break
  [[ "${line}" == "${status_marker} "* ]] && { client_status="${line##* }"; break; }
done
t="$(now_us)"
pm stop -t "${stop_timeout}" "${container}" >>"${run_dir}/podman.log" 2>&1 || fail "podman stop failed"
stop_seconds="$(seconds_since "${t}")"
record "podman stop, one job running" "${stop_seconds}"
while [[ -z "${client_status}" ]] && ((SECONDS < deadline)) \
  && IFS= read -r -t "$((deadline - SECONDS))" -u "${drain_fd}" line; do
  [[ "${line}" == "${status_marker} "* ]] && client_status="${line##* }"
done
wait "${drain_pid}" 2>/dev/null || true
exec {drain_fd}<&-
exit_code="$(pm inspect --format '{{.State.ExitCode}}' "${container}")"
check "podman stop: exit 0 in ${stop_seconds} s (SIGKILL after ${stop_timeout} s)" \
  "podman stop: exit code ${exit_code} after ${stop_seconds} s, expected 0 (137 = SIGKILLed)" \
  [ "${exit_code}" = 0 ]
check "the Segment call running at SIGTERM completed (client exit 0)" \
  "the Segment call running at SIGTERM: client exit status '${client_status}', expected 0" \
  [ "${client_status}" = 0 ]
server_log="$(pm logs "${container}" 2>&1)" || true
# The server's own shutdown time, from its log's timestamps (podman stop adds
# its own teardown).
shutdown_seconds="$(awk '
  function t(line) { split(substr(line, 13, 12), f, ":"); return f[1] * 3600 + f[2] * 60 + f[3] }
  /received SIGTERM; shutting down/ { a = t($0) }
  /server stopped/ { b = t($0) }
  END { if (a != "" && b != "") printf "%.1f", b - a }' <<<"${server_log}")"
[[ -z "${shutdown_seconds}" ]] || record "server: SIGTERM to stopped (drain)" "${shutdown_seconds}"
drain_line="$(grep -o 'shutting down: refusing new work; [0-9]* jobs running' <<<"${server_log}")" || true
if [[ "${drain_line}" =~ ([0-9]+)\ jobs\ running ]]; then
  if [[ "${BASH_REMATCH[1]}" -gt 0 ]]; then
    pass "server log: SIGTERM with ${BASH_REMATCH[1]} job(s) running, drained"
  else
    # Not a failure of the image: the mesh was too small to overlap.
    say "note: the job had finished before SIGTERM arrived (use a larger --mesh to test draining)"
  fi
else
  fail "the server log has no 'shutting down: refusing new work' line after SIGTERM"
fi

# --- summary ----------------------------------------------------------------
echo
say "image ${image}: ${image_size}"
printf '    %s\n' "${timings[@]}"
say "logs and outputs: ${run_dir}"
if [[ ${#failures[@]} -gt 0 ]]; then
  printf 'container-smoke: %d check(s) FAILED, %d passed:\n' "${#failures[@]}" "${passed}" >&2
  printf '  - %s\n' "${failures[@]}" >&2
  exit 1
fi
say "all ${passed} checks passed"
