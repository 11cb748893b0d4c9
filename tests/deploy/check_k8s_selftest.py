#!/usr/bin/env python3
"""check_k8s_selftest.py: shows that check_k8s.py fails where it should.

Usage: check_k8s_selftest.py --k8s-dir DIR --dockerfile FILE --server-bin BIN
                             [--kubectl PATH | --no-kubectl]

Each case copies DIR to a temporary folder, breaks one thing with an exact
text replacement (a case whose text is no longer in the manifests fails, so
the cases follow the manifests), runs check_k8s.py on the copy and requires
exit 1 with a problem that names the breakage and that the unbroken copy
does not have. Comparing with the unbroken copy keeps each case meaningful
while the manifests themselves have problems (for example flags the built
server does not have yet), and it shows the check is not failing everything.
Exit status: 0 when every case passes, 1 otherwise.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile

CHECK = os.path.join(os.path.dirname(os.path.abspath(__file__)), "check_k8s.py")

# (name, file, text, replacement, expected problem text)
CASES = [
    ("service selector matches no pods", "service.yaml",
     "    app.kubernetes.io/component: server\n  ports:",
     "    app.kubernetes.io/component: api\n  ports:",
     "Service/blendseg: selector {'app.kubernetes.io/name': 'blendseg', "
     "'app.kubernetes.io/component': 'api'} selects no pod template"),
    ("deployment selector differs from its pod labels", "deployment.yaml",
     "      app.kubernetes.io/component: server\n  strategy:",
     "      app.kubernetes.io/component: worker\n  strategy:",
     "does not match the pod labels"),
    ("targetPort names no container port", "service-headless.yaml",
     "targetPort: metrics", "targetPort: prometheus",
     "targetPort 'prometheus' is not a container port of Deployment/blendseg"),
    ("ConfigMap key referenced but missing", "configmap.yaml",
     '  max-faces: "1000000"\n', "",
     "ConfigMap blendseg-server has no key 'max-faces'"),
    ("ConfigMap key unused", "configmap.yaml",
     '  workers: "2"\n', '  workers: "2"\n  extra-knob: "1"\n',
     "key 'extra-knob' is used by no container"),
    ("ConfigMap value not a string", "configmap.yaml",
     'workers: "2"', "workers: 2",
     "data.workers must be a string"),
    ("undefined $(VAR) in args", "deployment.yaml",
     "--max-faces=$(BLENDSEG_MAX_FACES)", "--max-faces=$(BLENDSEG_MAXFACES)",
     "uses $(BLENDSEG_MAXFACES), which no env entry defines"),
    ("flag the server does not have", "deployment.yaml",
     "            - --metrics-listen=$(POD_IP):9090\n",
     "            - --metrics-listen=$(POD_IP):9090\n            - --no-such-flag=1\n",
     "flag --no-such-flag is not one that `blendseg-server --help` lists"),
    ("flag value the server rejects", "configmap.yaml",
     'log-level: "info"', 'log-level: "loud"',
     "blendseg-server rejects the command line (exit 2): blendseg-server: bad value 'loud' "
     "for --log-level"),
    ("listening on loopback only", "deployment.yaml",
     "          args:\n", "          command: [blendseg-server, --listen, 127.0.0.1:50051]\n"
     "          args:\n",
     "--listen 127.0.0.1:50051 is not reachable from outside the pod"),
    ("termination grace shorter than the drain", "deployment.yaml",
     "terminationGracePeriodSeconds: 45", "terminationGracePeriodSeconds: 30",
     "terminationGracePeriodSeconds 30 does not exceed the preStop sleep (5000 ms) + "
     "--shutdown-grace-ms (30000 ms)"),
    ("workers 0 (node cores)", "configmap.yaml",
     'workers: "2"', 'workers: "0"',
     "--workers must be set and > 0"),
    ("more workers than the memory budget holds", "configmap.yaml",
     'workers: "2"', 'workers: "4"',
     "4 workers x 1000000 faces need ~2061 MiB, more than --max-memory (1280 MiB)"),
    ("max-memory not below the limit", "configmap.yaml",
     'max-memory: "1342177280"', 'max-memory: "1610612736"',
     "--max-memory 1610612736 is not below the memory limit 1610612736"),
    ("root filesystem writable", "deployment.yaml",
     "readOnlyRootFilesystem: true", "readOnlyRootFilesystem: false",
     "container blendseg-server: readOnlyRootFilesystem must be true"),
    ("container may run as root", "deployment.yaml",
     "            runAsNonRoot: true\n", "            runAsNonRoot: false\n",
     "container blendseg-server: runAsNonRoot must be true"),
    ("seccomp unconfined", "deployment.yaml",
     "type: RuntimeDefault", "type: Unconfined",
     "seccompProfile must be RuntimeDefault, not 'Unconfined'"),
    ("capabilities kept", "deployment.yaml",
     'drop: ["ALL"]', 'drop: ["NET_RAW"]',
     "capabilities.drop must include ALL"),
    ("privilege escalation allowed", "deployment.yaml",
     "allowPrivilegeEscalation: false", "allowPrivilegeEscalation: true",
     "allowPrivilegeEscalation must be false"),
    ("no CPU request", "deployment.yaml",
     '              cpu: "2"\n', "",
     "resources.requests.cpu is not set"),
    ("gRPC probe on a port that is not the container's", "deployment.yaml",
     "              port: 50051\n              service:", "              port: 50052\n"
     "              service:",
     "readinessProbe: port 50052 is not a container port"),
    ("gRPC probe port by name", "deployment.yaml",
     "              port: 50051\n            periodSeconds: 10",
     "              port: grpc\n            periodSeconds: 10",
     "livenessProbe: a gRPC probe's port must be a number, not 'grpc'"),
    ("no liveness probe", "deployment.yaml",
     "          livenessProbe:\n", "          livenessProbeOff:\n",
     "livenessProbe is missing"),
    ("scrape annotation on the wrong port", "deployment.yaml",
     'prometheus.io/port: "9090"', 'prometheus.io/port: "9091"',
     "annotation prometheus.io/port '9091' is not the --metrics-listen port 9090"),
    ("metrics on every interface", "deployment.yaml",
     "--metrics-listen=$(POD_IP):9090", "--metrics-listen=0.0.0.0:9090",
     "--metrics-listen 0.0.0.0:9090 is not the pod's IP"),
    ("pod IP from an unknown field", "deployment.yaml",
     "fieldPath: status.podIP", "fieldPath: status.hostIP",
     "env POD_IP: fieldRef 'status.hostIP' is not known to this check"),
    ("no NetworkPolicy selects the pods", "networkpolicy.yaml",
     "      app.kubernetes.io/component: server\n  policyTypes:",
     "      app.kubernetes.io/component: api\n  policyTypes:",
     "Deployment/blendseg: no NetworkPolicy with Ingress selects its pods"),
    ("gRPC port open to every pod", "networkpolicy.yaml",
     "        - namespaceSelector: {}\n          podSelector:\n            matchLabels:\n"
     "              blendseg.io/client: \"true\"\n",
     "        - namespaceSelector: {}\n",
     "NetworkPolicy/blendseg: ingress[0]: admits port grpc from a peer without a client "
     "podSelector"),
    ("metrics port open to every namespace", "networkpolicy.yaml",
     "        - namespaceSelector:\n            matchLabels:\n"
     "              kubernetes.io/metadata.name: monitoring\n",
     "        - namespaceSelector: {}\n",
     "ingress[1]: admits port metrics from a peer without a namespaceSelector naming the "
     "monitoring namespace"),
    ("ingress rule without ports", "networkpolicy.yaml",
     "      ports:\n        - port: metrics\n          protocol: TCP\n", "",
     "ingress[1]: has no ports, so it admits every port"),
    ("ingress rule for another port", "networkpolicy.yaml",
     "        - port: metrics\n", "        - port: 8080\n",
     "admits port 8080, which is not the container's grpc or metrics port"),
    ("metrics port admitted to no one", "networkpolicy.yaml",
     "        - port: metrics\n", "        - port: grpc\n",
     "no NetworkPolicy admits the metrics port"),
    ("container privileged", "deployment.yaml",
     "            privileged: false\n", "            privileged: true\n",
     "container blendseg-server: must not be privileged"),
    ("replicas fixed under an HPA", "deployment.yaml",
     "  revisionHistoryLimit: 5\n", "  replicas: 3\n  revisionHistoryLimit: 5\n",
     "Deployment/blendseg sets replicas"),
    ("HPA targets another Deployment", "hpa.yaml",
     "    kind: Deployment\n    name: blendseg\n", "    kind: Deployment\n    name: blendseg-v2\n",
     "scaleTargetRef"),
    ("HPA apiVersion", "hpa.yaml",
     "apiVersion: autoscaling/v2\n", "apiVersion: autoscaling/v2beta2\n",
     "apiVersion must be autoscaling/v2, not 'autoscaling/v2beta2'"),
    ("PDB that blocks drains", "pdb.yaml",
     "maxUnavailable: 1", "minAvailable: 2",
     "minAvailable 2 >= minReplicas 2: a drain blocks"),
    ("manifest left out of the kustomization", "kustomization.yaml",
     "  - pdb.yaml\n", "",
     "pdb.yaml is not in resources"),
    ("kustomization lists a missing file", "kustomization.yaml",
     "  - pdb.yaml\n", "  - pdb.yaml\n  - missing.yaml\n",
     "resource 'missing.yaml' is not a file"),
    ("component patch no longer applies", os.path.join("components", "tls", "kustomization.yaml"),
     "        value: blendseg-server\n", "        value: server\n",
     "+tls: components/tls/kustomization.yaml: patches[0]: does not apply to "
     "Deployment/blendseg: test /spec/template/spec/containers/0/name == 'server' failed"),
    ("component mounts a key the Secret lacks", os.path.join("components", "auth",
                                                             "kustomization.yaml"),
     "{key: token, path: token}", "{key: tokens, path: token}",
     "key 'tokens' is not in Secret blendseg-auth of secret-example.yaml"),
    ("key material in the secret example", "secret-example.yaml",
     '"PLACEHOLDER: PEM private key of the server certificate"',
     '"-----BEGIN PRIVATE KEY-----\\nMIIE\\n-----END PRIVATE KEY-----"',
     "tls.key must be a PLACEHOLDER, not key material"),
]

# Only with kubectl: kustomize itself must reject what it cannot build.
KUBECTL_CASES = [
    ("kubectl kustomize fails on a missing file", "kustomization.yaml",
     "  - pdb.yaml\n", "  - pdb.yaml\n  - missing.yaml\n",
     "base: `kubectl kustomize` fails"),
]


def run_check(folder, args, use_kubectl):
    cmd = [sys.executable, CHECK, "--k8s-dir", folder, "--dockerfile", args.dockerfile,
           "--server-bin", args.server_bin]
    cmd += ["--kubectl", args.kubectl] if use_kubectl else ["--no-kubectl"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    problems = [line[4:] for line in run.stderr.splitlines() if line.startswith("  - ")]
    return run.returncode, problems, run.stdout + run.stderr


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--k8s-dir", required=True)
    parser.add_argument("--dockerfile", required=True)
    parser.add_argument("--server-bin", required=True)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--kubectl")
    group.add_argument("--no-kubectl", action="store_true")
    args = parser.parse_args()

    cases = [(c, False) for c in CASES] + [(c, True) for c in KUBECTL_CASES if args.kubectl]
    passed, failed = 0, 0
    with tempfile.TemporaryDirectory(prefix="check-k8s-selftest-") as tmp:
        baselines = {}
        for use_kubectl in sorted({k for _, k in cases}):
            pristine = os.path.join(tmp, "pristine")
            shutil.rmtree(pristine, ignore_errors=True)
            shutil.copytree(args.k8s_dir, pristine)
            status, problems, output = run_check(pristine, args, use_kubectl)
            if status not in (0, 1):
                print(f"selftest: the check cannot run on an unbroken copy:\n{output}")
                return 1
            baselines[use_kubectl] = set(problems)
        for (name, rel, text, replacement, expected), use_kubectl in cases:
            copy = os.path.join(tmp, "case")
            shutil.rmtree(copy, ignore_errors=True)
            shutil.copytree(args.k8s_dir, copy)
            path = os.path.join(copy, rel)
            with open(path, encoding="utf-8") as f:
                content = f.read()
            reason = None
            if content.count(text) != 1:
                reason = f"{rel} holds the text to break {content.count(text)} times, not once"
            else:
                with open(path, "w", encoding="utf-8") as f:
                    f.write(content.replace(text, replacement))
                status, problems, output = run_check(copy, args, use_kubectl)
                new = [p for p in problems if p not in baselines[use_kubectl]]
                if status != 1:
                    reason = f"exit {status}, not 1:\n{output}"
                elif not any(expected in p for p in new):
                    reason = (f"no new problem contains {expected!r}; new problems:\n  "
                              + "\n  ".join(new or ["(none)"]))
            if reason:
                failed += 1
                print(f"selftest: FAIL {name}: {reason}")
            else:
                passed += 1
                print(f"selftest: ok   {name}")
    print(f"selftest: {passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
