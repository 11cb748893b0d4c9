#!/usr/bin/env bash
# check-dockerfile.sh: checks deploy/Dockerfile against the built binaries
# (ctest deploy_dockerfile_runtime_packages).
#
# Usage: bash deploy/check-dockerfile.sh SERVER_BIN CLIENT_BIN [DOCKERFILE]
#   DOCKERFILE defaults to deploy/Dockerfile next to this script.
#
# Checks:
#  (a) Runtime packages. The Debian packages that own every shared library the
#      two binaries load (ldd, then dpkg-query -S; /lib and /usr/lib, /lib64
#      and /usr/lib64 are the same directories on merged-/usr Debian, and
#      symlinks are followed) must EQUAL the packages the runtime stage
#      installs with apt-get install. Rule: no exemptions. libc6, libgcc-s1,
#      libstdc++6 and zlib1g happen to be in debian:bookworm-slim already, but
#      only as dependencies of apt and friends, so the Dockerfile names them
#      too; the list is complete by itself and a missing or superfluous
#      package is reported by name. The install must use
#      --no-install-recommends, run apt-get update first and remove
#      /var/lib/apt/lists/* in the same RUN.
#  (b) The build stage runs deploy/install-deps.sh (after copying it in) and
#      installs nothing else with apt-get, so it stays in step with the
#      script; it configures with -DCMAKE_BUILD_TYPE=Release and
#      -DBLENDSEG_BUILD_TESTS=OFF.
#  (c) Structure: exactly two stages, FROM debian:bookworm (build) and
#      FROM debian:bookworm-slim (runtime), optionally pinned by @sha256; the
#      runtime stage copies both binaries from the build stage into
#      /usr/local/bin, ends with a USER that is not root, EXPOSEs 50051, has
#      a HEALTHCHECK running `blendseg health` and an ENTRYPOINT running
#      `blendseg-server --listen 0.0.0.0:50051`. The ENTRYPOINT and
#      HEALTHCHECK command lines are run through the binaries' own flag
#      parsers (exit 2 = usage error fails the check).
# Exit status: 0 when every check passes, 1 otherwise (all problems listed).
set -euo pipefail

script_dir="$(cd "$(dirname "$0")" && pwd)"
if [[ $# -lt 2 || $# -gt 3 ]]; then
  echo "usage: $0 SERVER_BIN CLIENT_BIN [DOCKERFILE]" >&2
  exit 1
fi
server_bin="$1"
client_bin="$2"
dockerfile="${3:-${script_dir}/Dockerfile}"

problems=()
problem() { problems+=("$*"); }

for f in "${server_bin}" "${client_bin}"; do
  if [[ ! -x "${f}" ]]; then
    echo "check-dockerfile: error: ${f} is not an executable file" >&2
    exit 1
  fi
done
if [[ ! -r "${dockerfile}" ]]; then
  echo "check-dockerfile: error: cannot read ${dockerfile}" >&2
  exit 1
fi

# ---------------------------------------------------------------------------
# (a.1) The packages that own the shared libraries the binaries load.

# alternate_paths PATH: PATH and its merged-/usr twin.
alternate_paths() {
  local p="$1"
  printf '%s\n' "${p}"
  case "${p}" in
    /usr/lib/* | /usr/lib64/* | /usr/lib32/* | /usr/libx32/* | /usr/bin/* | /usr/sbin/*)
      printf '%s\n' "${p#/usr}" ;;
    /lib/* | /lib64/* | /lib32/* | /libx32/* | /bin/* | /sbin/*)
      printf '%s\n' "/usr${p}" ;;
  esac
}

# Every shared library the binaries load (ldd), deduplicated.
declare -A lib_user=()   # library path -> binary that loads it (for messages)
libs=()
for bin in "${server_bin}" "${client_bin}"; do
  if ! ldd_out="$(ldd -- "${bin}" 2>&1)"; then
    if [[ "${ldd_out}" == *"not a dynamic executable"* ]]; then
      continue  # static: needs no shared libraries
    fi
    echo "check-dockerfile: error: ldd ${bin} failed: ${ldd_out}" >&2
    exit 1
  fi
  while IFS= read -r line; do
    lib=""
    if [[ "${line}" =~ ^[[:space:]]*([^[:space:]]+)\ =\>\ not\ found ]]; then
      problem "$(basename "${bin}") needs ${BASH_REMATCH[1]}, which ldd cannot find on this machine"
      continue
    elif [[ "${line}" =~ =\>\ (/[^[:space:]]+) ]]; then
      lib="${BASH_REMATCH[1]}"
    elif [[ "${line}" =~ ^[[:space:]]*(/[^[:space:]]+) ]]; then
      lib="${BASH_REMATCH[1]}"  # the dynamic loader
    else
      continue  # linux-vdso.so.1 and friends: provided by the kernel
    fi
    if [[ -z "${lib_user[${lib}]:-}" ]]; then
      lib_user["${lib}"]="$(basename "${bin}")"
      libs+=("${lib}")
    fi
  done <<<"${ldd_out}"
done

# The paths under which dpkg may have registered each library: as ldd names
# it and as its symlink target, each with its merged-/usr twin.
declare -A lib_candidates=()   # library -> candidate paths, newline-separated
all_candidates=()
for lib in "${libs[@]}"; do
  real="$(readlink -f -- "${lib}" || printf '%s' "${lib}")"
  cands="$({ alternate_paths "${lib}"; alternate_paths "${real}"; } | awk '!seen[$0]++')"
  lib_candidates["${lib}"]="${cands}"
  mapfile -t -O "${#all_candidates[@]}" all_candidates <<<"${cands}"
done

# One dpkg-query for all candidates (it reads the whole file database each
# time). Lines are "pkg[:arch][, pkg2[:arch]]: PATH", plus "diversion by"
# lines; paths that no package owns only produce messages on stderr.
declare -A path_owners=()   # path -> package names (no :arch), space-separated
if [[ ${#all_candidates[@]} -gt 0 ]]; then
  while IFS= read -r line; do
    [[ "${line}" == "diversion "* || "${line}" != *": /"* ]] && continue
    path="${line##*: }"
    IFS=',' read -ra list <<<"${line%: *}"
    for pkg in "${list[@]}"; do
      pkg="${pkg// /}"
      path_owners["${path}"]+="${pkg%%:*} "
    done
  done < <(dpkg-query -S -- "${all_candidates[@]}" 2>/dev/null || true)
fi

declare -A required=()     # package -> one library it provides (for messages)
for lib in "${libs[@]}"; do
  owners=""
  while IFS= read -r cand; do
    owners="${path_owners[${cand}]:-}"
    [[ -z "${owners}" ]] || break
  done <<<"${lib_candidates[${lib}]}"
  if [[ -z "${owners}" ]]; then
    problem "no Debian package owns ${lib} (loaded by ${lib_user[${lib}]}); the runtime image cannot provide it with apt-get"
    continue
  fi
  for pkg in ${owners}; do
    [[ -n "${required[${pkg}]:-}" ]] || required["${pkg}"]="$(basename "${lib}")"
  done
done

# ---------------------------------------------------------------------------
# Dockerfile parsing: one instruction a line as "LINENO<TAB>TEXT", with
# continuation lines joined and comment lines dropped (Docker drops them
# inside continuations too).
mapfile -t instructions < <(awk '
  { line = $0; sub(/\r$/, "", line) }
  line ~ /^[ \t]*#/ { next }
  line ~ /^[ \t]*$/ { next }
  {
    if (cont == "") start = NR
    if (line ~ /\\[ \t]*$/) {
      sub(/\\[ \t]*$/, "", line)
      cont = cont line " "
      next
    }
    print start "\t" cont line
    cont = ""
  }
  END { if (cont != "") print start "\t" cont }
' "${dockerfile}")

# Instruction fields, by index.
inst_line=()
inst_kw=()
inst_args=()
inst_stage=()
stage_image=()
stage_name=()
stage=-1
for entry in "${instructions[@]}"; do
  lineno="${entry%%$'\t'*}"
  text="${entry#*$'\t'}"
  text="${text#"${text%%[![:space:]]*}"}"
  kw="${text%%[[:space:]]*}"
  kw="${kw^^}"
  args="${text#"${text%%[[:space:]]*}"}"
  args="${args#"${args%%[![:space:]]*}"}"
  if [[ "${kw}" == "FROM" ]]; then
    stage=$((stage + 1))
    read -ra from_words <<<"${args}"
    image=""
    name=""
    i=0
    while [[ ${i} -lt ${#from_words[@]} ]]; do
      w="${from_words[${i}]}"
      if [[ "${w}" == --* ]]; then
        :
      elif [[ -z "${image}" ]]; then
        image="${w}"
      elif [[ "${w^^}" == "AS" && $((i + 1)) -lt ${#from_words[@]} ]]; then
        name="${from_words[$((i + 1))]}"
        i=$((i + 1))
      fi
      i=$((i + 1))
    done
    stage_image+=("${image}")
    stage_name+=("${name}")
  fi
  inst_line+=("${lineno}")
  inst_kw+=("${kw}")
  inst_args+=("${args}")
  inst_stage+=("${stage}")
done

where() { printf '%s:%s' "$(basename "${dockerfile}")" "$1"; }

# ---------------------------------------------------------------------------
# (c.1) Stages.
if [[ ${#stage_image[@]} -ne 2 ]]; then
  problem "expected exactly two stages (build, runtime), found ${#stage_image[@]} FROM instructions"
fi
if [[ ${#inst_kw[@]} -gt 0 && "${inst_kw[0]}" != "FROM" && "${inst_kw[0]}" != "ARG" ]]; then
  problem "$(where "${inst_line[0]}"): the first instruction must be FROM"
fi
build_stage=0
runtime_stage=$((${#stage_image[@]} - 1))
if [[ ${#stage_image[@]} -ge 1 ]]; then
  if [[ ! "${stage_image[0]}" =~ ^debian:bookworm(@sha256:[0-9a-f]{64})?$ ]]; then
    problem "the build stage must be FROM debian:bookworm, not '${stage_image[0]}'"
  fi
fi
if [[ ${#stage_image[@]} -ge 2 ]]; then
  if [[ ! "${stage_image[${runtime_stage}]}" =~ ^debian:bookworm-slim(@sha256:[0-9a-f]{64})?$ ]]; then
    problem "the runtime stage must be FROM debian:bookworm-slim, not '${stage_image[${runtime_stage}]}'"
  fi
fi

# ---------------------------------------------------------------------------
# Shell-form RUN commands: split into simple commands at && || ; | and
# tokenise on whitespace (the check wants literal, unquoted words).

# apt_install_words CMD: when CMD (one simple command) is `apt-get install`
# or `apt install`, prints its options and package words as "opt WORD" /
# "pkg WORD" lines and returns 0; otherwise returns 1.
apt_install_words() {
  local -a words
  read -ra words <<<"$1"
  local i=0
  while [[ ${i} -lt ${#words[@]} ]]; do
    case "${words[${i}]}" in
      env | sudo | command) ;;
      [A-Za-z_]*=*) ;;
      *) break ;;
    esac
    i=$((i + 1))
  done
  [[ ${i} -lt ${#words[@]} ]] || return 1
  case "${words[${i}]}" in
    apt-get | apt | /usr/bin/apt-get | /usr/bin/apt) ;;
    *) return 1 ;;
  esac
  i=$((i + 1))
  local sub="" w
  local -a out=()
  while [[ ${i} -lt ${#words[@]} ]]; do
    w="${words[${i}]}"
    if [[ "${w}" == "-o" || "${w}" == "-c" || "${w}" == "-t" ]]; then
      out+=("opt ${w} ${words[$((i + 1))]:-}")
      i=$((i + 2))
      continue
    fi
    if [[ "${w}" == -* ]]; then
      out+=("opt ${w}")
    elif [[ -z "${sub}" ]]; then
      sub="${w}"
    else
      out+=("pkg ${w}")
    fi
    i=$((i + 1))
  done
  [[ "${sub}" == "install" ]] || return 1
  printf '%s\n' "${out[@]}"
  return 0
}

# normalize_path PATH BASE: PATH made absolute against BASE, without "."
# components, duplicate or trailing slashes.
normalize_path() {
  local p="$1" base="$2"
  [[ "${p}" == /* ]] || p="${base%/}/${p}"
  local -a parts out=()
  IFS='/' read -ra parts <<<"${p}"
  local part
  for part in "${parts[@]}"; do
    case "${part}" in
      "" | .) ;;
      ..) [[ ${#out[@]} -eq 0 ]] || unset 'out[-1]' ;;
      *) out+=("${part}") ;;
    esac
  done
  local IFS='/'
  printf '/%s\n' "${out[*]}"
}

# simple_commands TEXT: TEXT split at shell operators, one a line.
simple_commands() {
  sed -e 's/&&/\n/g; s/||/\n/g; s/;/\n/g; s/|/\n/g' <<<"$1" \
    | sed -e 's/^[[:space:]]*//; s/[[:space:]]*$//; s/^[({][[:space:]]*//' | grep -v '^$' || true
}

declare -A listed=()   # package -> Dockerfile line
install_runs=0
deps_script_run=0
deps_script_copied=0
configure_ok=0
build_workdir="/"     # the build stage's WORKDIR
binary_dir=""         # where the build stage's cmake -B puts the build
copied_server=0
copied_client=0
user=""
user_line=""
healthcheck=""
healthcheck_line=""
entrypoint=""
entrypoint_line=""
exposed=0

for idx in "${!inst_kw[@]}"; do
  kw="${inst_kw[${idx}]}"
  args="${inst_args[${idx}]}"
  st="${inst_stage[${idx}]}"
  ln="${inst_line[${idx}]}"
  [[ "${st}" -ge 0 ]] || continue

  if [[ "${kw}" == "RUN" ]]; then
    if [[ "${args}" == *"<<"* ]]; then
      problem "$(where "${ln}"): RUN heredocs are not understood by this check; use a shell-form RUN"
      continue
    fi
    if [[ "${args}" =~ ^\[ ]]; then
      if [[ "${args}" == *apt* || "${args}" == *install-deps* || "${args}" == *cmake* ]]; then
        problem "$(where "${ln}"): use a shell-form RUN (not exec form) for package installs and builds"
      fi
      continue
    fi
    mapfile -t cmds < <(simple_commands "${args}")
    saw_update=0
    saw_install=0
    saw_clean=0
    for cmd in "${cmds[@]}"; do
      read -ra words <<<"${cmd}"
      # apt-get update / lists cleanup, in order.
      if [[ "${cmd}" =~ (^|[[:space:]])apt(-get)?([[:space:]]+-[^[:space:]]+)*[[:space:]]+update([[:space:]]|$) ]]; then
        [[ "${saw_install}" -eq 1 ]] || saw_update=1
      fi
      if [[ "${words[0]:-}" == "rm" ]]; then
        for w in "${words[@]:1}"; do
          if [[ "${w}" =~ ^/var/lib/apt/lists(/\*|/)?$ && "${saw_install}" -eq 1 ]]; then
            saw_clean=1
          fi
        done
      fi
      # deploy/install-deps.sh (not --print).
      if [[ "${cmd}" =~ (^|[[:space:]/])deploy/install-deps\.sh([[:space:]]|$) && "${cmd}" != *--print* ]]; then
        if [[ "${st}" -eq "${build_stage}" ]]; then
          deps_script_run=1
          [[ "${deps_script_copied}" -eq 1 ]] \
            || problem "$(where "${ln}"): deploy/install-deps.sh runs before any COPY brings it into the build stage"
        fi
      fi
      # cmake configure.
      if [[ "${st}" -eq "${build_stage}" && "${words[0]:-}" == "cmake" && " ${cmd} " != *" --build "* ]]; then
        if [[ " ${cmd} " == *" -DCMAKE_BUILD_TYPE=Release "* && " ${cmd} " == *" -DBLENDSEG_BUILD_TESTS=OFF "* ]]; then
          configure_ok=1
          for ((k = 1; k < ${#words[@]}; ++k)); do
            if [[ "${words[${k}]}" == "-B" ]]; then
              binary_dir="${words[$((k + 1))]:-}"
            elif [[ "${words[${k}]}" == -B?* ]]; then
              binary_dir="${words[${k}]#-B}"
            fi
          done
          if [[ -n "${binary_dir}" ]]; then
            binary_dir="$(normalize_path "${binary_dir}" "${build_workdir}")"
          fi
        else
          problem "$(where "${ln}"): the build stage must configure with -DCMAKE_BUILD_TYPE=Release -DBLENDSEG_BUILD_TESTS=OFF: '${cmd}'"
        fi
      fi
      # apt-get install.
      if apt_out="$(apt_install_words "${cmd}")"; then
        saw_install=1
        if [[ "${st}" -ne "${runtime_stage}" ]]; then
          problem "$(where "${ln}"): the build stage installs packages itself ('${cmd}'); add them to deploy/install-deps.sh instead"
          continue
        fi
        install_runs=$((install_runs + 1))
        [[ "${apt_out}" == *"opt --no-install-recommends"* ]] \
          || problem "$(where "${ln}"): the runtime apt-get install lacks --no-install-recommends"
        while IFS= read -r item; do
          [[ "${item}" == "pkg "* ]] || continue
          pkg="${item#pkg }"
          if [[ "${pkg}" =~ [\$\"\'\`\\*?] ]]; then
            problem "$(where "${ln}"): the package list must be literal names, not '${pkg}'"
            continue
          fi
          pkg="${pkg%%=*}"  # name=version pins are allowed
          pkg="${pkg%%:*}"  # as are :arch qualifiers
          listed["${pkg}"]="${ln}"
        done <<<"${apt_out}"
      fi
    done
    if [[ "${saw_install}" -eq 1 && "${st}" -eq "${runtime_stage}" ]]; then
      [[ "${saw_update}" -eq 1 ]] \
        || problem "$(where "${ln}"): run apt-get update before apt-get install in the same RUN (bookworm-slim ships no package lists)"
      [[ "${saw_clean}" -eq 1 ]] \
        || problem "$(where "${ln}"): remove /var/lib/apt/lists/* after apt-get install in the same RUN"
    fi
    continue
  fi

  if [[ "${kw}" == "WORKDIR" && "${st}" -eq "${build_stage}" ]]; then
    build_workdir="$(normalize_path "${args}" "${build_workdir}")"
    continue
  fi

  if [[ "${kw}" == "COPY" || "${kw}" == "ADD" ]]; then
    read -ra words <<<"${args}"
    from=""
    srcs=()
    for w in "${words[@]}"; do
      case "${w}" in
        --from=*) from="${w#--from=}" ;;
        --*) ;;
        *) srcs+=("${w}") ;;
      esac
    done
    [[ ${#srcs[@]} -ge 2 ]] || continue
    dest="${srcs[-1]}"
    unset 'srcs[-1]'
    if [[ "${st}" -eq "${build_stage}" ]]; then
      for s in "${srcs[@]}"; do
        case "${s}" in
          . | ./ | deploy | deploy/ | ./deploy | ./deploy/ | deploy/install-deps.sh | ./deploy/install-deps.sh)
            deps_script_copied=1 ;;
        esac
      done
    fi
    if [[ "${st}" -eq "${runtime_stage}" && -n "${from}" ]]; then
      if [[ "${from}" == "${stage_name[${build_stage}]:-}" || "${from}" == "${build_stage}" ]] \
        && [[ -n "${from}" ]]; then
        for s in "${srcs[@]}"; do
          target=""
          if [[ "${dest}" == */ ]]; then
            target="${dest}$(basename "${s}")"
          elif [[ ${#srcs[@]} -eq 1 ]]; then
            target="${dest}"
          fi
          base="$(basename "${s}")"
          case "${base}:${target}" in
            blendseg-server:/usr/local/bin/blendseg-server | blendseg:/usr/local/bin/blendseg) ;;
            *) continue ;;
          esac
          if [[ -n "${binary_dir}" && "$(normalize_path "${s}" "${build_workdir}")" != "${binary_dir}/bin/${base}" ]]; then
            problem "$(where "${ln}"): COPY --from=${from} ${s}: the build stage builds into ${binary_dir}, so ${base} is ${binary_dir}/bin/${base}"
            continue
          fi
          if [[ "${base}" == "blendseg-server" ]]; then copied_server=1; else copied_client=1; fi
        done
      fi
    fi
    continue
  fi

  [[ "${st}" -eq "${runtime_stage}" ]] || continue
  case "${kw}" in
    USER)
      user="${args}"
      user_line="${ln}"
      ;;
    HEALTHCHECK)
      healthcheck="${args}"
      healthcheck_line="${ln}"
      ;;
    ENTRYPOINT)
      entrypoint="${args}"
      entrypoint_line="${ln}"
      ;;
    EXPOSE)
      read -ra words <<<"${args}"
      for w in "${words[@]}"; do
        [[ "${w}" == "50051" || "${w}" == "50051/tcp" ]] && exposed=1
      done
      ;;
  esac
done

# ---------------------------------------------------------------------------
# (a.2) Required versus listed runtime packages.
if [[ "${install_runs}" -eq 0 ]]; then
  problem "the runtime stage has no apt-get install of the runtime libraries"
fi
mapfile -t missing < <(for p in "${!required[@]}"; do
  [[ -n "${listed[${p}]:-}" ]] || printf '%s\n' "${p}"
done | sort)
mapfile -t superfluous < <(for p in "${!listed[@]}"; do
  [[ -n "${required[${p}]:-}" ]] || printf '%s\n' "${p}"
done | sort)
for p in "${missing[@]}"; do
  problem "missing runtime package ${p} (provides ${required[${p}]}); add it to the runtime stage's apt-get install"
done
for p in "${superfluous[@]}"; do
  problem "superfluous runtime package ${p} ($(where "${listed[${p}]}")): neither binary loads a library from it"
done

# ---------------------------------------------------------------------------
# (b) Build stage.
[[ "${deps_script_run}" -eq 1 ]] \
  || problem "the build stage does not run deploy/install-deps.sh (RUN bash deploy/install-deps.sh)"
[[ "${configure_ok}" -eq 1 ]] \
  || problem "the build stage has no cmake configure with -DCMAKE_BUILD_TYPE=Release -DBLENDSEG_BUILD_TESTS=OFF"

# ---------------------------------------------------------------------------
# (c.2) Runtime stage structure.
[[ "${copied_server}" -eq 1 ]] \
  || problem "the runtime stage does not COPY --from=<build stage> blendseg-server to /usr/local/bin/"
[[ "${copied_client}" -eq 1 ]] \
  || problem "the runtime stage does not COPY --from=<build stage> blendseg to /usr/local/bin/"
if [[ -z "${user}" ]]; then
  problem "the runtime stage has no USER: the server would run as root"
else
  user_name="${user%%:*}"
  if [[ "${user_name}" == "root" || "${user_name}" =~ ^0+$ ]]; then
    problem "$(where "${user_line}"): the runtime stage's USER is root ('${user}')"
  fi
fi
[[ "${exposed}" -eq 1 ]] || problem "the runtime stage does not EXPOSE 50051"

# command_words TEXT: the words of an exec-form ["a", "b"] or shell-form
# command, one a line.
command_words() {
  local text="$1"
  if [[ "${text}" =~ ^\[(.*)\]$ ]]; then
    local inner="${BASH_REMATCH[1]}"
    # Elements are "..." strings without escapes in this file.
    grep -o '"[^"]*"' <<<"${inner}" | sed -e 's/^"//; s/"$//'
  else
    local -a words
    read -ra words <<<"${text}"
    printf '%s\n' "${words[@]}"
  fi
}

if [[ -z "${healthcheck}" ]]; then
  problem "the runtime stage has no HEALTHCHECK"
else
  hc="${healthcheck}"
  # Strip the HEALTHCHECK options (--interval=30s ...) and the CMD keyword.
  while [[ "${hc}" =~ ^--[a-z-]+=[^[:space:]]+[[:space:]]+(.*)$ ]]; do hc="${BASH_REMATCH[1]}"; done
  if [[ "${hc^^}" == NONE* ]]; then
    problem "$(where "${healthcheck_line}"): HEALTHCHECK NONE disables the health check"
  elif [[ ! "${hc}" =~ ^[Cc][Mm][Dd][[:space:]]+(.*)$ ]]; then
    problem "$(where "${healthcheck_line}"): HEALTHCHECK needs CMD"
  else
    mapfile -t hc_words < <(command_words "${BASH_REMATCH[1]}")
    if [[ "${hc_words[0]:-}" != "blendseg" && "${hc_words[0]:-}" != "/usr/local/bin/blendseg" ]] \
      || [[ "${hc_words[1]:-}" != "health" ]]; then
      problem "$(where "${healthcheck_line}"): HEALTHCHECK must run 'blendseg health ...', not '${hc_words[*]}'"
    elif [[ " ${hc_words[*]} " != *" --server 127.0.0.1:50051 "* && " ${hc_words[*]} " != *" --server=127.0.0.1:50051 "* ]]; then
      problem "$(where "${healthcheck_line}"): HEALTHCHECK must pass --server 127.0.0.1:50051"
    else
      # Run it with the built client: a usage error (exit 2) means the
      # command line is wrong; 0 or 1 (no server listening) are fine.
      status=0
      hc_out="$("${client_bin}" "${hc_words[@]:1}" 2>&1)" || status=$?
      if [[ "${status}" -eq 2 ]]; then
        problem "$(where "${healthcheck_line}"): the HEALTHCHECK command is a usage error for blendseg: ${hc_out%%$'\n'*}"
      fi
    fi
  fi
fi

if [[ -z "${entrypoint}" ]]; then
  problem "the runtime stage has no ENTRYPOINT"
else
  mapfile -t ep_words < <(command_words "${entrypoint}")
  if [[ "${ep_words[0]:-}" != "blendseg-server" && "${ep_words[0]:-}" != "/usr/local/bin/blendseg-server" ]]; then
    problem "$(where "${entrypoint_line}"): ENTRYPOINT must run blendseg-server, not '${ep_words[*]}'"
  elif [[ ! "${entrypoint}" =~ ^\[ ]]; then
    problem "$(where "${entrypoint_line}"): ENTRYPOINT must use the exec form [\"blendseg-server\", ...] so that the server is PID 1 and gets SIGTERM"
  elif [[ " ${ep_words[*]} " != *" --listen 0.0.0.0:50051 "* && " ${ep_words[*]} " != *" --listen=0.0.0.0:50051 "* ]]; then
    problem "$(where "${entrypoint_line}"): ENTRYPOINT must pass --listen 0.0.0.0:50051"
  else
    # The server parses every flag before acting on --help: exit 2 means a
    # bad flag; with --help it exits 0 without listening.
    status=0
    ep_out="$("${server_bin}" "${ep_words[@]:1}" --help 2>&1)" || status=$?
    if [[ "${status}" -ne 0 ]]; then
      problem "$(where "${entrypoint_line}"): blendseg-server rejects the ENTRYPOINT flags (exit ${status}): ${ep_out%%$'\n'*}"
    fi
  fi
fi

# ---------------------------------------------------------------------------
if [[ ${#problems[@]} -gt 0 ]]; then
  echo "check-dockerfile: ${dockerfile}: ${#problems[@]} problem(s):" >&2
  printf '  - %s\n' "${problems[@]}" >&2
  exit 1
fi
mapfile -t sorted < <(printf '%s\n' "${!required[@]}" | sort)
echo "check-dockerfile: ok: ${dockerfile}"
echo "  runtime packages (${#sorted[@]}, = the owners of every library ldd lists): ${sorted[*]}"
echo "  build stage runs deploy/install-deps.sh; FROM debian:bookworm / debian:bookworm-slim; USER ${user}; HEALTHCHECK and ENTRYPOINT accepted by the binaries"
