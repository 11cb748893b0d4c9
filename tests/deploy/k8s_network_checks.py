"""k8s_network_checks.py: the NetworkPolicy checks of check_k8s.py.

Every pod template of a Deployment must be selected by a NetworkPolicy
with Ingress in its policyTypes, whose ingress rules together:
  - name their ports and their peers (a rule without `ports` admits every
    port, one without `from` every source);
  - admit only the container's grpc and metrics ports;
  - admit the grpc port only from peers with a client podSelector (non-empty
    matchLabels; no ipBlock);
  - admit the metrics port only from peers with a namespaceSelector with
    non-empty matchLabels (the monitoring namespace), no ipBlock;
  - admit the grpc port at all, and the metrics port when the container has
    one (else clients or Prometheus cannot connect).
"""

API_VERSION = "networking.k8s.io/v1"


def _labels_match(selector, labels):
    return all(labels.get(k) == v for k, v in selector.items())


def _selects(policy, labels):
    selector = (policy.get("spec") or {}).get("podSelector")
    if selector is None:
        return False
    if selector.get("matchExpressions"):
        return False  # not understood here: reported by the caller as selecting nothing
    return _labels_match(selector.get("matchLabels") or {}, labels)


def _resolve(port, container_ports):
    if isinstance(port, int):
        for name, number in container_ports.items():
            if number == port:
                return name
        return None
    return port if port in container_ports else None


def _peer_problem(peer, port_name):
    """Why `peer` may not reach `port_name` (grpc or metrics), or None."""
    if "ipBlock" in peer:
        return "an ipBlock (addresses, not pods)"
    if port_name == "grpc":
        pods = peer.get("podSelector")
        if not pods or not pods.get("matchLabels"):
            return "a peer without a client podSelector (matchLabels)"
    if port_name == "metrics":
        namespaces = peer.get("namespaceSelector")
        if not namespaces or not namespaces.get("matchLabels"):
            return "a peer without a namespaceSelector naming the monitoring namespace"
    return None


def check_network_policies(policies, deployments, variant, problems):
    """Checks `policies` (NetworkPolicy objects) against the pod templates of
    `deployments`, whose containers carry their ports in c["_ports"]."""
    for policy in policies:
        where = f"{variant}: NetworkPolicy/{policy['metadata']['name']}"
        spec = policy.get("spec") or {}
        if "podSelector" not in spec:
            problems.add(where, "spec.podSelector is missing (it is required; {} = every pod)")
        if not any(_selects(policy, d["spec"]["template"]["metadata"]["labels"])
                   for d in deployments):
            problems.add(where, f"podSelector {spec.get('podSelector')} selects no pod template")
    for dep in deployments:
        where = f"{variant}: Deployment/{dep['metadata']['name']}"
        labels = dep["spec"]["template"]["metadata"]["labels"]
        mine = [p for p in policies if _selects(p, labels) and
                "Ingress" in ((p.get("spec") or {}).get("policyTypes") or ["Ingress"])]
        if not mine:
            problems.add(where, "no NetworkPolicy with Ingress selects its pods: every pod in "
                                "the cluster can reach them")
            continue
        ports = {}
        for c in dep["spec"]["template"]["spec"]["containers"]:
            ports.update(c.get("_ports") or {})
        admitted = set()
        for policy in mine:
            pwhere = f"{variant}: NetworkPolicy/{policy['metadata']['name']}"
            for i, rule in enumerate(policy["spec"].get("ingress") or []):
                rwhere = f"{pwhere}: ingress[{i}]"
                if not rule.get("ports"):
                    problems.add(rwhere, "has no ports, so it admits every port")
                if not rule.get("from"):
                    problems.add(rwhere, "has no `from`, so it admits every source")
                for p in rule.get("ports") or []:
                    name = _resolve(p.get("port"), ports)
                    if name not in ("grpc", "metrics"):
                        problems.add(rwhere, f"admits port {p.get('port')!r}, which is not the "
                                             "container's grpc or metrics port")
                        continue
                    admitted.add(name)
                    for peer in rule.get("from") or []:
                        why = _peer_problem(peer, name)
                        if why:
                            problems.add(rwhere, f"admits port {name} from {why}")
        if "grpc" in ports and "grpc" not in admitted:
            problems.add(where, "no NetworkPolicy admits the grpc port: clients cannot call")
        if "metrics" in ports and "metrics" not in admitted:
            problems.add(where, "no NetworkPolicy admits the metrics port: Prometheus cannot "
                                "scrape it")
