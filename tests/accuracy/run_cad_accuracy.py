#!/usr/bin/env python3
"""Accuracy on raw-CAD-style tessellations (issue 3, item 7), through the real
client and server, scored by the evaluator against the parts' exact GT.

Usage
  run_cad_accuracy.py --build DIR --shared DIR --out DIR [--thresholds FILE]

Builds the 20 stand-ins of tests/accuracy/make_cad_style.sh (the ten base GT
parts decimated onto their own vertices to 800 and 3000 faces: fans of
slivers on planes, a few triangles across a fillet) into OUT/meshes, starts
DIR/bin/blendseg-server --listen 127.0.0.1:0, runs
    DIR/bin/blendseg segment MESH --server HOST:PORT --out OUT/NAME
for each, once with the client's default position quantisation and once
lossless (--quantization-bits 0: the exact vertices, as `blendseg edit`
sends them), scores OUT/default-quantisation/NAME and OUT/lossless/NAME with
SHARED/tools/eval/evaluate.py, prints the per-mesh tables and checks the
means and per-mesh floors of FILE (default cad_thresholds.json beside this
script) on both sets. Exit 0 when every check passes,
1 when one fails, 77 (skip) without the ground truth, the evaluator or numpy.
"""
import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import run_accuracy as harness  # Server, run_client, log  # noqa: E402

SKIP = 77
METRICS = ("type_acc", "blend_iou", "seg_miou_area")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--shared", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--thresholds", default=os.path.join(HERE, "cad_thresholds.json"))
    a = ap.parse_args(argv)
    log = harness.log

    gt_dir = os.path.join(a.shared, "data", "gt")
    eval_dir = os.path.join(a.shared, "tools", "eval")
    if not os.path.isdir(gt_dir):
        log("SKIPPED: no ground truth at %s; the CAD-style accuracy test needs ../shared" % gt_dir)
        return SKIP
    if not os.path.exists(os.path.join(eval_dir, "evaluate.py")):
        log("SKIPPED: the evaluator %s/evaluate.py is absent" % eval_dir)
        return SKIP
    try:
        import numpy  # noqa: F401  (the evaluator and make_cad_style.sh need it)
    except ImportError:
        log("SKIPPED: numpy is not installed for %s (Debian: apt-get install python3-numpy)" % sys.executable)
        return SKIP
    sys.path.insert(0, eval_dir)
    import evaluate

    with open(a.thresholds) as fh:
        th = json.load(fh)
    meshes = os.path.join(a.out, "meshes")
    os.makedirs(meshes, exist_ok=True)
    env = dict(os.environ, BUILD=a.build, GT=gt_dir, PYTHON=sys.executable)
    with open(os.path.join(a.out, "make_cad_style.log"), "w") as lf:
        rc = subprocess.run(["bash", os.path.join(HERE, "make_cad_style.sh"), meshes], env=env,
                            stdout=lf, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        log("FAIL: make_cad_style.sh exited %d (see %s/make_cad_style.log)" % (rc, a.out))
        return 1

    server = harness.Server(os.path.join(a.build, "bin", "blendseg-server"),
                            os.path.join(a.out, "server.log"))
    address = server.start()
    client = os.path.join(a.build, "bin", "blendseg")
    sets = {}  # "default" / "lossless" -> rows
    try:
        for label, bits in (("default-quantisation", None), ("lossless", 0)):
            rows = sets.setdefault(label, [])
            log("%s positions:" % label)
            for ply in sorted(f for f in os.listdir(meshes) if f.endswith(".ply")):
                name = ply[:-4]
                mesh = os.path.join(meshes, ply)
                pred = os.path.join(a.out, label, name)
                err, wall = harness.run_client(
                    client, mesh, address, pred,
                    extra_args=() if bits is None else ("--quantization-bits", str(bits)))
                row = ({"name": name, "status": "invalid: " + err} if err
                       else evaluate.evaluate(mesh, pred))
                row["time_ms"] = wall
                rows.append(row)
                log("  %-24s %s" % (name, " ".join(
                    "%s %s" % (m, "-" if row.get(m) is None else "%.3f" % row[m]) for m in METRICS)
                    if row.get("status") == "ok" else row.get("status")))
    finally:
        stop_err = server.stop()
    failures = []
    if stop_err:
        failures.append(stop_err)
    for label, rows in sets.items():
        failures += check(label, rows, th, log)
    if failures:
        log("")
        for f in failures:
            log("FAIL: " + f)
        return 1
    return 0


def check(label, rows, th, log):
    """Prints the table of one set and returns its failures."""
    failures = []
    log("")
    log("%s positions" % label)
    log("| mesh | faces | type_acc | blend_iou | seg_miou_area | gt_p | pred_p | time_ms |")
    log("|---|---|---|---|---|---|---|---|")
    for r in rows:
        f = lambda k: "-" if r.get(k) is None else "%.3f" % r[k]  # noqa: E731
        log("| %s | %s | %s | %s | %s | %s | %s | %.0f |" % (
            r["name"], r.get("faces", "-"), f("type_acc"), f("blend_iou"), f("seg_miou_area"),
            r.get("n_gt_patches", "-"), r.get("n_pred_patches", "-"), r["time_ms"]))
    for r in rows:
        if r.get("status") != "ok":
            failures.append("%s %s: %s" % (label, r["name"], r.get("status")))

    ok = [r for r in rows if r.get("status") == "ok"]
    log("")
    for metric in METRICS:
        values = [r[metric] for r in ok if r.get(metric) is not None]
        mean = sum(values) / len(values) if values else float("nan")
        rule = th["mean"][metric]
        verdict = "PASS" if mean >= rule["floor"] else "FAIL"
        log("mean %-14s %.3f over %2d meshes (target %.2f, floor %.2f): %s" % (
            metric, mean, len(values), rule["target"], rule["floor"], verdict))
        if verdict == "FAIL":
            failures.append("%s: mean %s %.3f below its floor %.2f" % (label, metric, mean, rule["floor"]))
        floor = th["each_floor"].get(metric)
        if floor is not None:
            low = [(r["name"], r[metric]) for r in ok if r.get(metric) is not None and r[metric] < floor]
            log("each %-14s min %.3f (floor %.2f): %s" % (
                metric, min(values) if values else float("nan"), floor, "FAIL" if low else "PASS"))
            failures += ["%s: %s %s %.3f below the per-mesh floor %.2f" % (label, n, metric, v, floor)
                         for n, v in low]
    return failures


if __name__ == "__main__":
    sys.exit(main())
