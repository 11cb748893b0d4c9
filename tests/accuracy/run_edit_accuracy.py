#!/usr/bin/python3
"""Accuracy of blend editing against the CAD ground truth (issue 5 item 4),
through the real client and server.

Usage
  run_edit_accuracy.py --build DIR --shared DIR --out DIR [--thresholds FILE]
                       [--cases LIST] [--no-reference] [--budget-s S]
  run_edit_accuracy.py --self-test --build DIR --shared DIR --out DIR

Main run
  Starts DIR/bin/blendseg-server --listen 127.0.0.1:0 and runs, for X in
  rounded_block, boss_plate, bracket (SHARED/data/gt: X has radius r, X_r2x
  2r, X_r05x r/2, X_sharp none; the same part otherwise):
      blendseg edit X.ply --scale 2    vs X_r2x
      blendseg edit X.ply --scale 0.5  vs X_r05x
      blendseg edit X.ply --sharpen    vs X_sharp
  and  blendseg edit rounded_block_sharp.ply --add-blends 6  vs rounded_block
  (corners where three blends meet included), each with --server HOST:PORT
  --out OUT/CASE. --cases keeps the cases whose name contains one of the
  comma-separated words (names: X.scale2, X.scale0.5, X.sharpen,
  rounded_block_sharp.add_blends6). For each case:
    distance   DIR/bin/blendseg-mesh-distance edited.ply TARGET.ply --json:
               symmetric Hausdorff and mean distance relative to the bbox
               diagonal (exact point-to-surface distances on the vertices and
               face lattices of both meshes; see mesh_distance.h);
    radius     `blendseg segment edited.ply` (segmented again, OUT/CASE/seg):
               every predicted blend patch is matched to the target's GT patch
               under most of its faces (nearest GT face centroid of up to 64
               of its faces); the face-weighted mean of |r - r_gt| / r_gt over
               the patches on GT blends must be within radius_rel_err_max, and
               every GT blend of >= large_blend_faces faces must be found.
               After --sharpen: no blend patch above sharpen_max_blend_faces.
               Unless --no-reference, the target GT mesh itself is segmented
               too and scored the same way (ref column: what the segmenter
               reaches on a perfect mesh, to tell editing errors from
               segmentation errors; not checked);
    kept       the distance tool's --kept mode: the vertices of X farther than
               kept_zone_radius_factor * max(r, r') + kept_zone_margin_edges
               median edge lengths of X from every GT blend face of X and of
               the target (r before, r' after
               the edit for that blend; one zone mesh per distance, written to
               OUT/CASE/zone_*.ply) must appear bit-identically in edited.ply.
  Prints a table (row per edit: hausdorff %, mean %, radius err %, kept,
  time s, PASS/FAIL) and writes it to OUT/edit_table.md, the figures to
  OUT/edit_results.json, the server log to OUT/server.log.

Self-test (--self-test)
  Checks the harness on the GT meshes alone (no server, no edit): the
  thresholds file; a mesh against itself passes the distance and kept checks;
  X against X_r2x fails both (the negative controls); the radius check passes
  the evaluator's perfect prediction of X_r2x and fails it with every radius
  5 % off or with the blends labelled as their surfaces; the sharpen check
  passes X_sharp's perfect prediction and fails X's.

Exit status: 0 every case PASS; 1 a FAIL (including an edit or segment call
that failed, a server crash or an exhausted time budget) or a failed
self-test check; 2 usage error; 77 (ctest SKIP_RETURN_CODE) the ground
truth, the evaluator or numpy is absent.

Only the standard library and numpy; run with /usr/bin/python3.
"""
import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.dont_write_bytecode = True  # no __pycache__ in the source tree
import run_accuracy as ra  # noqa: E402  (Server, run_client, the GT layout)

SKIP = 77
CLIENT_TIMEOUT_S = 300
TOOL_TIMEOUT_S = 120
MATCH_SAMPLES = 64  # faces per predicted patch used to find its GT patch

np = None  # numpy, imported in main() so that a missing numpy is a clear skip
ev = None  # the evaluator module
mt = None  # make_testdata module (self-test only)

HarnessError = ra.HarnessError
log = ra.log


class Case:
    """One edit: `args` on mesh `source`, compared with GT mesh `target`."""

    def __init__(self, source, tag, args, target, kind, value):
        self.source, self.tag, self.args, self.target = source, tag, args, target
        self.kind, self.value = kind, value  # kind: scale | sharpen | add
        self.name = "%s.%s" % (source, tag)

    def after(self, r):
        """radius after the edit of a blend of radius r of the source"""
        return {"scale": self.value * r, "sharpen": 0.0, "add": self.value}[self.kind]

    def before(self, r):
        """radius before the edit of a target blend of radius r"""
        return {"scale": r / self.value, "sharpen": 0.0, "add": 0.0}[self.kind]

    def describe(self):
        return "%s %s" % (self.source, " ".join(self.args))


def all_cases():
    out = []
    for x in ("rounded_block", "boss_plate", "bracket"):
        out.append(Case(x, "scale2", ["--scale", "2"], x + "_r2x", "scale", 2.0))
        out.append(Case(x, "scale0.5", ["--scale", "0.5"], x + "_r05x", "scale", 0.5))
        out.append(Case(x, "sharpen", ["--sharpen"], x + "_sharp", "sharpen", 0.0))
    out.append(Case("rounded_block_sharp", "add_blends6", ["--add-blends", "6"], "rounded_block", "add", 6.0))
    return out


THRESHOLD_KEYS = ("hausdorff_rel_max", "mean_rel_max", "radius_rel_err_max", "large_blend_faces",
                  "sharpen_max_blend_faces", "kept_zone_radius_factor", "kept_zone_margin_edges",
                  "far_missing_max", "spacing_edge_frac")


def validate_thresholds(th):
    errs = []
    for k in THRESHOLD_KEYS:
        v = th.get(k)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            errs.append("%s must be a number >= 0, got %r" % (k, v))
    for k in ("hausdorff_rel_max", "mean_rel_max", "radius_rel_err_max", "spacing_edge_frac"):
        if isinstance(th.get(k), (int, float)) and not th[k] > 0:
            errs.append("%s must be > 0" % k)
    below = th.get("below_target", {})
    if not isinstance(below, dict) or not all(isinstance(v, str) and v for v in below.values()):
        errs.append("below_target must map case names to the reason they miss the target")
    return errs


# --------------------------------------------------------------------------
# GT helpers
# --------------------------------------------------------------------------
def load_gt(gt_dir, name):
    ply = os.path.join(gt_dir, name + ".ply")
    mesh = ev.read_ply(ply)
    with open(os.path.join(gt_dir, name + ".json")) as fh:
        meta = json.load(fh)
    return ply, mesh, meta


def gt_blends(meta):
    return [p for p in meta.get("patches", []) if p.get("class") == "blend"]


def blend_radius(p):
    b = p.get("blend") or {}
    r = b.get("radius")
    if r is None:
        return None
    re_ = b.get("radius_end")
    return max(float(r), float(re_)) if re_ is not None else float(r)


def median_edge_length(mesh):
    V, F = mesh["vertices"], mesh["faces"]
    return float(np.median(np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2)))


def write_zones(case, src_mesh, src_meta, tgt_mesh, tgt_meta, th, out_dir):
    """One PLY per zone distance: the GT blend faces of the source and of the
    target whose zone distance factor * max(r, r') + margin (margin_edges
    median edge lengths of the source) is that value.
    Returns [(path, distance, faces)]."""
    pieces = {}
    margin = th["kept_zone_margin_edges"] * median_edge_length(src_mesh)
    for mesh, meta, side in ((src_mesh, src_meta, "source"), (tgt_mesh, tgt_meta, "target")):
        patch = np.asarray(mesh["face_props"]["patch"], np.int64)
        for p in gt_blends(meta):
            r = blend_radius(p)
            if r is None:
                raise HarnessError("%s: blend patch %s has no radius" % (meta.get("name"), p.get("id")))
            before, after = (r, case.after(r)) if side == "source" else (case.before(r), r)
            d = th["kept_zone_radius_factor"] * max(before, after) + margin
            F = mesh["faces"][patch == int(p["id"])]
            pieces.setdefault(round(d, 9), []).append((mesh["vertices"], F))
    zones = []
    for i, (d, parts) in enumerate(sorted(pieces.items())):
        Vs, Fs, off = [], [], 0
        for V, F in parts:
            used, inv = np.unique(F.reshape(-1), return_inverse=True)
            Vs.append(V[used])
            Fs.append(inv.reshape(-1, 3) + off)
            off += len(used)
        path = os.path.join(out_dir, "zone_%d.ply" % i)
        ev.write_ply(path, np.vstack(Vs), np.vstack(Fs))
        zones.append((path, d, int(sum(len(F) for F in Fs))))
    return zones


# --------------------------------------------------------------------------
# measurements
# --------------------------------------------------------------------------
def run_logged(cmd, log_path, timeout_s):
    t0 = time.monotonic()
    with open(log_path, "w") as lf:
        try:
            rc = subprocess.run(cmd, stdout=lf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                timeout=timeout_s).returncode
        except subprocess.TimeoutExpired:
            rc = "timeout after %.0f s" % timeout_s
    wall = time.monotonic() - t0
    if rc != 0:
        with open(log_path, errors="replace") as lf:
            tail = [ln.strip() for ln in lf.read().splitlines() if ln.strip()][-1:]
        return "exit %s: %s" % (rc, tail[0] if tail else "(no output)"), wall
    return None, wall


def run_distance(tool, a, b, th, out_dir, kept_input=None, zones=()):
    cmd = [tool, a, b, "--json", "--spacing-frac", repr(th["spacing_edge_frac"])]
    if kept_input is not None:
        cmd += ["--kept", kept_input]
        for path, d, _ in zones:
            cmd += ["--zone", path, "--far", repr(d)]
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=TOOL_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise HarnessError("%s did not finish within %d s" % (" ".join(cmd), TOOL_TIMEOUT_S))
    if p.returncode != 0:
        raise HarnessError("%s failed (exit %d): %s" % (" ".join(cmd), p.returncode, p.stderr.strip()))
    res = json.loads(p.stdout)
    res["tool_wall_s"] = time.monotonic() - t0
    with open(os.path.join(out_dir, "distance.json"), "w") as fh:
        json.dump(res, fh, indent=1)
    return res


def face_centroids(mesh):
    V, F = mesh["vertices"], mesh["faces"]
    return (V[F[:, 0]] + V[F[:, 1]] + V[F[:, 2]]) / 3.0


def nearest_rows(points, ref):
    """index of the nearest row of `ref` for each point (brute force, in
    chunks: a few thousand points against ~40k centroids)."""
    out = np.empty(len(points), np.int64)
    rr = np.einsum("ij,ij->i", ref, ref)
    for s in range(0, len(points), 256):
        P = points[s:s + 256]
        d = rr[None, :] - 2.0 * (P @ ref.T)
        out[s:s + 256] = np.argmin(d, axis=1)
    return out


def radius_metrics(mesh_ply, result, target_mesh, target_meta, large_faces):
    """Blend radii of a segmentation (result.json of MESH_PLY) against the GT
    patches of the target mesh they lie on."""
    mesh = ev.read_ply(mesh_ply)
    fp = np.asarray(result["face_patch"], np.int64)
    if len(fp) != len(mesh["faces"]):
        raise HarnessError("%s: face_patch has %d entries for %d faces" % (mesh_ply, len(fp), len(mesh["faces"])))
    cent = face_centroids(mesh)
    tcent = face_centroids(target_mesh)
    tpatch = np.asarray(target_mesh["face_props"]["patch"], np.int64)
    tpatches = {int(p["id"]): p for p in target_meta["patches"]}
    preds = [p for p in result.get("patches", [])
             if isinstance(p, dict) and str(p.get("class", "")).lower() == "blend"]
    rows, found = [], set()
    for p in preds:
        faces = np.nonzero(fp == int(p["id"]))[0]
        if len(faces) == 0:
            continue
        pick = faces[np.unique(np.linspace(0, len(faces) - 1, min(len(faces), MATCH_SAMPLES)).astype(np.int64))]
        ids, counts = np.unique(tpatch[nearest_rows(cent[pick], tcent)], return_counts=True)
        gid = int(ids[np.argmax(counts)])
        g = tpatches.get(gid, {})
        r = (p.get("blend") or {}).get("radius")
        row = {"id": int(p["id"]), "faces": int(len(faces)), "radius": r, "gt_patch": gid,
               "gt_class": g.get("class")}
        if g.get("class") == "blend":
            r_gt = blend_radius(g)
            row["gt_radius"] = r_gt
            ok = isinstance(r, (int, float)) and math.isfinite(r)
            row["rel_err"] = abs(r - r_gt) / r_gt if ok else float("inf")
            found.add(gid)
        rows.append(row)
    matched = [r for r in rows if "rel_err" in r]
    n = sum(r["faces"] for r in matched)
    weighted = sum(r["faces"] * r["rel_err"] for r in matched) / n if n else None
    missed = [int(g["id"]) for g in gt_blends(target_meta)
              if int(g.get("mesh_faces", 0)) >= large_faces and int(g["id"]) not in found]
    return {"patches": rows, "weighted_rel_err": weighted,
            "max_rel_err": max((r["rel_err"] for r in matched), default=None),
            "matched_faces": n, "spurious_faces": sum(r["faces"] for r in rows if "rel_err" not in r),
            "max_blend_faces": max((r["faces"] for r in rows), default=0),
            "gt_blends": len(gt_blends(target_meta)), "gt_blends_found": len(found),
            "missed_large_blends": missed}


def judge(case_kind, dist, radius, th):
    """[(check, value, limit, ok)] for one case; value None = not measured."""
    checks = []
    if dist is not None:
        checks.append(("hausdorff_rel", dist["hausdorff_rel"], th["hausdorff_rel_max"],
                       dist["hausdorff_rel"] <= th["hausdorff_rel_max"]))
        checks.append(("mean_rel", dist["mean_rel"], th["mean_rel_max"],
                       dist["mean_rel"] <= th["mean_rel_max"]))
        k = dist.get("kept")
        if k is not None:
            checks.append(("far_missing", k["far_missing"], th["far_missing_max"],
                           k["far_missing"] <= th["far_missing_max"]))
            # a zone that covers every vertex would make the check vacuous
            checks.append(("far_vertices", k["far"], 1, k["far"] >= 1))
    if radius is not None:
        if case_kind == "sharpen":
            checks.append(("max_blend_faces", radius["max_blend_faces"], th["sharpen_max_blend_faces"],
                           radius["max_blend_faces"] <= th["sharpen_max_blend_faces"]))
        else:
            w = radius["weighted_rel_err"]
            checks.append(("radius_rel_err", w, th["radius_rel_err_max"],
                           w is not None and w <= th["radius_rel_err_max"]))
            checks.append(("missed_large_blends", len(radius["missed_large_blends"]), 0,
                           not radius["missed_large_blends"]))
    return checks


# --------------------------------------------------------------------------
# the main run
# --------------------------------------------------------------------------
def pct(v, digits=4):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return "%.*f" % (digits, 100.0 * v)


def table(rows, th):
    below = th.get("below_target", {})
    lines = ["## Blend editing vs CAD ground truth",
             "",
             "Limits: hausdorff <= %s %%, mean <= %s %% of the bbox diagonal; radius err "
             "(face-weighted) <= %s %%; after sharpen no blend > %d faces; kept = input vertices far from "
             "the edit kept bit-identically / far vertices." % (
                 pct(th["hausdorff_rel_max"], 2), pct(th["mean_rel_max"], 3), pct(th["radius_rel_err_max"], 1),
                 th["sharpen_max_blend_faces"]),
             "",
             "| edit | target | hausdorff % | mean % | radius err % (max) | ref err % | blends found | kept "
             "| edit s | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        d, rad, ref = r.get("distance"), r.get("radius"), r.get("reference")
        if rad is None:
            rcell, blends = "-", "-"
        elif r["kind"] == "sharpen":
            rcell = "largest blend %d faces" % rad["max_blend_faces"]
            blends = "-"
        else:
            rcell = "%s (%s)" % (pct(rad["weighted_rel_err"], 2), pct(rad["max_rel_err"], 2))
            blends = "%d/%d" % (rad["gt_blends_found"], rad["gt_blends"])
            if rad["spurious_faces"]:
                blends += " (+%d faces off GT blends)" % rad["spurious_faces"]
        if ref is None:
            refcell = "-"
        elif r["kind"] == "sharpen":
            refcell = "%d faces" % ref["max_blend_faces"]
        else:
            refcell = pct(ref["weighted_rel_err"], 2)
        k = (d or {}).get("kept")
        kcell = "%d/%d" % (k["far_kept"], k["far"]) if k else "-"
        verdict = "PASS" if r["pass"] else ("BELOW-TARGET" if r["name"] in below else "FAIL")
        lines.append("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            r["edit"], r["target"], pct(d["hausdorff_rel"]) if d else "-",
            pct(d["mean_rel"], 5) if d else "-", rcell, refcell, blends, kcell,
            "%.1f" % r["edit_s"] if r.get("edit_s") is not None else "-", verdict))
    for r in rows:
        if not r["pass"]:
            lines.append("")
            if r["name"] in below:
                lines.append("BELOW-TARGET %s (known: %s): %s" % (r["name"], below[r["name"]],
                                                                   "; ".join(r["why"])))
            else:
                lines.append("FAIL %s: %s" % (r["name"], "; ".join(r["why"])))
    return "\n".join(lines) + "\n"


def run_case(case, a, client, tool, addr, gt_dir, th, refs):
    out_dir = os.path.join(a.out, case.name)
    os.makedirs(out_dir, exist_ok=True)
    row = {"name": case.name, "edit": case.describe(), "target": case.target, "kind": case.kind,
           "why": [], "pass": False}
    src_ply, src_mesh, src_meta = load_gt(gt_dir, case.source)
    tgt_ply, tgt_mesh, tgt_meta = load_gt(gt_dir, case.target)
    edited = os.path.join(out_dir, "edited.ply")
    for f in (edited, os.path.join(out_dir, "result.json")):
        if os.path.exists(f):
            os.remove(f)
    err, row["edit_s"] = run_logged([client, "edit", src_ply, "--server", addr, "--out", out_dir] + case.args,
                                    os.path.join(out_dir, "edit.log"), CLIENT_TIMEOUT_S + 30)
    if err is None and not os.path.exists(edited):
        err = "exit 0 but no %s" % edited
    if err is not None:
        row["why"].append("blendseg edit: " + err)
        return row
    zones = write_zones(case, src_mesh, src_meta, tgt_mesh, tgt_meta, th, out_dir)
    row["zones"] = [{"path": p, "far": d, "faces": n} for p, d, n in zones]
    row["distance"] = run_distance(tool, edited, tgt_ply, th, out_dir, kept_input=src_ply, zones=zones)
    seg_dir = os.path.join(out_dir, "seg")
    err, row["segment_s"] = ra.run_client(client, edited, addr, seg_dir, CLIENT_TIMEOUT_S)
    row["segment_s"] /= 1000.0
    if err is not None:
        row["why"].append("blendseg segment edited.ply: " + err)
    else:
        with open(os.path.join(seg_dir, "result.json")) as fh:
            res = json.load(fh)
        row["radius"] = radius_metrics(edited, res, tgt_mesh, tgt_meta, th["large_blend_faces"])
    if not a.no_reference:
        if case.target not in refs:
            ref_dir = os.path.join(a.out, "reference", case.target)
            err, _ = ra.run_client(client, tgt_ply, addr, ref_dir, CLIENT_TIMEOUT_S)
            if err is None:
                with open(os.path.join(ref_dir, "result.json")) as fh:
                    refs[case.target] = radius_metrics(tgt_ply, json.load(fh), tgt_mesh, tgt_meta,
                                                       th["large_blend_faces"])
            else:
                refs[case.target] = None
                log("  reference segmentation of %s failed: %s" % (case.target, err))
        row["reference"] = refs[case.target]
    checks = judge(case.kind, row.get("distance"), row.get("radius"), th)
    row["checks"] = [{"check": c, "value": v, "limit": lim, "ok": ok} for c, v, lim, ok in checks]
    row["why"] += ["%s %s (limit %s)" % (c, v, lim) for c, v, lim, ok in checks if not ok]
    row["pass"] = not row["why"]
    return row


def main_run(a, th):
    gt_dir = os.path.join(a.shared, "data", "gt")
    bindir = os.path.join(a.build, "bin")
    server_bin, client, tool = (os.path.join(bindir, b) for b in
                                ("blendseg-server", "blendseg", "blendseg-mesh-distance"))
    for b in (server_bin, client, tool):
        if not os.access(b, os.X_OK):
            raise HarnessError("%s is missing (build the targets blendseg-server, blendseg and "
                               "blendseg-mesh-distance)" % b)
    filt = [w.strip() for w in a.cases.split(",") if w.strip()] if a.cases else []
    cases = [c for c in all_cases() if not filt or any(w in c.name for w in filt)]
    if not cases:
        raise HarnessError("no case matches --cases %s" % a.cases)
    for c in cases:
        for n in (c.source, c.target):
            if not os.path.exists(os.path.join(gt_dir, n + ".ply")):
                raise HarnessError("GT mesh %s is missing from %s" % (n, gt_dir))
    os.makedirs(a.out, exist_ok=True)
    log("edit accuracy: %d cases\n  build %s\n  gt %s\n  out %s" % (len(cases), a.build, gt_dir, a.out))
    t_start = time.monotonic()
    server = ra.Server(server_bin, os.path.join(a.out, "server.log"))
    rows, refs, failures = [], {}, []
    try:
        addr = server.start()
        log("server: %s (log %s)" % (addr, server.log_path))
        for c in cases:
            if time.monotonic() - t_start > a.budget_s:
                rows.append({"name": c.name, "edit": c.describe(), "target": c.target, "kind": c.kind,
                             "pass": False, "why": ["not run: time budget of %.0f s spent" % a.budget_s]})
                log("  %-34s NOT RUN (time budget)" % c.name)
                continue
            row = run_case(c, a, client, tool, addr, gt_dir, th, refs)
            server.check_alive()
            rows.append(row)
            d = row.get("distance") or {}
            log("  %-34s %s  hausdorff %s %%  mean %s %%  edit %.1f s%s" % (
                c.name, "PASS" if row["pass"] else "FAIL", pct(d.get("hausdorff_rel")),
                pct(d.get("mean_rel"), 5), row.get("edit_s") or 0.0,
                "" if row["pass"] else "  (" + "; ".join(row["why"]) + ")"))
    finally:
        stop_err = server.stop()
    if stop_err:
        failures.append(stop_err)
    md = table(rows, th)
    log("")
    log(md)
    with open(os.path.join(a.out, "edit_table.md"), "w") as fh:
        fh.write(md)
    with open(os.path.join(a.out, "edit_results.json"), "w") as fh:
        json.dump(ev.sanitize({"cases": rows, "thresholds": th, "failures": failures}), fh, indent=1)
    for f in failures:
        log("FAILURE: " + f)
    # Cases listed in below_target are reported but do not fail the run (the
    # known gaps, each with its reason); a listed case that passes is noted
    # so that the list shrinks.
    below = th.get("below_target", {})
    ok = all(r["pass"] or r["name"] in below for r in rows) and not failures
    for r in rows:
        if r["pass"] and r["name"] in below:
            log("NOTE: %s now passes; remove it from below_target" % r["name"])
    log("time: %.1f s" % (time.monotonic() - t_start))
    log("edit accuracy: %s (%d of %d cases pass, %d below target)" % (
        "PASS" if ok else "FAIL", sum(1 for r in rows if r["pass"]), len(rows),
        sum(1 for r in rows if not r["pass"] and r["name"] in below)))
    return 0 if ok else 1


# --------------------------------------------------------------------------
# self-test
# --------------------------------------------------------------------------
def self_test(a, th):
    gt_dir = os.path.join(a.shared, "data", "gt")
    tool = os.path.join(a.build, "bin", "blendseg-mesh-distance")
    if not os.access(tool, os.X_OK):
        raise HarnessError("%s is missing (build the target blendseg-mesh-distance)" % tool)
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="edit-self-test-", dir=a.out)
    fails, n = [], [0]

    def check(cond, what):
        n[0] += 1
        if not cond:
            fails.append(what)
        log("  %s %s" % ("ok  " if cond else "FAIL", what))

    def failed_checks(checks):
        return sorted(c for c, _, _, ok in checks if not ok)

    try:
        check(not validate_thresholds(th), "thresholds valid: %s" % "; ".join(validate_thresholds(th)))
        bad = dict(th, spacing_edge_frac=0)
        check(bool(validate_thresholds(bad)), "a spacing of 0 is refused")

        case = next(c for c in all_cases() if c.name == "rounded_block.scale2")
        src_ply, src_mesh, src_meta = load_gt(gt_dir, case.source)
        tgt_ply, tgt_mesh, tgt_meta = load_gt(gt_dir, case.target)
        zones = write_zones(case, src_mesh, src_meta, tgt_mesh, tgt_meta, th, work)
        edge = median_edge_length(src_mesh)
        want = th["kept_zone_radius_factor"] * 12.0 + th["kept_zone_margin_edges"] * edge
        check(len(zones) == 1 and abs(zones[0][1] - want) < 1e-9 and 1.0 < edge < 1.4,
              "rounded_block x2: one zone at %g * 12 + %g * %.3f = %g mm (got %s)" % (
                  th["kept_zone_radius_factor"], th["kept_zone_margin_edges"], edge, want, [z[1] for z in zones]))

        # a mesh against itself: every distance and kept check passes
        same = run_distance(tool, src_ply, src_ply, th, work, kept_input=src_ply, zones=zones)
        check(same["hausdorff"] < 1e-9 * same["bbox_diag"] and same["mean"] < 1e-9 * same["bbox_diag"],
              "X vs X: hausdorff %g, mean %g (want 0)" % (same["hausdorff"], same["mean"]))
        check(same["kept"]["kept"] == same["kept"]["input_vertices"] and same["kept"]["far"] > 0,
              "X vs X: all %d vertices kept, %d far from the zone" % (same["kept"]["input_vertices"],
                                                                       same["kept"]["far"]))
        check(failed_checks(judge("scale", same, None, th)) == [], "X vs X passes the distance and kept checks")

        # negative controls: X is not X_r2x, and its vertices are not X_r2x's
        other = run_distance(tool, src_ply, tgt_ply, th, work, kept_input=tgt_ply, zones=zones)
        log("  rounded_block vs rounded_block_r2x: hausdorff %s %%, mean %s %%, far missing %d of %d, %.2f s" % (
            pct(other["hausdorff_rel"]), pct(other["mean_rel"], 5), other["kept"]["far_missing"],
            other["kept"]["far"], other["tool_wall_s"]))
        check(failed_checks(judge("scale", other, None, th)) == ["far_missing", "hausdorff_rel", "mean_rel"],
              "X vs X_r2x fails hausdorff, mean and kept: %s" % failed_checks(judge("scale", other, None, th)))
        # the r -> 2r change moves the surface by about (sqrt(2) - 1) * (12 - 6) mm at the corners of the
        # fillet sections, so the Hausdorff distance is at least (sqrt(2) - 1) * 6 * ~0.9
        check(other["hausdorff"] > 0.9 * (math.sqrt(2) - 1) * 6 and other["hausdorff"] < 12,
              "X vs X_r2x hausdorff %.3f mm is that of r 6 -> 12" % other["hausdorff"])

        # radius check on the evaluator's perfect prediction of the target
        perfect = os.path.join(work, "perfect")
        res = mt.make_prediction(tgt_ply, perfect, "perfect")
        rm = radius_metrics(tgt_ply, res, tgt_mesh, tgt_meta, th["large_blend_faces"])
        check(rm["weighted_rel_err"] == 0 and not rm["missed_large_blends"]
              and rm["gt_blends_found"] == rm["gt_blends"],
              "perfect prediction: radius err %s, %d/%d blends found" % (rm["weighted_rel_err"],
                                                                         rm["gt_blends_found"], rm["gt_blends"]))
        check(failed_checks(judge("scale", None, rm, th)) == [], "perfect prediction passes the radius checks")
        off = json.loads(json.dumps(res))
        for p in off["patches"]:
            if p.get("class") == "blend":
                p["blend"]["radius"] *= 1.05
        rm_off = radius_metrics(tgt_ply, off, tgt_mesh, tgt_meta, th["large_blend_faces"])
        check(abs(rm_off["weighted_rel_err"] - 0.05) < 1e-9 and
              failed_checks(judge("scale", None, rm_off, th)) == ["radius_rel_err"],
              "radii 5 %% off: err %.4f, radius check fails" % rm_off["weighted_rel_err"])
        noblend = mt.make_prediction(tgt_ply, os.path.join(work, "noblend"), "noblend")
        rm_nb = radius_metrics(tgt_ply, noblend, tgt_mesh, tgt_meta, th["large_blend_faces"])
        check(failed_checks(judge("scale", None, rm_nb, th)) == ["missed_large_blends", "radius_rel_err"],
              "blends labelled as their surfaces: %d large blends missed" % len(rm_nb["missed_large_blends"]))

        # sharpen: X_sharp's perfect prediction has no blend, X's has
        sh_ply, sh_mesh, sh_meta = load_gt(gt_dir, "rounded_block_sharp")
        sh = mt.make_prediction(sh_ply, os.path.join(work, "sharp"), "perfect")
        rm_sh = radius_metrics(sh_ply, sh, sh_mesh, sh_meta, th["large_blend_faces"])
        check(failed_checks(judge("sharpen", None, rm_sh, th)) == [], "sharp part: no blend, sharpen check passes")
        # only the predicted blends matter to the sharpen check, whatever they lie on
        rb = mt.make_prediction(src_ply, os.path.join(work, "rounded"), "perfect")
        rm_rb = radius_metrics(src_ply, rb, src_mesh, src_meta, th["large_blend_faces"])
        check(failed_checks(judge("sharpen", None, rm_rb, th)) == ["max_blend_faces"],
              "rounded part scored as sharpened: largest blend %d faces, sharpen check fails"
              % rm_rb["max_blend_faces"])
    finally:
        shutil.rmtree(work, ignore_errors=True)
    log("")
    log("%d passed, %d failed" % (n[0] - len(fails), len(fails)))
    return 0 if not fails else 1


# --------------------------------------------------------------------------
def main(argv=None):
    global np, ev, mt
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True,
                    help="build folder with bin/blendseg-server, bin/blendseg, bin/blendseg-mesh-distance")
    ap.add_argument("--shared", required=True, help="the shared folder (data/gt, tools/eval)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--thresholds", default=os.path.join(HERE, "edit_thresholds.json"))
    ap.add_argument("--cases", default="", help="comma-separated words; keep the cases whose name contains one")
    ap.add_argument("--no-reference", action="store_true",
                    help="do not segment the target GT meshes for the ref column")
    ap.add_argument("--budget-s", type=float, default=750.0,
                    help="time for all cases; cases past it are not run and fail (default 750 s; "
                         "ctest's TIMEOUT is 900 s)")
    ap.add_argument("--self-test", action="store_true", help="check the harness on the GT meshes alone")
    a = ap.parse_args(argv)

    gt_dir = os.path.join(a.shared, "data", "gt")
    eval_dir = os.path.join(a.shared, "tools", "eval")
    if not os.path.isdir(gt_dir) or not os.path.exists(os.path.join(gt_dir, "rounded_block.ply")):
        log("SKIPPED: no ground truth at %s; the edit accuracy test needs ../shared" % gt_dir)
        return SKIP
    if not os.path.exists(os.path.join(eval_dir, "evaluate.py")):
        log("SKIPPED: the evaluator %s/evaluate.py is absent" % eval_dir)
        return SKIP
    try:
        import numpy
    except ImportError:
        log("SKIPPED: numpy is not installed for %s (Debian: apt-get install python3-numpy)" % sys.executable)
        return SKIP
    np = ra.np = numpy
    sys.path.insert(0, eval_dir)
    import evaluate
    ev = ra.ev = evaluate
    if a.self_test:
        try:
            import make_testdata
            mt = make_testdata
        except ImportError:
            log("SKIPPED: %s/make_testdata.py is absent" % eval_dir)
            return SKIP
    with open(a.thresholds) as fh:
        th = json.load(fh)
    errs = validate_thresholds(th)
    if errs and not a.self_test:
        log("edit accuracy: FAIL: thresholds file %s: %s" % (a.thresholds, "; ".join(errs)))
        return 1

    def on_signal(signum, frame):
        raise ra.Interrupted("signal %d" % signum)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        return self_test(a, th) if a.self_test else main_run(a, th)
    except (HarnessError, ra.Interrupted) as e:
        log("edit accuracy: FAIL: %s" % e)
        return 1


if __name__ == "__main__":
    sys.exit(main())
