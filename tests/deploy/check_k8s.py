#!/usr/bin/env python3
"""check_k8s.py: offline checks of the Kubernetes manifests in deploy/k8s.

Usage: check_k8s.py --k8s-dir DIR --dockerfile FILE --server-bin BIN
                    [--kubectl PATH | --no-kubectl]

kubectl cannot validate offline: `apply --dry-run=client` and
`create --dry-run=client` both ask the API server for its resource types
first. `kubectl kustomize` does work offline, so when kubectl is given the
check renders every variant with it and requires the same objects as its own
rendering. Everything else is checked here, with PyYAML only:

  - kustomization: every manifest in the folder is a resource (a forgotten one
    would not be applied), secret-example.yaml is not, and the fields used are
    ones this check understands;
  - per kind: apiVersion, required fields, names, namespace;
  - selectors: the Deployment's, the Services' and the PDB's select the pod
    template; the HPA targets the Deployment, which has no `replicas`;
  - Services: targetPort names/numbers are container ports; one is headless;
  - probes: startup, readiness and liveness exist; their ports are container
    ports (gRPC probes by number) and the gRPC one is the --listen port;
  - env: every ConfigMap key referenced exists, every key is used, every
    $(VAR) in args is defined;
  - security: runAsNonRoot, non-root uid, seccomp RuntimeDefault,
    readOnlyRootFilesystem, no privilege escalation, capabilities drop ALL,
    not privileged;
  - network: a NetworkPolicy selects the pods and admits the grpc port only
    from client pods and the metrics port only from the monitoring
    namespace (k8s_network_checks.py); --metrics-listen binds the pod's IP
    ($(VAR) from fieldRef status.podIP), not every interface;
  - resources: cpu and memory requests, a memory limit, request <= limit;
  - the server: the command line (the Dockerfile's ENTRYPOINT + args, with
    the ConfigMap values) uses only flags `blendseg-server --help` lists and
    is accepted by the binary's own parser; terminationGracePeriodSeconds
    exceeds the preStop sleep + --shutdown-grace-ms; --workers is explicit;
    the memory limit and --max-memory cover --workers jobs of --max-faces.

The variants checked are the kustomization as it is and with each optional
component under components/ added, then with all of them.
Exit status: 0 when every check passes, 1 when any fails (all problems are
listed), 2 on a usage error.
"""

import argparse
import copy
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

import yaml

from k8s_network_checks import API_VERSION as NETWORK_POLICY_API_VERSION
from k8s_network_checks import check_network_policies

# Per-job memory, measured (README.md, "Memory": peak RSS 122 MB for 253,144
# faces, 500 MB for 995,328 faces, fresh server): ~40 MB for the process plus
# ~500 B per face. Rounded up.
BASE_MEMORY_BYTES = 40 << 20
MEMORY_BYTES_PER_FACE = 530

# blendseg-server's defaults (server/main.cc), for flags the manifests omit.
DEFAULT_SHUTDOWN_GRACE_MS = 10000
DEFAULT_MAX_FACES = 5000000
DEFAULT_TERMINATION_GRACE_SECONDS = 30  # Kubernetes' default

SERVER_BINARY = "blendseg-server"
API_VERSIONS = {
    "Namespace": "v1",
    "ServiceAccount": "v1",
    "ConfigMap": "v1",
    "Secret": "v1",
    "Service": "v1",
    "Deployment": "apps/v1",
    "HorizontalPodAutoscaler": "autoscaling/v2",
    "PodDisruptionBudget": "policy/v1",
    "NetworkPolicy": NETWORK_POLICY_API_VERSION,
}
CLUSTER_SCOPED = {"Namespace"}
# Files in the kustomization folder that are deliberately not resources.
NOT_RESOURCES = {"kustomization.yaml", "secret-example.yaml"}
DNS_LABEL = re.compile(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?$")
ENV_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
PROBES = ("startupProbe", "readinessProbe", "livenessProbe")
# What an env fieldRef expands to here: status.podIP as a documentation
# address (RFC 5737), so that a --metrics-listen on it is told from a literal.
FIELD_REF_VALUES = {"status.podIP": "192.0.2.1"}


class Problems:
    """Problems collects what failed, each under a context ("base:
    Deployment/blendseg")."""

    def __init__(self):
        self.items = []

    def add(self, where, message):
        self.items.append(f"{where}: {message}" if where else message)


# ---------------------------------------------------------------------------
# Loading and rendering (the subset of kustomize that deploy/k8s uses).

def load_documents(path):
    with open(path, encoding="utf-8") as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def load_kustomization(folder, expected_kind, problems, where=None):
    path = os.path.join(folder, "kustomization.yaml")
    where = where or path
    try:
        docs = load_documents(path)
    except (OSError, yaml.YAMLError) as e:
        problems.add(where, f"cannot read: {e}")
        return None
    if len(docs) != 1 or not isinstance(docs[0], dict):
        problems.add(where, "must hold one mapping")
        return None
    k = docs[0]
    api = {"Kustomization": "kustomize.config.k8s.io/v1beta1",
           "Component": "kustomize.config.k8s.io/v1alpha1"}[expected_kind]
    if k.get("kind") != expected_kind or k.get("apiVersion") != api:
        problems.add(where, f"must be apiVersion {api}, kind {expected_kind}")
    understood = {"apiVersion", "kind", "resources", "namespace", "images",
                  "components", "patches"}
    for field in sorted(set(k) - understood):
        problems.add(where, f"field '{field}' is not understood by this check; extend "
                           "tests/deploy/check_k8s.py before using it")
    return k


def json_pointer(path):
    if not path.startswith("/"):
        raise ValueError(f"bad JSON pointer '{path}'")
    return [p.replace("~1", "/").replace("~0", "~") for p in path[1:].split("/")]


def json_patch(doc, ops):
    """json_patch applies RFC 6902 add/remove/replace/test operations to
    `doc` in place; raises ValueError on a failed or unsupported one."""
    for op in ops:
        kind, parts = op.get("op"), json_pointer(op.get("path", ""))
        parent = doc
        for p in parts[:-1]:
            parent = parent[int(p)] if isinstance(parent, list) else parent[p]
        last = parts[-1]
        if kind == "test":
            value = parent[int(last)] if isinstance(parent, list) else parent.get(last)
            if value != op.get("value"):
                raise ValueError(f"test {op['path']} == {op.get('value')!r} failed: {value!r}")
        elif kind == "add":
            if isinstance(parent, list):
                parent.insert(len(parent) if last == "-" else int(last), op["value"])
            else:
                parent[last] = op["value"]
        elif kind in ("replace", "remove"):
            if isinstance(parent, list):
                index = int(last)
                if index >= len(parent):
                    raise IndexError(last)
            elif last not in parent:
                raise KeyError(last)
            if kind == "replace":
                parent[int(last) if isinstance(parent, list) else last] = op["value"]
            else:
                del parent[int(last) if isinstance(parent, list) else last]
        else:
            raise ValueError(f"op '{kind}' is not understood by this check")


def patch_targets(target, obj):
    api = obj.get("apiVersion", "")
    group, _, version = api.rpartition("/")
    return all([
        target.get("kind") in (None, obj.get("kind")),
        target.get("name") in (None, obj.get("metadata", {}).get("name")),
        target.get("group") in (None, group),
        target.get("version") in (None, version),
    ])


def apply_patches(folder, k, objects, problems, where):
    for i, p in enumerate(k.get("patches") or []):
        pwhere = f"{where}: patches[{i}]"
        if set(p) - {"target", "patch", "path"} or "target" not in p:
            problems.add(pwhere, "only {target, patch|path} JSON 6902 patches are understood")
            continue
        text = p.get("patch")
        if text is None:
            with open(os.path.join(folder, p["path"]), encoding="utf-8") as f:
                text = f.read()
        ops = yaml.safe_load(text)
        if not isinstance(ops, list):
            problems.add(pwhere, "the patch must be a JSON 6902 list of operations")
            continue
        matched = [o for o in objects if patch_targets(p["target"], o)]
        if not matched:
            problems.add(pwhere, f"target {p['target']} matches no object")
        for obj in matched:
            try:
                json_patch(obj, ops)
            except (ValueError, KeyError, IndexError, TypeError) as e:
                problems.add(pwhere, f"does not apply to {obj['kind']}/"
                                     f"{obj['metadata']['name']}: {e}")


def set_image(container, images):
    image = container.get("image", "")
    name = image.split("@")[0]
    if ":" in name.rsplit("/", 1)[-1]:
        name = name.rsplit(":", 1)[0]
    for entry in images:
        if entry.get("name") == name:
            new = entry.get("newName", name)
            if "digest" in entry:
                container["image"] = f"{new}@{entry['digest']}"
            elif "newTag" in entry:
                container["image"] = f"{new}:{entry['newTag']}"
            else:
                container["image"] = new + image[len(name):]


def render(folder, extra_components, problems, variant):
    """render returns the objects `kubectl kustomize folder` would give with
    `extra_components` (folders) added to its components."""

    def where(path):
        return f"{variant}: {os.path.relpath(path, folder)}"

    k = load_kustomization(folder, "Kustomization", problems,
                           where(os.path.join(folder, "kustomization.yaml")))
    if k is None:
        return []
    objects = []
    for res in k.get("resources") or []:
        path = os.path.join(folder, res)
        if not os.path.isfile(path):
            problems.add(where(os.path.join(folder, "kustomization.yaml")),
                         f"resource '{res}' is not a file (this check reads files only)")
            continue
        try:
            objects.extend(load_documents(path))
        except yaml.YAMLError as e:
            problems.add(where(path), f"not YAML: {e}")
    components = [os.path.join(folder, c) for c in k.get("components") or []]
    for comp in components + list(extra_components):
        cwhere = where(os.path.join(comp, "kustomization.yaml"))
        ck = load_kustomization(comp, "Component", problems, cwhere)
        if ck is not None:
            apply_patches(comp, ck, objects, problems, cwhere)
    apply_patches(folder, k, objects, problems, where(os.path.join(folder, "kustomization.yaml")))
    namespace = k.get("namespace")
    for obj in objects:
        if not isinstance(obj, dict):
            continue
        meta = obj.setdefault("metadata", {})
        if namespace and obj.get("kind") not in CLUSTER_SCOPED:
            meta["namespace"] = namespace
        spec = (obj.get("spec") or {}).get("template", {}).get("spec", {})
        for c in spec.get("containers", []) + spec.get("initContainers", []):
            set_image(c, k.get("images") or [])
    return objects


def object_key(obj):
    if not isinstance(obj, dict):
        return ("?", "", repr(obj))
    meta = obj.get("metadata") or {}
    return (str(obj.get("kind")), str(meta.get("namespace", "")), str(meta.get("name")))


def kubectl_render(kubectl, k8s_dir, extra_components):
    """kubectl_render renders with `kubectl kustomize`; (objects, error)."""
    with tempfile.TemporaryDirectory(prefix="check-k8s-") as tmp:
        target = k8s_dir
        if extra_components:
            # kustomize takes relative paths only.
            k = {"apiVersion": "kustomize.config.k8s.io/v1beta1", "kind": "Kustomization",
                 "resources": [os.path.relpath(k8s_dir, tmp)],
                 "components": [os.path.relpath(c, tmp) for c in extra_components]}
            with open(os.path.join(tmp, "kustomization.yaml"), "w", encoding="utf-8") as f:
                yaml.safe_dump(k, f)
            target = tmp
        env = dict(os.environ, KUBECONFIG=os.devnull)
        try:
            out = subprocess.run([kubectl, "kustomize", target], capture_output=True, text=True,
                                 env=env, timeout=60)
        except (OSError, subprocess.TimeoutExpired) as e:
            return None, str(e)
        if out.returncode != 0:
            return None, out.stderr.strip() or f"exit {out.returncode}"
        return [d for d in yaml.safe_load_all(out.stdout) if d is not None], None


def kubectl_minor(kubectl):
    try:
        out = subprocess.run([kubectl, "version", "--client", "-o", "json"], capture_output=True,
                             text=True, env=dict(os.environ, KUBECONFIG=os.devnull), timeout=30)
        minor = json.loads(out.stdout)["clientVersion"]["minor"]
        return int(re.match(r"\d+", minor).group(0))
    except (OSError, subprocess.TimeoutExpired, ValueError, KeyError, AttributeError):
        return None


def first_difference(a, b, path=""):
    if type(a) is not type(b):
        return f"{path or '/'}: {a!r} != {b!r}"
    if isinstance(a, dict):
        for key in sorted(set(a) | set(b), key=str):
            if key not in a or key not in b:
                return f"{path}/{key}: only in {'kubectl' if key in b else 'this check'}"
            d = first_difference(a[key], b[key], f"{path}/{key}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} items != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}/{i}")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {a!r} != {b!r}"


# ---------------------------------------------------------------------------
# Values.

QUANTITY = re.compile(r"^([0-9]+(?:\.[0-9]+)?)(m|k|M|G|T|P|E|Ki|Mi|Gi|Ti|Pi|Ei)?$")
SUFFIX = {None: 1, "m": 1e-3, "k": 1e3, "M": 1e6, "G": 1e9, "T": 1e12, "P": 1e15, "E": 1e18,
          "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40, "Pi": 2**50, "Ei": 2**60}


def quantity(value):
    m = QUANTITY.match(str(value))
    return None if m is None else float(m.group(1)) * SUFFIX[m.group(2)]


def expand(text, env):
    """expand does the kubelet's $(VAR) expansion: $$ is a literal $, an
    undefined $(VAR) stays as it is. Returns (text, undefined names)."""
    out, undefined, i = [], [], 0
    while i < len(text):
        if text.startswith("$$", i):
            out.append("$")
            i += 2
        elif text.startswith("$(", i) and ")" in text[i:]:
            j = text.index(")", i)
            name = text[i + 2:j]
            if name in env:
                out.append(env[name])
            else:
                out.append(text[i:j + 1])
                undefined.append(name)
            i = j + 1
        else:
            out.append(text[i])
            i += 1
    return "".join(out), undefined


def parse_help(text):
    """parse_help returns {flag: takes_value} for the flags a --help text
    lists on its option lines ("  --name VALUE   what", "  --a FILE --b FILE",
    "  --name   what")."""
    flags = {}
    for line in text.splitlines():
        if not line.lstrip().startswith("--"):
            continue
        for m in re.finditer(r"(?<![\w-])--([a-z][a-z0-9-]*)((?: [A-Z][A-Z0-9_:.]*)?)", line):
            flags[m.group(1)] = flags.get(m.group(1), False) or bool(m.group(2))
    return flags


def parse_flags(argv, help_flags):
    """parse_flags splits argv into [(name, value or None)] the way
    blendseg-server does (--name=value or --name value); a flag that the
    help does not list is taken to have its value after '='."""
    flags, i = [], 0
    while i < len(argv):
        arg = argv[i]
        if not arg.startswith("--"):
            flags.append((None, arg))
        elif "=" in arg:
            name, value = arg[2:].split("=", 1)
            flags.append((name, value))
        elif help_flags.get(arg[2:]) and i + 1 < len(argv):
            flags.append((arg[2:], argv[i + 1]))
            i += 1
        else:
            flags.append((arg[2:], None))
        i += 1
    return flags


def host_port(address):
    host, sep, port = address.rpartition(":")
    return (host, int(port)) if sep and port.isdigit() else (None, None)


def dockerfile_runtime(path):
    """dockerfile_runtime returns (ENTRYPOINT list, USER) of the last stage."""
    with open(path, encoding="utf-8") as f:
        text = re.sub(r"\\\n", " ", f.read())
    entrypoint, user = None, None
    for line in text.splitlines():
        line = line.strip()
        if re.match(r"^FROM\s", line, re.I):
            entrypoint, user = None, None
        elif m := re.match(r"^ENTRYPOINT\s+(.*)$", line, re.I):
            try:
                entrypoint = json.loads(m.group(1))
            except ValueError:
                entrypoint = m.group(1).split()  # shell form (check-dockerfile.sh rejects it)
        elif m := re.match(r"^USER\s+(\S+)", line, re.I):
            user = m.group(1)
    return entrypoint, user


# ---------------------------------------------------------------------------
# Checks.

class Context:
    def __init__(self, args, help_flags, entrypoint, image_user):
        self.args = args
        self.help_flags = help_flags
        self.entrypoint = entrypoint
        self.image_user = image_user
        self.example_secrets = {}  # secret-example.yaml: name -> set of keys
        self.summary = []
        self.commands = {}  # variant -> blendseg-server's arguments


def labels_match(selector, labels):
    return bool(selector) and all(labels.get(k) == v for k, v in selector.items())


def check_object_shape(obj, where, namespace, problems):
    if not isinstance(obj, dict):
        problems.add(where, "not a mapping")
        return False
    kind = obj.get("kind")
    if kind not in API_VERSIONS:
        problems.add(where, f"kind {kind!r} is not known to this check")
        return False
    if obj.get("apiVersion") != API_VERSIONS[kind]:
        problems.add(where, f"apiVersion must be {API_VERSIONS[kind]}, not "
                            f"{obj.get('apiVersion')!r}")
    meta = obj.get("metadata")
    if not isinstance(meta, dict) or not isinstance(meta.get("name"), str):
        problems.add(where, "metadata.name is missing")
        return False
    if not DNS_LABEL.match(meta["name"]) or len(meta["name"]) > 63:
        problems.add(where, f"metadata.name {meta['name']!r} is not a DNS label")
    if kind not in CLUSTER_SCOPED and namespace and meta.get("namespace") != namespace:
        problems.add(where, f"namespace {meta.get('namespace')!r}, not {namespace!r}")
    for field in ("labels", "annotations"):
        for key, value in (meta.get(field) or {}).items():
            if not isinstance(value, str):
                problems.add(where, f"metadata.{field}.{key} must be a string, not {value!r}")
    required = {
        "ConfigMap": ["data"],
        "Deployment": ["spec", "spec.selector.matchLabels", "spec.template.metadata.labels",
                       "spec.template.spec.containers"],
        "Service": ["spec.selector", "spec.ports"],
        "HorizontalPodAutoscaler": ["spec.scaleTargetRef", "spec.maxReplicas", "spec.metrics"],
        "PodDisruptionBudget": ["spec.selector.matchLabels"],
    }.get(kind, [])
    ok = True
    for dotted in required:
        node = obj
        for part in dotted.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if not node:
            problems.add(where, f"{dotted} is missing or empty")
            ok = False
    if kind in ("ConfigMap", "Secret"):
        for field in ("data", "stringData"):
            for key, value in (obj.get(field) or {}).items():
                if not isinstance(value, str):
                    problems.add(where, f"{field}.{key} must be a string (quote it), not {value!r}")
    return ok


def probe_ports(container):
    """Yields (probe name, handler, port) for each probe of `container`."""
    for name in PROBES:
        probe = container.get(name) or {}
        for handler in ("grpc", "tcpSocket", "httpGet"):
            if handler in probe:
                yield name, handler, (probe[handler] or {}).get("port")


def resolve_port(port, container_ports):
    """The containerPort that a Service targetPort or probe port names."""
    if isinstance(port, int):
        return port if port in container_ports.values() else None
    return container_ports.get(port)


def check_server_command(ctx, c, env, where, problems):
    """Checks the effective command line of the blendseg-server container;
    returns {flag: value} of the expanded command line."""
    if c.get("command"):
        command = list(c["command"])
    elif ctx.entrypoint:
        command = list(ctx.entrypoint)
    else:
        problems.add(where, "no `command` and no ENTRYPOINT in the Dockerfile")
        return {}
    args = []
    for arg in list(command[1:]) + list(c.get("args") or []):
        if not isinstance(arg, str):
            problems.add(where, f"argument {arg!r} must be a string")
            continue
        value, undefined = expand(arg, env)
        for name in undefined:
            problems.add(where, f"argument '{arg}' uses $({name}), which no env entry defines")
        args.append(value)
    if os.path.basename(str(command[0])) != SERVER_BINARY:
        problems.add(where, f"runs {command[0]!r}, not {SERVER_BINARY}")
    flags, known = {}, []
    for name, value in parse_flags(args, ctx.help_flags):
        if name is None:
            problems.add(where, f"stray argument {value!r}")
            continue
        if name not in ctx.help_flags:
            problems.add(where, f"flag --{name} is not one that `{SERVER_BINARY} --help` lists")
        else:
            known.append(f"--{name}" if value is None else f"--{name}={value}")
        if name in flags:
            problems.add(where, f"flag --{name} is given twice")
        flags[name] = value
    # The server parses every flag before it acts on --help: exit 0 means it
    # accepts their values. Only the flags it lists are passed (the others
    # are reported above), so that a bad value is still caught.
    try:
        run = subprocess.run([ctx.args.server_bin] + known + ["--help"], capture_output=True,
                             text=True, timeout=30)
        if run.returncode != 0:
            first = (run.stderr.strip().splitlines() or [f"exit {run.returncode}"])[0]
            problems.add(where, f"{SERVER_BINARY} rejects the command line (exit "
                                f"{run.returncode}): {first}")
    except (OSError, subprocess.TimeoutExpired) as e:
        problems.add(where, f"cannot run {ctx.args.server_bin}: {e}")
    variant = where.split(": ", 1)[0]
    ctx.commands.setdefault(variant, args)
    return flags


def int_flag(flags, name, default, where, problems):
    value = flags.get(name)
    if value is None:
        return default
    try:
        return int(value)
    except ValueError:
        problems.add(where, f"--{name}={value} is not an integer")
        return default


def check_pod(ctx, dep, objects, where, problems):
    template = dep["spec"]["template"]
    pod = template.get("spec") or {}
    by_kind = {}
    for o in objects:
        by_kind.setdefault(o.get("kind"), {})[o["metadata"]["name"]] = o
    configmaps = by_kind.get("ConfigMap", {})

    sa = pod.get("serviceAccountName", "default")
    if sa != "default" and sa not in by_kind.get("ServiceAccount", {}):
        problems.add(where, f"serviceAccountName {sa!r} is not among the objects")
    if pod.get("automountServiceAccountToken") is not False:
        problems.add(where, "automountServiceAccountToken must be false (the server never "
                            "calls the API)")
    pod_sc = pod.get("securityContext") or {}
    volumes = {v.get("name"): v for v in pod.get("volumes") or []}
    for name, v in volumes.items():
        if "configMap" in v and v["configMap"].get("name") not in configmaps:
            problems.add(where, f"volume {name}: ConfigMap {v['configMap'].get('name')!r} is "
                                "not among the objects")
        if "secret" in v:
            secret = v["secret"].get("secretName")
            keys = ctx.example_secrets.get(secret)
            if keys is None and secret not in by_kind.get("Secret", {}):
                problems.add(where, f"volume {name}: Secret {secret!r} is neither an object "
                                    "nor in secret-example.yaml")
            for item in v["secret"].get("items") or []:
                if keys is not None and item.get("key") not in keys:
                    problems.add(where, f"volume {name}: key {item.get('key')!r} is not in "
                                        f"Secret {secret} of secret-example.yaml")
    mounted = set()

    containers = pod.get("containers") or []
    server = [c for c in containers if c.get("name") == "blendseg-server"]
    if len(server) != 1:
        problems.add(where, "needs exactly one container named blendseg-server")
    for c in containers:
        cwhere = f"{where}: container {c.get('name')}"
        if not c.get("image"):
            problems.add(cwhere, "image is missing")
        ports = {}
        for p in c.get("ports") or []:
            number = p.get("containerPort")
            if not isinstance(number, int) or not 0 < number < 65536:
                problems.add(cwhere, f"containerPort {number!r} is not a port number")
            name = p.get("name")
            if name is not None:
                if name in ports:
                    problems.add(cwhere, f"port name {name!r} is used twice")
                if len(name) > 15 or not DNS_LABEL.match(name):
                    problems.add(cwhere, f"port name {name!r} is not an IANA service name")
                ports[name] = number
            else:
                ports[f"#{number}"] = number
        c["_ports"] = ports  # for the Service checks below; removed before returning

        # Security.
        sc = c.get("securityContext") or {}
        run_as_non_root = sc.get("runAsNonRoot", pod_sc.get("runAsNonRoot"))
        if run_as_non_root is not True:
            problems.add(cwhere, "runAsNonRoot must be true")
        uid = sc.get("runAsUser", pod_sc.get("runAsUser"))
        if uid == 0:
            problems.add(cwhere, "runAsUser is 0 (root)")
        elif uid is None and not (ctx.image_user or "").split(":")[0].isdigit():
            problems.add(cwhere, "no runAsUser and the image's USER is not numeric, so the "
                                 "kubelet cannot verify runAsNonRoot")
        seccomp = (sc.get("seccompProfile") or pod_sc.get("seccompProfile") or {}).get("type")
        if seccomp != "RuntimeDefault":
            problems.add(cwhere, f"seccompProfile must be RuntimeDefault, not {seccomp!r}")
        if sc.get("allowPrivilegeEscalation") is not False:
            problems.add(cwhere, "allowPrivilegeEscalation must be false")
        if sc.get("privileged") is True:
            problems.add(cwhere, "must not be privileged")
        if sc.get("readOnlyRootFilesystem") is not True:
            problems.add(cwhere, "readOnlyRootFilesystem must be true")
        caps = sc.get("capabilities") or {}
        if "ALL" not in (caps.get("drop") or []):
            problems.add(cwhere, "capabilities.drop must include ALL")
        if caps.get("add"):
            problems.add(cwhere, f"capabilities.add must be empty, not {caps['add']}")

        # Resources.
        res = c.get("resources") or {}
        req, lim = res.get("requests") or {}, res.get("limits") or {}
        for field, table in (("requests.cpu", req), ("requests.memory", req),
                             ("limits.memory", lim)):
            key = field.split(".")[1]
            if key not in table:
                problems.add(cwhere, f"resources.{field} is not set")
            elif quantity(table[key]) is None:
                problems.add(cwhere, f"resources.{field} {table[key]!r} is not a quantity")
        mem_req, mem_lim = quantity(req.get("memory", "")), quantity(lim.get("memory", ""))
        if mem_req and mem_lim and mem_req > mem_lim:
            problems.add(cwhere, "resources.requests.memory exceeds limits.memory")

        # Environment.
        env = {}
        for e in c.get("env") or []:
            name = e.get("name", "")
            if not ENV_NAME.match(name):
                problems.add(cwhere, f"env name {name!r} is not a C identifier")
            if "value" in e:
                env[name], _ = expand(str(e["value"]), env)
            ref = (e.get("valueFrom") or {}).get("configMapKeyRef")
            if ref:
                cm = configmaps.get(ref.get("name"))
                if cm is None:
                    problems.add(cwhere, f"env {name}: ConfigMap {ref.get('name')!r} is not "
                                         "among the objects")
                elif ref.get("key") not in (cm.get("data") or {}):
                    if not ref.get("optional"):
                        problems.add(cwhere, f"env {name}: ConfigMap {ref.get('name')} has no "
                                             f"key {ref.get('key')!r}")
                else:
                    env[name] = str(cm["data"][ref["key"]])
                    cm.setdefault("_used", set()).add(ref["key"])
            fref = (e.get("valueFrom") or {}).get("fieldRef")
            if fref:
                path = fref.get("fieldPath")
                if path not in FIELD_REF_VALUES:
                    problems.add(cwhere, f"env {name}: fieldRef {path!r} is not known to this "
                                         "check")
                env[name] = FIELD_REF_VALUES.get(path, "FIELD")
            sref = (e.get("valueFrom") or {}).get("secretKeyRef")
            if sref:
                keys = ctx.example_secrets.get(sref.get("name"))
                if keys is None or sref.get("key") not in keys:
                    problems.add(cwhere, f"env {name}: Secret {sref.get('name')}/"
                                         f"{sref.get('key')} is not in secret-example.yaml")
                env[name] = "SECRET"
        for ef in c.get("envFrom") or []:
            ref = ef.get("configMapRef")
            if ref and ref.get("name") in configmaps:
                cm = configmaps[ref["name"]]
                for key, value in (cm.get("data") or {}).items():
                    env[ef.get("prefix", "") + key] = str(value)
                    cm.setdefault("_used", set()).add(key)
            elif ref:
                problems.add(cwhere, f"envFrom: ConfigMap {ref.get('name')!r} is not among the "
                                     "objects")

        for m in c.get("volumeMounts") or []:
            mounted.add(m.get("name"))
            if m.get("name") not in volumes:
                problems.add(cwhere, f"volumeMount {m.get('name')!r} has no volume")

        # Probes.
        for probe in PROBES:
            if probe not in c:
                problems.add(cwhere, f"{probe} is missing")
        for probe, handler, port in probe_ports(c):
            if handler == "grpc" and not isinstance(port, int):
                problems.add(cwhere, f"{probe}: a gRPC probe's port must be a number, not "
                                     f"{port!r}")
            elif resolve_port(port, ports) is None:
                problems.add(cwhere, f"{probe}: port {port!r} is not a container port")

        if c.get("name") != "blendseg-server":
            continue
        flags = check_server_command(ctx, c, env, cwhere, problems)

        # --listen must be on all interfaces and be the grpc port that the
        # probes and Services use.
        host, listen_port = host_port(flags.get("listen", "127.0.0.1:50051"))
        if host in ("127.0.0.1", "localhost", "[::1]"):
            problems.add(cwhere, f"--listen {flags.get('listen')} is not reachable from outside "
                                 "the pod")
        if ports.get("grpc") != listen_port:
            problems.add(cwhere, f"the container port named grpc ({ports.get('grpc')}) is not the "
                                 f"--listen port ({listen_port})")
        for probe, handler, port in probe_ports(c):
            if resolve_port(port, ports) not in (None, listen_port):
                problems.add(cwhere, f"{probe} probes port {port}, not the --listen port "
                                     f"{listen_port}")
        annotations = (template.get("metadata") or {}).get("annotations") or {}
        if "metrics-listen" in flags:
            mhost, mport = host_port(flags["metrics-listen"])
            if mhost in ("127.0.0.1", "localhost", "[::1]"):
                problems.add(cwhere, f"--metrics-listen {flags['metrics-listen']} cannot be "
                                     "scraped from outside the pod")
            elif mhost != FIELD_REF_VALUES["status.podIP"]:
                problems.add(cwhere, f"--metrics-listen {flags['metrics-listen']} is not the "
                                     "pod's IP: bind $(POD_IP) (env fieldRef status.podIP), "
                                     "which the NetworkPolicy guards, not every interface")
            if ports.get("metrics") != mport:
                problems.add(cwhere, f"the container port named metrics ({ports.get('metrics')})"
                                     f" is not the --metrics-listen port ({mport})")
            if annotations.get("prometheus.io/scrape") == "true" and \
                    annotations.get("prometheus.io/port") != str(mport):
                problems.add(where, f"annotation prometheus.io/port "
                                    f"{annotations.get('prometheus.io/port')!r} is not the "
                                    f"--metrics-listen port {mport}")
        elif annotations.get("prometheus.io/scrape") == "true":
            problems.add(where, "prometheus.io/scrape is true but the server has no "
                                "--metrics-listen")

        # Termination: the kubelet SIGKILLs after terminationGracePeriodSeconds,
        # counted from the start of preStop.
        grace_ms = int_flag(flags, "shutdown-grace-ms", DEFAULT_SHUTDOWN_GRACE_MS, cwhere,
                            problems)
        pre_stop = (c.get("lifecycle") or {}).get("preStop") or {}
        pre_stop_ms = 0
        command = (pre_stop.get("exec") or {}).get("command") or []
        if len(command) == 2 and os.path.basename(command[0]) == "sleep" and \
                str(command[1]).isdigit():
            pre_stop_ms = int(command[1]) * 1000
        elif "sleep" in pre_stop:
            pre_stop_ms = int((pre_stop["sleep"] or {}).get("seconds", 0)) * 1000
        elif pre_stop:
            problems.add(cwhere, "preStop is not `sleep N`; this check cannot bound its length")
        tgps = pod.get("terminationGracePeriodSeconds", DEFAULT_TERMINATION_GRACE_SECONDS)
        if not isinstance(tgps, int) or tgps * 1000 <= pre_stop_ms + grace_ms:
            problems.add(where, f"terminationGracePeriodSeconds {tgps} does not exceed the "
                                f"preStop sleep ({pre_stop_ms} ms) + --shutdown-grace-ms "
                                f"({grace_ms} ms): running jobs would be SIGKILLed")

        # Memory: --workers jobs of --max-faces faces must fit the budget.
        workers = int_flag(flags, "workers", 0, cwhere, problems)
        if workers < 1:
            problems.add(cwhere, "--workers must be set and > 0: 0 means the node's cores, not "
                                 "the pod's CPU, and memory grows with it")
        max_faces = int_flag(flags, "max-faces", DEFAULT_MAX_FACES, cwhere, problems)
        needed = BASE_MEMORY_BYTES + max(workers, 1) * MEMORY_BYTES_PER_FACE * max_faces
        max_memory = int_flag(flags, "max-memory", None, cwhere, problems)
        mib = 1 << 20
        if mem_lim:
            if max_memory is not None and max_memory >= mem_lim:
                problems.add(cwhere, f"--max-memory {max_memory} is not below the memory limit "
                                     f"{int(mem_lim)}: the kernel would OOM-kill first")
            budget_name = "the memory limit" if max_memory is None else "--max-memory"
            budget = mem_lim if max_memory is None else max_memory
            if budget < needed:
                problems.add(cwhere, f"{max(workers, 1)} workers x {max_faces} faces need "
                                     f"~{needed // mib} MiB, more than {budget_name} "
                                     f"({int(budget) // mib} MiB)")
            if cwhere.startswith("base: "):
                ctx.summary.append(f"memory: {max(workers, 1)} workers x {max_faces} faces "
                                   f"~{needed // mib} MiB <= {budget_name} "
                                   f"{int(budget) // mib} MiB; limit {int(mem_lim) // mib} MiB")
    for name in volumes:
        if name not in mounted:
            problems.add(where, f"volume {name!r} is not mounted")


def check_objects(ctx, objects, namespace, variant, problems):
    valid = []
    for obj in objects:
        where = f"{variant}: {obj.get('kind')}/{(obj.get('metadata') or {}).get('name')}"
        if check_object_shape(obj, where, namespace, problems):
            valid.append(obj)
    keys = [object_key(o) for o in valid]
    for key in sorted({k for k in keys if keys.count(k) > 1}):
        problems.add(variant, f"{key[0]}/{key[2]} is defined twice")
    kinds = {}
    for o in valid:
        kinds.setdefault(o["kind"], []).append(o)
    for kind in ("ConfigMap", "Deployment", "Service", "HorizontalPodAutoscaler",
                 "PodDisruptionBudget", "NetworkPolicy"):
        if kind not in kinds:
            problems.add(variant, f"no {kind}")
    deployments = kinds.get("Deployment", [])
    for dep in deployments:
        where = f"{variant}: Deployment/{dep['metadata']['name']}"
        selector = dep["spec"]["selector"]["matchLabels"]
        labels = dep["spec"]["template"]["metadata"]["labels"]
        if not labels_match(selector, labels):
            problems.add(where, f"selector {selector} does not match the pod labels {labels}")
        check_pod(ctx, dep, valid, where, problems)

    def selected(selector):
        return [d for d in deployments
                if labels_match(selector, d["spec"]["template"]["metadata"]["labels"])]

    headless = 0
    for svc in kinds.get("Service", []):
        where = f"{variant}: Service/{svc['metadata']['name']}"
        spec = svc["spec"]
        targets = selected(spec["selector"])
        if not targets:
            problems.add(where, f"selector {spec['selector']} selects no pod template")
        headless += spec.get("clusterIP") == "None"
        ports = spec["ports"]
        for p in ports:
            if len(ports) > 1 and not p.get("name"):
                problems.add(where, "every port needs a name when there are several")
            if not isinstance(p.get("port"), int) or not 0 < p["port"] < 65536:
                problems.add(where, f"port {p.get('port')!r} is not a port number")
            target = p.get("targetPort", p.get("port"))
            for dep in targets:
                containers = dep["spec"]["template"]["spec"]["containers"]
                if not any(resolve_port(target, c.get("_ports", {})) for c in containers):
                    problems.add(where, f"targetPort {target!r} is not a container port of "
                                        f"Deployment/{dep['metadata']['name']}")
    if kinds.get("Service") and headless == 0:
        problems.add(variant, "no headless Service (clusterIP: None) for client-side "
                              "round_robin")

    hpas = kinds.get("HorizontalPodAutoscaler", [])
    for hpa in hpas:
        where = f"{variant}: HorizontalPodAutoscaler/{hpa['metadata']['name']}"
        ref = hpa["spec"]["scaleTargetRef"]
        target = [d for d in deployments if d["metadata"]["name"] == ref.get("name")]
        if ref.get("kind") != "Deployment" or ref.get("apiVersion") != "apps/v1" or not target:
            problems.add(where, f"scaleTargetRef {ref} is not a Deployment here")
        low, high = hpa["spec"].get("minReplicas", 1), hpa["spec"]["maxReplicas"]
        if not (isinstance(low, int) and isinstance(high, int) and 1 <= low <= high):
            problems.add(where, f"needs 1 <= minReplicas ({low}) <= maxReplicas ({high})")
        for dep in target:
            if "replicas" in dep["spec"]:
                problems.add(where, f"Deployment/{dep['metadata']['name']} sets replicas, which "
                                    "resets the HPA's count on every apply")
            for m in hpa["spec"]["metrics"]:
                name = (m.get("resource") or {}).get("name")
                for c in dep["spec"]["template"]["spec"]["containers"]:
                    if m.get("type") == "Resource" and \
                            name not in ((c.get("resources") or {}).get("requests") or {}):
                        problems.add(where, f"scales on {name} but container {c.get('name')} "
                                            f"requests no {name}")
        for pdb in kinds.get("PodDisruptionBudget", []):
            min_available = pdb["spec"].get("minAvailable")
            if isinstance(min_available, int) and isinstance(low, int) and min_available >= low:
                problems.add(f"{variant}: PodDisruptionBudget/{pdb['metadata']['name']}",
                             f"minAvailable {min_available} >= minReplicas {low}: a drain blocks")
    for pdb in kinds.get("PodDisruptionBudget", []):
        where = f"{variant}: PodDisruptionBudget/{pdb['metadata']['name']}"
        spec = pdb["spec"]
        if ("minAvailable" in spec) == ("maxUnavailable" in spec):
            problems.add(where, "needs exactly one of minAvailable and maxUnavailable")
        if spec.get("maxUnavailable") in (0, "0%"):
            problems.add(where, "maxUnavailable 0 blocks every drain")
        if not selected(spec["selector"]["matchLabels"]):
            problems.add(where, "selector selects no pod template")

    check_network_policies(kinds.get("NetworkPolicy", []), deployments, variant, problems)

    for cm in kinds.get("ConfigMap", []):
        for key in sorted(set(cm.get("data") or {}) - cm.get("_used", set())):
            problems.add(f"{variant}: ConfigMap/{cm['metadata']['name']}",
                         f"key {key!r} is used by no container, so setting it does nothing")


def check_folder(ctx, problems):
    """Checks the kustomization folder itself and secret-example.yaml;
    returns {secret name: set of keys} from the example."""
    k8s = ctx.args.k8s_dir
    k = load_kustomization(k8s, "Kustomization", Problems()) or {}
    resources = set(k.get("resources") or [])
    for name in sorted(os.listdir(k8s)):
        if name.endswith((".yaml", ".yml")) and name not in NOT_RESOURCES and \
                name not in resources:
            problems.add(os.path.join(k8s, "kustomization.yaml"),
                         f"{name} is not in resources, so `kubectl apply -k` skips it")
    if "secret-example.yaml" in resources:
        problems.add(os.path.join(k8s, "kustomization.yaml"),
                     "secret-example.yaml holds placeholders and must not be a resource")
    secrets = {}
    path = os.path.join(k8s, "secret-example.yaml")
    if os.path.exists(path):
        for doc in load_documents(path):
            where = f"{path}: {doc.get('kind')}/{(doc.get('metadata') or {}).get('name')}"
            if check_object_shape(doc, where, k.get("namespace"), problems) and \
                    doc["kind"] == "Secret":
                data = dict(doc.get("stringData") or {})
                data.update(doc.get("data") or {})
                for key, value in data.items():
                    if "-----BEGIN" in str(value) or "PLACEHOLDER" not in str(value):
                        problems.add(where, f"{key} must be a PLACEHOLDER, not key material")
                secrets[doc["metadata"]["name"]] = set(data)
    return secrets


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--k8s-dir", required=True)
    parser.add_argument("--dockerfile", required=True)
    parser.add_argument("--server-bin", required=True)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--kubectl", help="cross-check the rendering with `KUBECTL kustomize`")
    group.add_argument("--no-kubectl", action="store_true")
    args = parser.parse_args()
    args.k8s_dir = os.path.abspath(args.k8s_dir)
    if not args.kubectl and not args.no_kubectl:
        args.kubectl = shutil.which("kubectl")

    problems = Problems()
    try:
        run = subprocess.run([args.server_bin, "--help"], capture_output=True, text=True,
                             timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        print(f"check-k8s: error: cannot run {args.server_bin} --help: {e}", file=sys.stderr)
        return 2
    help_flags = parse_help(run.stdout)
    if run.returncode != 0 or "listen" not in help_flags:
        print(f"check-k8s: error: {args.server_bin} --help lists no flags (exit "
              f"{run.returncode})", file=sys.stderr)
        return 2
    entrypoint, image_user = dockerfile_runtime(args.dockerfile)
    ctx = Context(args, help_flags, entrypoint, image_user)
    ctx.example_secrets = check_folder(ctx, problems)

    k = load_kustomization(args.k8s_dir, "Kustomization", problems) or {}
    enabled = {os.path.normpath(os.path.join(args.k8s_dir, c)) for c in k.get("components") or []}
    comp_root = os.path.join(args.k8s_dir, "components")
    optional = sorted(os.path.join(comp_root, d) for d in os.listdir(comp_root)
                      if os.path.isfile(os.path.join(comp_root, d, "kustomization.yaml"))) \
        if os.path.isdir(comp_root) else []
    optional = [c for c in optional if os.path.normpath(c) not in enabled]
    variants = [("base", [])] + [(f"+{os.path.basename(c)}", [c]) for c in optional]
    if len(optional) > 1:
        variants.append(("+" + "+".join(os.path.basename(c) for c in optional), optional))

    minor = kubectl_minor(args.kubectl) if args.kubectl else None
    cross_checked = []
    for variant, components in variants:
        objects = render(args.k8s_dir, components, problems, variant)
        if args.kubectl and (not components or (minor or 0) >= 21):
            theirs, error = kubectl_render(args.kubectl, args.k8s_dir, components)
            if error:
                problems.add(variant, f"`kubectl kustomize` fails: {error.splitlines()[0]}")
            else:
                mine = {object_key(o): o for o in objects}
                kubectl_objects = {object_key(o): o for o in theirs}
                if set(mine) != set(kubectl_objects):
                    problems.add(variant, f"kubectl kustomize renders {sorted(kubectl_objects)}, "
                                          f"this check {sorted(mine)}")
                for key in sorted(set(mine) & set(kubectl_objects)):
                    d = first_difference(mine[key], kubectl_objects[key])
                    if d:
                        problems.add(variant, f"{key[0]}/{key[2]} differs from kubectl "
                                              f"kustomize at {d}")
                cross_checked.append(variant)
        # The checks annotate the objects (_ports, _used): on a copy.
        check_objects(ctx, copy.deepcopy(objects), k.get("namespace"), variant, problems)

    if problems.items:
        # Variants repeat the base's problems (and the combined variant the
        # single ones'): list each once, under the first variant that has it.
        seen, shown = set(), []
        for p in problems.items:
            variant, _, message = p.partition(": ")
            if variant in dict(variants) and message:
                if message in seen:
                    continue
                seen.add(message)
            shown.append(p)
        print(f"check-k8s: {args.k8s_dir}: {len(shown)} problem(s):", file=sys.stderr)
        for p in shown:
            print(f"  - {p}", file=sys.stderr)
        return 1
    print(f"check-k8s: ok: {args.k8s_dir} ({', '.join(v for v, _ in variants)})")
    if args.kubectl:
        version = "client version unknown" if minor is None else f"client 1.{minor}"
        print(f"  kubectl kustomize ({args.kubectl}, {version}) renders the same objects: "
              f"{', '.join(cross_checked) or 'none'}"
              + ("" if len(cross_checked) == len(variants) else
                 " (adding components needs kubectl >= 1.21)"))
    else:
        print("  no kubectl (not installed, or KUBECTL=none): the rendering is not "
              "cross-checked with kubectl kustomize")
    base_args = ctx.commands.get("base", [])
    print(f"  base: {SERVER_BINARY} {' '.join(base_args)}")
    for variant, args_ in ctx.commands.items():
        if variant != "base":
            print(f"  {variant} adds: {' '.join(a for a in args_ if a not in base_args)}")
    for line in ctx.summary:
        print(f"  {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
