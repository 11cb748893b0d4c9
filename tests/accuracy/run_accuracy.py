#!/usr/bin/python3
"""Accuracy test of blendseg against the CAD ground truth, through the real
client and server, with a plane-only baseline (CGAL VSA) beside it.

Usage
  run_accuracy.py --build DIR --shared DIR --out DIR [--variants LIST]
                  [--meshes LIST] [--thresholds FILE] [--seed N] [--no-vsa]
                  [--suggest-floors] [--keep-gt] [--budget-s S]
  run_accuracy.py --self-test --shared DIR --out DIR [--meshes LIST]

Main run
  Starts DIR/bin/blendseg-server --listen 127.0.0.1:0, and for every variant
  (default base,motion,scale1e-3,scale1e3) and every ground-truth mesh
  (SHARED/data/gt/NAME.ply with NAME.json beside it; --meshes keeps the names
  that contain one of the comma-separated words) runs
      DIR/bin/blendseg segment MESH --server HOST:PORT --out OUT/VARIANT/NAME
  and scores OUT/VARIANT/NAME/result.json with the evaluator
  (SHARED/tools/eval/evaluate.py, imported as a module).

  Variants: base = the GT file as it is; motion = a random rigid motion;
  scale1e-3 / scale1e3 = a uniform scale by 1e-3 / 1e3 plus a random rigid
  motion. Each transformed variant gets its own GT folder (a temporary
  folder, or OUT/gt_VARIANT with --keep-gt) holding the transformed mesh
  (which is also the client's input) and the correspondingly transformed GT
  json: every point, normal, axis, apex, centre and trajectory is mapped,
  radii, lengths and bbox_diag are scaled, areas by the square, angles kept.
  The evaluator therefore scores what the service returns in that frame. The
  motions are drawn from numpy's default_rng([seed, variant, mesh]) and printed.

  Then it prints, per variant, the evaluator's Markdown table; per transformed
  variant the comparison with base (type_acc, blend_iou, seg_miou_area per mesh,
  "same" when every difference is at most 0.01); the VSA baseline table on the
  base variant beside the service's mean row, with times per mesh; and every
  check of thresholds.json with target, floor, value and PASS / BELOW-TARGET /
  FAIL. Files: OUT/VARIANT/summary.md and metrics.json, OUT/vsa/...,
  OUT/checks.json, OUT/server.log, OUT/VARIANT/NAME/client.log.

  --suggest-floors writes OUT/suggested_thresholds.json: thresholds.json with
  every floor recomputed from this run by the file's floor_policy (raise the
  floors by copying the ones that moved up).

Self-test (--self-test)
  Checks the GT transform: for each selected mesh and each transformed variant,
  (1) the evaluator's perfect prediction (make_testdata.py, mode perfect) made
  from the transformed GT scores the same as the one made from the base GT,
  (2) the 'merged' reference prediction (blends merged into a support: wrong
  classes, non-zero fit distances), moved into the new frame, scores the same
  against the transformed GT as the original against the base GT, and
  (3) deliberately broken transforms (trajectories not moved, normals not
  rotated, bbox_diag not scaled) ARE detected by the same comparison. Also
  checks the predicted-blend-area computation and the verdict logic, and that
  thresholds.json is well formed.

  Meshes: without --meshes, the list "meshes" of thresholds.json (the 22 iso
  meshes its floors were set on; the CAD exports and scans in the same folder
  are scored separately); --meshes WORDS selects any GT mesh by name.

  --budget-s (default 600): the time all segmentations may take; a mesh not
  started within it is not run and counts as a failure (a pipeline too slow for
  CI shows up as that, not as a ctest kill).

Exit status: 0 all floors met; 1 a floor failed, a prediction was invalid, the
client failed, the server crashed or did not stop cleanly, the time budget ran
out, or a self-test check failed; 2 usage error; 77 (ctest SKIP_RETURN_CODE) the ground truth or
the evaluator is absent.

Only the standard library and numpy; run with /usr/bin/python3.
"""
import argparse
import copy
import ctypes
import json
import math
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zlib

SKIP = 77
HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_VARIANTS = ("base", "motion", "scale1e-3", "scale1e3")
VARIANT_SCALE = {"base": None, "motion": 1.0, "scale1e-3": 1e-3, "scale1e3": 1e3}
COMPARE_METRICS = ("type_acc", "blend_iou", "seg_miou_area")
SERVER_START_TIMEOUT_S = 60
SERVER_STOP_TIMEOUT_S = 30
CLIENT_TIMEOUT_S = 300

np = None   # numpy, imported in main() so that a missing numpy is a clear skip
ev = None   # the evaluator module
mt = None   # make_testdata module


class HarnessError(Exception):
    """A failure of the run itself (server crash, bad GT, ...): exit 1."""


class Interrupted(Exception):
    pass


def log(msg=""):
    sys.stdout.write(msg + "\n")
    sys.stdout.flush()


# --------------------------------------------------------------------------
# rigid motions and the GT / prediction transform
# --------------------------------------------------------------------------
class Similarity:
    """x -> s * R x + t"""

    def __init__(self, R, t, s):
        self.R = np.asarray(R, np.float64).reshape(3, 3)
        self.t = np.asarray(t, np.float64).reshape(3)
        self.s = float(s)

    def point(self, p):
        return (self.s * (self.R @ np.asarray(p, np.float64).reshape(3)) + self.t).tolist()

    def points(self, P):
        P = np.asarray(P, np.float64).reshape(-1, 3)
        return self.s * (P @ self.R.T) + self.t

    def direction(self, d):
        return (self.R @ np.asarray(d, np.float64).reshape(3)).tolist()

    def length(self, x):
        return x * self.s

    def matrix34(self):
        return np.hstack([self.s * self.R, self.t[:, None]])

    def describe(self):
        R = self.R
        angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))
        axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        n = np.linalg.norm(axis)
        axis = axis / n if n > 1e-12 else np.array([1.0, 0.0, 0.0])
        return "scale %g, rotation %.2f deg about (%.4f, %.4f, %.4f), translation (%.6g, %.6g, %.6g)" % (
            self.s, angle, axis[0], axis[1], axis[2], self.t[0], self.t[1], self.t[2])


def make_motion(seed, variant, name, scale, diag):
    """A seeded random rotation (uniform on SO(3)) and a translation of up to
    one (scaled) bbox diagonal per axis, then the uniform scale."""
    rng = np.random.default_rng([seed, zlib.crc32(variant.encode()), zlib.crc32(name.encode())])
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    t = rng.uniform(-1.0, 1.0, 3) * diag * scale
    return Similarity(R, t, scale)


# GT surface params by kind; an unknown key is an error, so that a change of
# the GT schema is noticed instead of being silently left untransformed.
PARAM_POINTS = {"point", "axis_point", "apex", "ref_point", "center"}
PARAM_DIRS = {"normal", "axis_dir"}
PARAM_LENGTHS = {"radius", "ref_radius", "major_radius", "minor_radius"}
PARAM_ANGLES = {"half_angle"}
GT_BLEND_KEYS = {"radius", "radius_end", "variable", "corner", "supports", "supports_method",
                 "convex", "trajectory", "trajectory_radius"}
GT_PATCH_SCALARS = {"id", "class", "surface", "role", "mesh_faces", "orientation"}
PART_PARAM_NONLENGTH = re.compile(r"(^n_|_deg$|^angle|count)")


def _transform_params(params, M, where):
    out = {}
    for k, v in params.items():
        if k in PARAM_POINTS:
            out[k] = M.point(v)
        elif k in PARAM_DIRS:
            out[k] = M.direction(v)
        elif k in PARAM_LENGTHS:
            out[k] = M.length(float(v))
        elif k in PARAM_ANGLES:
            out[k] = v
        else:
            raise HarnessError("%s: unknown surface parameter %r (cannot transform it)" % (where, k))
    return out


def _transform_trajectory(tr, M):
    """a trajectory as the GT or a prediction writes it: a bare point list,
    {"points": [...], "closed"?, "bspline"?} or {"polylines": [[...], ...]}"""
    if tr is None:
        return None
    if isinstance(tr, list):
        return M.points(tr).tolist() if len(tr) else []
    if isinstance(tr, dict):
        out = dict(tr)
        if "points" in tr:
            out["points"] = M.points(tr["points"]).tolist() if len(tr["points"]) else []
        if "polylines" in tr:
            out["polylines"] = [M.points(pl).tolist() if len(pl) else [] for pl in tr["polylines"]]
        if isinstance(tr.get("bspline"), dict) and "control_points" in tr["bspline"]:
            b = dict(tr["bspline"])
            b["control_points"] = M.points(b["control_points"]).tolist()
            out["bspline"] = b
        return out
    raise HarnessError("trajectory of unknown form %r" % type(tr).__name__)


def transform_gt_json(meta, M, note):
    """The GT json seen in the frame x -> M(x)."""
    out = copy.deepcopy(meta)
    s = M.s
    out["bbox_diag"] = meta["bbox_diag"] * s
    if meta.get("noise_sigma") is not None:
        out["noise_sigma"] = meta["noise_sigma"] * s
    old = np.asarray(meta.get("transform", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]), np.float64)
    A = np.vstack([old, [0, 0, 0, 1]])
    B = np.vstack([M.matrix34(), [0, 0, 0, 1]])
    out["transform"] = (B @ A)[:3].tolist()
    pp = meta.get("part_params")
    if isinstance(pp, dict):
        out["part_params"] = {k: (v * s if isinstance(v, (int, float)) and not isinstance(v, bool)
                                  and not PART_PARAM_NONLENGTH.search(k) else v)
                              for k, v in pp.items()}
    tess = meta.get("tessellation")
    if isinstance(tess, dict):
        t2 = dict(tess)
        for k in ("target_edge_length", "lin_defl"):
            if isinstance(t2.get(k), (int, float)):
                t2[k] = t2[k] * s
        out["tessellation"] = t2
    if isinstance(meta.get("adjacency"), list):
        out["adjacency"] = [[a[0], a[1], a[2] * s] + list(a[3:]) for a in meta["adjacency"]]
    patches = []
    for p in meta["patches"]:
        where = "%s patch %s" % (meta.get("name"), p.get("id"))
        q = {}
        for k, v in p.items():
            if k in GT_PATCH_SCALARS:
                q[k] = v
            elif k == "area":
                q[k] = v * s * s
            elif k == "params":
                q[k] = _transform_params(v, M, where)
            elif k == "blend":
                b = {}
                for bk, bv in v.items():
                    if bk not in GT_BLEND_KEYS:
                        raise HarnessError("%s: unknown blend key %r (cannot transform it)" % (where, bk))
                    if bk in ("radius", "radius_end"):
                        b[bk] = None if bv is None else bv * s
                    elif bk == "trajectory":
                        b[bk] = _transform_trajectory(bv, M)
                    elif bk == "trajectory_radius":
                        b[bk] = None if bv is None else [x * s for x in bv]
                    else:
                        b[bk] = bv
                q[k] = b
            else:
                raise HarnessError("%s: unknown patch key %r (cannot transform it)" % (where, k))
        patches.append(q)
    out["patches"] = patches
    out["accuracy_harness"] = {"note": note, "similarity": M.matrix34().tolist(), "scale": s}
    return out


def transform_prediction(res, M):
    """A result.json moved into the frame x -> M(x) (self-test only)."""
    out = copy.deepcopy(res)
    s = M.s
    for p in out.get("patches", []):
        prm = p.get("params")
        if isinstance(prm, dict) and prm:
            p["params"] = _transform_params(prm, M, "prediction patch %s" % p.get("id"))
        if "area" in p and isinstance(p["area"], (int, float)):
            p["area"] = p["area"] * s * s
        if "rms_error" in p and isinstance(p["rms_error"], (int, float)):
            p["rms_error"] = p["rms_error"] * s
        b = p.get("blend")
        if isinstance(b, dict):
            if isinstance(b.get("radius"), (int, float)):
                b["radius"] = b["radius"] * s
            if isinstance(b.get("radius_profile"), list):
                b["radius_profile"] = [[t, r * s] for t, r in b["radius_profile"]]
            if "trajectory" in b:
                b["trajectory"] = _transform_trajectory(b["trajectory"], M)
    return out


def write_transformed_gt(gt_ply, out_dir, M, note):
    """Writes OUT_DIR/NAME.ply (float32, with the patch ids) and NAME.json."""
    name = os.path.basename(gt_ply)[:-4]
    mesh = ev.read_ply(gt_ply)
    with open(ev.gt_json_path(gt_ply)) as fh:
        meta = json.load(fh)
    V = M.points(mesh["vertices"])
    os.makedirs(out_dir, exist_ok=True)
    ply = os.path.join(out_dir, name + ".ply")
    ev.write_ply(ply, V, mesh["faces"], face_patch=mesh["face_props"]["patch"])
    with open(os.path.join(out_dir, name + ".json"), "w") as fh:
        json.dump(ev.sanitize(transform_gt_json(meta, M, note)), fh)
    return ply


# --------------------------------------------------------------------------
# metrics beyond the evaluator's
# --------------------------------------------------------------------------
def pred_blend_area_frac(mesh_ply, pred_dir):
    """Area fraction of the faces the prediction labels `blend` (triangle
    areas of MESH_PLY; face_patch + patch classes from result.json)."""
    mesh = ev.read_ply(mesh_ply)
    with open(os.path.join(pred_dir, "result.json")) as fh:
        res = json.load(fh)
    fp = np.asarray(res["face_patch"], np.int64)
    if len(fp) != len(mesh["faces"]):
        raise HarnessError("%s: face_patch has %d entries for %d faces" % (pred_dir, len(fp), len(mesh["faces"])))
    blend_ids = [int(p["id"]) for p in res.get("patches", [])
                 if isinstance(p, dict) and str(p.get("class", "")).lower() == "blend"]
    A = ev.face_areas(mesh["vertices"], mesh["faces"])
    tot = float(A.sum())
    if tot <= 0:
        return None
    return float(A[np.isin(fp, np.asarray(blend_ids, np.int64))].sum() / tot)


def blend_fit_metrics(mesh_ply, pred_dir, min_faces=200):
    """Blend-fitting metrics beyond the evaluator's, from the GT per-face
    patch ids and the prediction's face_patch:
      missed_large_blends: GT blends of more than `min_faces` faces of which
        less than half the area is predicted as blend (issue 4: no missed
        blend of more than 200 faces);
      profile_end_err: for GT blends with a radius_end (variable radius),
        the largest relative error of the predicted radius_profile's two ends
        against the GT radius and radius_end (either direction), on the
        predicted blend patch that covers most of the GT blend; None when the
        mesh has no variable blend, 1.0 when the prediction has no profile."""
    mesh = ev.read_ply(mesh_ply)
    with open(ev.gt_json_path(mesh_ply)) as fh:
        meta = json.load(fh)
    with open(os.path.join(pred_dir, "result.json")) as fh:
        res = json.load(fh)
    gp = np.asarray(mesh["face_props"]["patch"], np.int64)
    fp = np.asarray(res["face_patch"], np.int64)
    A = ev.face_areas(mesh["vertices"], mesh["faces"])
    pred = {int(p["id"]): p for p in res.get("patches", []) if isinstance(p, dict)}
    pred_blend = np.asarray([str(pred.get(int(i), {}).get("class", "")).lower() == "blend" for i in fp])
    missed, end_err = 0, None
    for g in meta.get("patches", []):
        if g.get("class") != "blend":
            continue
        mask = gp == int(g["id"])
        if int(mask.sum()) > min_faces and A[mask & pred_blend].sum() < 0.5 * A[mask].sum():
            missed += 1
        b = g.get("blend") or {}
        if b.get("radius_end") is None:
            continue
        ids, counts = np.unique(fp[mask & pred_blend], return_counts=True)
        err = 1.0
        if len(ids):
            prof = (pred[int(ids[np.argmax(counts)])].get("blend") or {}).get("radius_profile") or []
            if len(prof) >= 2:
                prof = sorted(prof)
                r0, r1 = float(b["radius"]), float(b["radius_end"])
                a, z = float(prof[0][1]), float(prof[-1][1])
                err = min(max(abs(a - r0) / r0, abs(z - r1) / r1),
                          max(abs(a - r1) / r1, abs(z - r0) / r0))
        end_err = err if end_err is None else max(end_err, err)
    return missed, end_err


def gt_has_blends(gt_ply):
    with open(ev.gt_json_path(gt_ply)) as fh:
        meta = json.load(fh)
    return any(p.get("class") == "blend" for p in meta.get("patches", []))


# --------------------------------------------------------------------------
# the server
# --------------------------------------------------------------------------
def _pdeathsig():
    """preexec_fn: the server gets SIGTERM if the harness dies (e.g. SIGKILL
    by a ctest timeout), so it is never left running."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:
        pass


class Server:
    def __init__(self, binary, log_path):
        self.binary = binary
        self.log_path = log_path
        self.proc = None
        self.address = None
        self._log = None
        self._drain = None

    def start(self):
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen([self.binary, "--listen", "127.0.0.1:0"],
                                     stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL,
                                     preexec_fn=_pdeathsig)
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        buf = b""
        fd = self.proc.stdout.fileno()
        while True:
            m = re.search(rb"blendseg-server listening on (\S+)", buf)
            if m:
                self.address = m.group(1).decode()
                break
            left = deadline - time.monotonic()
            if left <= 0:
                raise HarnessError("blendseg-server printed no 'listening on' line within %d s"
                                   % SERVER_START_TIMEOUT_S)
            r, _, _ = select.select([fd], [], [], left)
            if not r:
                continue
            chunk = os.read(fd, 4096)
            if not chunk:
                rc = self.proc.wait(timeout=10)
                raise HarnessError("blendseg-server exited (status %s) before listening; see %s"
                                   % (rc, self.log_path))
            buf += chunk
            self._log.write(chunk.decode("utf-8", "replace"))
            self._log.flush()

        def drain():
            for line in iter(self.proc.stdout.readline, b""):
                self._log.write(line.decode("utf-8", "replace"))
                self._log.flush()

        self._drain = threading.Thread(target=drain, daemon=True)
        self._drain.start()
        return self.address

    def last_log_line(self):
        try:
            with open(self.log_path, errors="replace") as fh:
                lines = [ln.strip() for ln in fh.read().splitlines() if ln.strip()]
            sig = [ln for ln in lines if "received SIG" in ln]
            return (sig or lines or [""])[-1]
        except OSError:
            return ""

    def check_alive(self):
        if self.proc is not None and self.proc.poll() is not None:
            raise HarnessError("blendseg-server exited during the run (status %s; log: %s) - %s"
                               % (self.proc.returncode, self.last_log_line(), self.log_path))

    def stop(self):
        """SIGTERM, then wait; returns an error string or None."""
        if self.proc is None:
            return None
        err = None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                rc = self.proc.wait(timeout=SERVER_STOP_TIMEOUT_S)
                if rc != 0:
                    err = "blendseg-server exited with status %d after SIGTERM" % rc
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
                err = "blendseg-server did not stop within %d s of SIGTERM (killed)" % SERVER_STOP_TIMEOUT_S
        else:
            err = "blendseg-server had already exited (status %s)" % self.proc.returncode
        if self._drain is not None:
            self._drain.join(timeout=5)
        if self._log is not None:
            self._log.close()
        self.proc = None
        return err


# --------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------
def fmt(v, f):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return ev._fmt(v, f) if hasattr(ev, "_fmt") else str(v)


def md_table(rows, title, extra_cols=()):
    """The evaluator's summary table (its COLUMNS), from rows already scored;
    extra_cols: (key, header, format) appended."""
    cols = list(ev.COLUMNS) + list(extra_cols)
    lines = ["## " + title, ""]
    hdr = ["mesh"] + [c[1] for c in cols] + ["status"]
    lines.append("| " + " | ".join(hdr) + " |")
    lines.append("|" + "|".join(["---"] * len(hdr)) + "|")
    for r in rows:
        ok = r.get("status") == "ok"
        cells = [r["name"]] + [fmt(r.get(k), f) if ok or k == "faces" else "-" for k, _, f in cols]
        cells.append(str(r.get("status")))
        lines.append("| " + " | ".join(cells) + " |")
    mean = mean_row(rows, cols)
    n_ok = sum(1 for r in rows if r.get("status") == "ok")
    cells = ["**mean (ok)**"] + [fmt(mean[k], "1" if f == "d" else f) for k, _, f in cols]
    cells.append("%d ok / %d not ok" % (n_ok, len(rows) - n_ok))
    lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n", mean


def mean_row(rows, cols):
    out = {}
    for k, _, _ in cols:
        vals = [r.get(k) for r in rows if r.get("status") == "ok" and isinstance(r.get(k), (int, float))
                and not isinstance(r.get(k), bool)]
        out[k] = float(np.mean(vals)) if vals else None
    return out


# --------------------------------------------------------------------------
# thresholds
# --------------------------------------------------------------------------
def verdict(value, target, floor, better):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "FAIL"
    if better == "higher":
        return "PASS" if value >= target else ("BELOW-TARGET" if value >= floor else "FAIL")
    return "PASS" if value <= target else ("BELOW-TARGET" if value <= floor else "FAIL")


def floor_for(check, mesh=None):
    f = check["floor"]
    if isinstance(f, dict):
        if mesh is not None and mesh in f:
            return f[mesh]
        if "*" in f:
            return f["*"]
        return check["target"]
    return f


def suggest_floor(value, target, better, policy, kind):
    """floor = measured value with the policy's margin, never stricter than
    the target (a metric that meets its target is held to the target)."""
    if value is None:
        return target
    if better == "higher":
        m = policy.get("score_margin", 0.02)
        f = math.floor((value - m) * 100.0) / 100.0
        return max(0.0, min(target, f))
    if kind == "fit_dist":
        f = value * policy.get("fit_dist_factor", 2.0)
        e = math.floor(math.log10(f)) if f > 0 else 0
        f = math.ceil(f / 10 ** (e - 1)) * 10 ** (e - 1) if f > 0 else 0.0
        return float("%.2g" % max(target, f))
    m = policy.get("frac_margin" if kind == "frac" else "invariance_margin", 0.01)
    f = math.ceil((value + m) * 1000.0) / 1000.0
    if kind == "frac":
        f = min(1.0, f)  # an area fraction: 1.0 = no constraint yet
    return max(target, f)


def validate_thresholds(th, gt_names):
    errs = []
    groups = th.get("groups", {})
    for g, names in groups.items():
        if g.startswith("_"):
            continue
        for n in names:
            if n not in gt_names:
                errs.append("group %s names %s, which is not a GT mesh" % (g, n))
    for c in th.get("checks", []):
        for k in ("id", "group", "stat", "metric", "better", "target", "floor"):
            if k not in c:
                errs.append("check %s lacks %r" % (c.get("id"), k))
        if c.get("group") not in groups:
            errs.append("check %s: unknown group %r" % (c.get("id"), c.get("group")))
        if c.get("stat") not in ("mean", "each"):
            errs.append("check %s: stat must be mean or each" % c.get("id"))
        if c.get("better") not in ("higher", "lower"):
            errs.append("check %s: better must be higher or lower" % c.get("id"))
        fl = c.get("floor")
        fls = list(fl.values()) if isinstance(fl, dict) else [fl]
        for v in fls:
            if not isinstance(v, (int, float)):
                errs.append("check %s: floor %r is not a number" % (c.get("id"), v))
            elif c.get("better") == "higher" and v > c.get("target", 0):
                errs.append("check %s: floor %g above target %g" % (c.get("id"), v, c["target"]))
            elif c.get("better") == "lower" and v < c.get("target", 0):
                errs.append("check %s: floor %g below target %g" % (c.get("id"), v, c["target"]))
    inv = th.get("invariance", {})
    for k in ("variants", "metrics", "target", "floor"):
        if k not in inv:
            errs.append("invariance lacks %r" % k)
    return errs


def run_checks(th, base_rows, inv_diffs, complete_groups):
    """Returns (list of result dicts, any_fail)."""
    by_name = {r["name"]: r for r in base_rows}
    results = []
    for c in th["checks"]:
        names = [n for n in th["groups"][c["group"]] if n in by_name]
        if not names:
            results.append({"id": c["id"], "scope": c["group"] + " (no mesh run)", "target": c["target"],
                            "floor": None, "value": None, "verdict": "SKIPPED", "better": c["better"]})
            continue
        if c["stat"] == "mean":
            if c["group"] not in complete_groups:
                results.append({"id": c["id"], "scope": "mean %s (partial: %d of %d meshes, not checked)"
                                % (c["group"], len(names), len(th["groups"][c["group"]])),
                                "target": c["target"], "floor": None, "value": None, "verdict": "SKIPPED",
                                "better": c["better"]})
                continue
            # mean over the meshes where the metric is defined (fit_dist_mean
            # is undefined on a mesh with no fitted patch); any invalid
            # prediction makes the mean undefined, hence FAIL
            vals = [by_name[n].get(c["metric"]) for n in names]
            defined = [v for v in vals if v is not None]
            invalid = any(by_name[n].get("status") != "ok" for n in names)
            value = None if invalid or not defined else float(np.mean(defined))
            fl = floor_for(c)
            undef = "" if len(defined) == len(names) else ", %d undefined" % (len(names) - len(defined))
            results.append({"id": c["id"], "scope": "mean over %s (%d%s)" % (c["group"], len(names), undef),
                            "metric": c["metric"], "target": c["target"], "floor": fl, "value": value,
                            "better": c["better"], "verdict": verdict(value, c["target"], fl, c["better"])})
        else:
            for n in names:
                r = by_name[n]
                value = r.get(c["metric"]) if r.get("status") == "ok" else None
                fl = floor_for(c, n)
                results.append({"id": c["id"], "scope": n, "mesh": n, "metric": c["metric"],
                                "target": c["target"], "floor": fl, "value": value, "better": c["better"],
                                "verdict": verdict(value, c["target"], fl, c["better"])})
    inv = th["invariance"]
    for v, d in inv_diffs.items():
        value = d["max_diff"]
        results.append({"id": "invariance.%s" % v, "scope": "%s vs base, max |diff| of %s over %d meshes (worst: %s)"
                        % (v, "/".join(inv["metrics"]), d["n"], d["worst"]), "metric": "max_abs_diff",
                        "target": inv["target"], "floor": inv["floor"], "value": value, "better": "lower",
                        "verdict": verdict(value, inv["target"], inv["floor"], "lower")})
        # Noisy meshes have their own floor (see thresholds.json).
        nd = d.get("noisy")
        if nd is not None and nd["n"] > 0:
            fl = inv.get("floor_noisy", inv["floor"])
            results.append({"id": "invariance.%s.noisy" % v,
                            "scope": "%s vs base, noisy meshes, max |diff| over %d meshes (worst: %s)"
                            % (v, nd["n"], nd["worst"]), "metric": "max_abs_diff",
                            "target": inv["target"], "floor": fl, "value": nd["max_diff"],
                            "better": "lower", "verdict": verdict(nd["max_diff"], inv["target"], fl, "lower")})
    return results, any(r["verdict"] == "FAIL" for r in results)


def print_checks(results):
    log("## Checks (thresholds.json)")
    log("")
    log("| check | scope | target | floor | value | verdict |")
    log("|---|---|---|---|---|---|")

    def f(x):
        if x is None:
            return "-"
        if isinstance(x, float) and (abs(x) < 1e-2 and x != 0):
            return "%.2e" % x
        return "%.4f" % x if isinstance(x, float) else str(x)

    for r in results:
        log("| %s | %s | %s | %s | %s | %s |" % (r["id"], r["scope"], f(r["target"]), f(r["floor"]),
                                                f(r["value"]), r["verdict"]))
    counts = {}
    for r in results:
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    log("")
    log("checks: " + ", ".join("%d %s" % (n, k) for k, n in sorted(counts.items())))


def suggested_thresholds(th, base_rows, inv_diffs):
    by_name = {r["name"]: r for r in base_rows}
    out = copy.deepcopy(th)
    pol = th.get("floor_policy", {})
    for c in out["checks"]:
        kind = "fit_dist" if c["metric"].startswith("fit_dist") else (
            "frac" if c["metric"].endswith("_frac") else "score")
        names = [n for n in th["groups"][c["group"]] if n in by_name]
        if c["stat"] == "mean":
            vals = [by_name[n].get(c["metric"]) for n in names if by_name[n].get(c["metric"]) is not None]
            if vals:
                c["floor"] = suggest_floor(float(np.mean(vals)), c["target"], c["better"], pol, kind)
        else:
            fl = {}
            for n in names:
                fl[n] = suggest_floor(by_name[n].get(c["metric"]), c["target"], c["better"], pol, kind)
            c["floor"] = fl
    if inv_diffs:
        worst = max(d["max_diff"] for d in inv_diffs.values())
        out["invariance"]["floor"] = suggest_floor(worst, th["invariance"]["target"], "lower", pol, "invariance")
    return out


def dump_thresholds(th):
    """thresholds.json as a person edits it: one check per line, per-mesh
    floors one mesh per line."""
    d = json.dumps
    out = ["{"]
    keys = list(th.keys())
    for i, k in enumerate(keys):
        v = th[k]
        comma = "," if i + 1 < len(keys) else ""
        if k == "doc" and isinstance(v, list):
            out.append('  "doc": [')
            out += ["    %s%s" % (d(x), "," if j + 1 < len(v) else "") for j, x in enumerate(v)]
            out.append("  ]" + comma)
        elif k == "checks":
            out.append('  "checks": [')
            for j, c in enumerate(v):
                cc = {kk: vv for kk, vv in c.items() if kk != "floor"}
                head = d(cc)[:-1]
                fl = c.get("floor")
                tail = "," if j + 1 < len(v) else ""
                if isinstance(fl, dict):
                    out.append("    %s, \"floor\": {" % head)
                    items = list(fl.items())
                    out += ["      %s: %s%s" % (d(m), d(x), "," if q + 1 < len(items) else "")
                            for q, (m, x) in enumerate(items)]
                    out.append("    }}" + tail)
                else:
                    out.append("    %s, \"floor\": %s}%s" % (head, d(fl), tail))
            out.append("  ]" + comma)
        elif isinstance(v, dict):
            out.append("  %s: {" % d(k))
            items = list(v.items())
            out += ["    %s: %s%s" % (d(m), d(x), "," if q + 1 < len(items) else "") for q, (m, x) in enumerate(items)]
            out.append("  }" + comma)
        else:
            out.append("  %s: %s%s" % (d(k), d(v), comma))
    out.append("}")
    text = "\n".join(out) + "\n"
    json.loads(text)  # must stay valid JSON
    return text


# --------------------------------------------------------------------------
# the main run
# --------------------------------------------------------------------------
def list_gt(gt_dir, filt):
    names = []
    for f in sorted(os.listdir(gt_dir)):
        if f.endswith(".ply") and os.path.exists(os.path.join(gt_dir, f[:-4] + ".json")):
            n = f[:-4]
            if not filt or any(w in n for w in filt):
                names.append(n)
    return names


def selected_gt(gt_dir, filt, th):
    """The meshes a run scores: with --meshes, every GT mesh whose name has one
    of the words; without, thresholds.json's "meshes" (the set its floors were
    set on), so that new files in the GT folder do not silently change what
    ctest scores and how long it takes."""
    if filt:
        return list_gt(gt_dir, filt)
    available = set(list_gt(gt_dir, []))
    missing = [n for n in th.get("meshes", []) if n not in available]
    if missing:
        raise HarnessError("thresholds.json lists meshes the GT folder lacks: %s" % ", ".join(missing))
    return list(th.get("meshes", [])) or sorted(available)


def run_client(client, mesh, server, out_dir, timeout_s=CLIENT_TIMEOUT_S, extra_args=()):
    os.makedirs(out_dir, exist_ok=True)
    res = os.path.join(out_dir, "result.json")
    if os.path.exists(res):
        os.remove(res)
    t0 = time.monotonic()
    with open(os.path.join(out_dir, "client.log"), "w") as lf:
        try:
            p = subprocess.run([client, "segment", mesh, "--server", server, "--out", out_dir,
                                "--timeout", "%.0f" % timeout_s] + list(extra_args),
                               stdout=lf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                               timeout=timeout_s + 30)
            rc = p.returncode
        except subprocess.TimeoutExpired:
            rc = "timeout"
    wall = (time.monotonic() - t0) * 1000.0
    if rc != 0:
        with open(os.path.join(out_dir, "client.log")) as lf:
            tail = [ln.strip() for ln in lf.read().splitlines() if ln.strip()][-1:]
        return "client exit %s: %s" % (rc, tail[0] if tail else ""), wall
    return None, wall


def score(gt_ply, pred_dir, client_err):
    if client_err is not None:
        r = {"name": os.path.basename(gt_ply)[:-4], "status": "invalid: " + client_err}
        try:
            with open(ev.gt_json_path(gt_ply)) as fh:
                r["faces"] = int(json.load(fh)["faces"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
        return r
    r = ev.evaluate(gt_ply, pred_dir)
    r.pop("traceback", None)
    if r.get("status") == "ok":
        r["pred_blend_area_frac"] = pred_blend_area_frac(gt_ply, pred_dir)
        r["missed_large_blends"], r["profile_end_err"] = blend_fit_metrics(gt_ply, pred_dir)
    return r


def compare_variant(base_rows, rows, metrics, tol):
    """per mesh |diff| of the metrics; for a mesh without GT blends the
    blend_iou comparison uses the predicted blend area fraction (blend_iou is
    0 or undefined there)."""
    by_base = {r["name"]: r for r in base_rows}
    table = []
    worst, worst_name, n = 0.0, "-", 0
    for r in rows:
        b = by_base.get(r["name"])
        if b is None:
            continue
        n += 1
        entry = {"name": r["name"], "diffs": {}, "values": {}}
        for m in metrics:
            key = m
            if m == "blend_iou" and not b.get("gt_blend_area_frac"):
                key = "pred_blend_area_frac"
            bv, vv = b.get(key), r.get(key)
            if b.get("status") != "ok" or r.get("status") != "ok" or bv is None or vv is None:
                d = None if (bv is None and vv is None and b.get("status") == "ok"
                             and r.get("status") == "ok") else float("inf")
            else:
                d = abs(vv - bv)
            entry["diffs"][m] = d
            entry["values"][m] = (key, bv, vv)
            if d is not None and d > worst:
                worst, worst_name = d, r["name"]
        dd = [d for d in entry["diffs"].values() if d is not None]
        entry["same"] = all(d <= tol for d in dd)
        table.append(entry)
    return table, {"max_diff": worst, "worst": worst_name, "n": n}


def print_compare(variant, table, tol):
    log("## %s vs base (same = every |diff| <= %g)" % (variant, tol))
    log("")
    hdr = ["mesh"]
    for m in COMPARE_METRICS:
        hdr += [m + " base", m + " " + variant, "diff"]
    hdr.append("same")
    log("| " + " | ".join(hdr) + " |")
    log("|" + "|".join(["---"] * len(hdr)) + "|")
    for e in table:
        cells = [e["name"]]
        for m in COMPARE_METRICS:
            key, bv, vv = e["values"][m]
            tag = "" if key == m else "*"
            cells += [fmt(bv, "3") + tag, fmt(vv, "3") + tag,
                      "-" if e["diffs"][m] is None else ("inf" if e["diffs"][m] == float("inf")
                                                         else "%.4f" % e["diffs"][m])]
        cells.append("yes" if e["same"] else "NO")
        log("| " + " | ".join(cells) + " |")
    log("")
    log("(* = no GT blends: the predicted blend area fraction is compared instead of blend_iou)")
    log("")


def main_run(a):
    gt_dir = os.path.join(a.shared, "data", "gt")
    bindir = os.path.join(a.build, "bin")
    server_bin = os.path.join(bindir, "blendseg-server")
    client_bin = os.path.join(bindir, "blendseg")
    vsa_bin = os.path.join(bindir, "blendseg-vsa-baseline")
    for b in (server_bin, client_bin) + (() if a.no_vsa else (vsa_bin,)):
        if not os.access(b, os.X_OK):
            raise HarnessError("%s is missing (build the targets blendseg-server, blendseg and "
                               "blendseg-vsa-baseline)" % b)
    variants = [v.strip() for v in a.variants.split(",") if v.strip()]
    for v in variants:
        if v not in VARIANT_SCALE:
            raise HarnessError("unknown variant %r (known: %s)" % (v, ", ".join(DEFAULT_VARIANTS)))
    if "base" not in variants:
        variants.insert(0, "base")
    filt = [w.strip() for w in a.meshes.split(",") if w.strip()] if a.meshes else []
    with open(a.thresholds) as fh:
        th = json.load(fh)
    names = selected_gt(gt_dir, filt, th)
    if not names:
        raise HarnessError("no GT mesh matches --meshes %s" % a.meshes)
    errs = validate_thresholds(th, set(list_gt(gt_dir, [])))
    if errs:
        raise HarnessError("thresholds file %s: %s" % (a.thresholds, "; ".join(errs)))
    os.makedirs(a.out, exist_ok=True)
    log("accuracy: %d GT meshes, variants %s, seed %d" % (len(names), ",".join(variants), a.seed))
    log("  build %s\n  gt %s\n  out %s" % (a.build, gt_dir, a.out))
    t_start = time.monotonic()
    tmp_root = None if a.keep_gt else tempfile.mkdtemp(prefix="blendseg-acc-gt-")
    server = Server(server_bin, os.path.join(a.out, "server.log"))
    rows_by_variant = {}
    failures = []
    try:
        addr = server.start()
        log("server: %s (log %s)" % (addr, server.log_path))
        for v in variants:
            tv = time.monotonic()
            vgt = gt_dir if v == "base" else os.path.join(tmp_root or a.out, "gt_" + v)
            rows = []
            log("")
            log("[%s]" % v)
            for n in names:
                src = os.path.join(gt_dir, n + ".ply")
                left = a.budget_s - (time.monotonic() - t_start)
                if left <= 0:
                    r = {"name": n, "status": "invalid: not run, time budget of %.0f s spent" % a.budget_s}
                    rows.append(r)
                    failures.append("%s/%s: not run (time budget)" % (v, n))
                    log("  %-26s NOT RUN (time budget of %.0f s spent)" % (n, a.budget_s))
                    continue
                if v == "base":
                    gt_ply = src
                else:
                    with open(os.path.join(gt_dir, n + ".json")) as fh:
                        diag = float(json.load(fh)["bbox_diag"])
                    M = make_motion(a.seed, v, n, VARIANT_SCALE[v], diag)
                    log("  %s: %s" % (n, M.describe()))
                    gt_ply = write_transformed_gt(src, vgt, M, "%s seed %d" % (v, a.seed))
                pred = os.path.join(a.out, v, n)
                err, wall = run_client(client_bin, gt_ply, addr, pred,
                                       max(30.0, min(CLIENT_TIMEOUT_S, left + 30.0)))
                server.check_alive()
                r = score(gt_ply, pred, err)
                r["client_wall_ms"] = wall
                if v != "base":  # keep OUT small: the coloured mesh only for base
                    seg = os.path.join(pred, "segmentation.ply")
                    if os.path.exists(seg):
                        os.remove(seg)
                rows.append(r)
                if r.get("status") != "ok":
                    failures.append("%s/%s: %s" % (v, n, r.get("status")))
                log("  %-26s %-8s type_acc %s blend_iou %s mIoU %s  %.0f ms" % (
                    n, r.get("status") if r.get("status") == "ok" else "INVALID",
                    fmt(r.get("type_acc"), "3"), fmt(r.get("blend_iou"), "3"),
                    fmt(r.get("seg_miou_area"), "3"), wall))
            rows_by_variant[v] = rows
            md, _ = md_table(rows, "%s (%d meshes, %.1f s)" % (v, len(rows), time.monotonic() - tv),
                             extra_cols=[("pred_blend_area_frac", "pred_blend_frac", "3")])
            with open(os.path.join(a.out, v, "summary.md"), "w") as fh:
                fh.write(md)
            with open(os.path.join(a.out, v, "metrics.json"), "w") as fh:
                json.dump(ev.sanitize(rows), fh, indent=1)
            if v != "base" and tmp_root:
                shutil.rmtree(vgt, ignore_errors=True)
    finally:
        stop_err = server.stop()
        if tmp_root:
            shutil.rmtree(tmp_root, ignore_errors=True)
    if stop_err:
        failures.append(stop_err)
    t_service = time.monotonic() - t_start

    # VSA baseline on the base variant
    vsa_rows = []
    if not a.no_vsa:
        log("")
        log("[vsa baseline] %s (default proxy rule)" % vsa_bin)
        for n in names:
            src = os.path.join(gt_dir, n + ".ply")
            pred = os.path.join(a.out, "vsa", n)
            os.makedirs(pred, exist_ok=True)
            with open(os.path.join(pred, "vsa.log"), "w") as lf:
                try:
                    p = subprocess.run([vsa_bin, src, pred], stdout=lf, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, timeout=600)
                    rc = p.returncode
                except subprocess.TimeoutExpired:
                    rc = "timeout"
            r = score(src, pred, None if rc == 0 else "vsa exit %s" % rc)
            vsa_rows.append(r)
            if r.get("status") != "ok":
                failures.append("vsa/%s: %s" % (n, r.get("status")))
    t_total = time.monotonic() - t_start

    # ---------------- report
    extra = [("pred_blend_area_frac", "pred_blend_frac", "3")]
    log("")
    means = {}
    for v in variants:
        md, means[v] = md_table(rows_by_variant[v], "%s: blendseg service (%d meshes)" % (v, len(names)), extra)
        log(md)
    inv_diffs = {}
    tol = th["invariance"]["target"]
    for v in variants:
        if v == "base":
            continue
        noisy = set(th["groups"].get("noisy", []))
        clean_rows = [r for r in rows_by_variant[v] if r["name"] not in noisy]
        noisy_rows = [r for r in rows_by_variant[v] if r["name"] in noisy]
        table, inv_diffs[v] = compare_variant(rows_by_variant["base"], clean_rows,
                                              th["invariance"]["metrics"], tol)
        noisy_table, inv_diffs[v]["noisy"] = compare_variant(
            rows_by_variant["base"], noisy_rows, th["invariance"]["metrics"], tol)
        table = table + noisy_table
        print_compare(v, table, tol)
    if vsa_rows:
        md, vmean = md_table(vsa_rows, "VSA baseline (CGAL L2,1, planes only), base variant", extra)
        log(md)
        with open(os.path.join(a.out, "vsa", "summary.md"), "w") as fh:
            fh.write(md)
        log("## Service vs VSA baseline (base variant, mean rows)")
        log("")
        keys = [("type_acc", "3"), ("blend_iou", "3"), ("seg_miou_area", "3"), ("seg_miou_mean", "3"),
                ("n_pred_patches", "1"), ("fit_dist_mean", "e"), ("pred_blend_area_frac", "3"),
                ("time_ms", "0")]
        log("| method | " + " | ".join(k for k, _ in keys) + " |")
        log("|---|" + "|".join("---" for _ in keys) + "|")
        for label, m in (("blendseg service", means["base"]), ("VSA baseline", vmean)):
            log("| %s | %s |" % (label, " | ".join(fmt(m.get(k), f) for k, f in keys)))
        log("")
        log("## Time per mesh (ms): service = client wall time (encode + request); VSA = read + approximation")
        log("")
        log("| mesh | faces | service ms | VSA ms | VSA proxies | service mIoU | VSA mIoU |")
        log("|---|---|---|---|---|---|---|")
        for r, q in zip(rows_by_variant["base"], vsa_rows):
            log("| %s | %s | %s | %s | %s | %s | %s |" % (
                r["name"], r.get("faces"), fmt(r.get("time_ms"), "0"), fmt(q.get("time_ms"), "0"),
                q.get("n_pred_patches", "-"), fmt(r.get("seg_miou_area"), "3"), fmt(q.get("seg_miou_area"), "3")))
        log("")
        for r, q in zip(rows_by_variant["base"], vsa_rows):
            if r["name"] == "boss_plate_250k":
                log("VSA time on boss_plate_250k: %s ms (service: %s ms)" % (fmt(q.get("time_ms"), "0"),
                                                                            fmt(r.get("time_ms"), "0")))
        log("")

    complete = set(g for g, members in th["groups"].items()
                   if not g.startswith("_") and all(m in names for m in members))
    results, any_fail = run_checks(th, rows_by_variant["base"], inv_diffs, complete)
    print_checks(results)
    with open(os.path.join(a.out, "checks.json"), "w") as fh:
        json.dump(ev.sanitize({"checks": results, "failures": failures, "seed": a.seed,
                               "variants": variants, "meshes": names}), fh, indent=1)
    if a.suggest_floors:
        sug = suggested_thresholds(th, rows_by_variant["base"], inv_diffs)
        p = os.path.join(a.out, "suggested_thresholds.json")
        with open(p, "w") as fh:
            fh.write(dump_thresholds(sug))
        log("suggested floors written to %s" % p)
    log("")
    log("time: service variants %.1f s, total %.1f s" % (t_service, t_total))
    for f in failures:
        log("FAILURE: " + f)
    ok = not any_fail and not failures
    log("accuracy: %s" % ("PASS (every floor met)" if ok else "FAIL"))
    return 0 if ok else 1


# --------------------------------------------------------------------------
# self-test
# --------------------------------------------------------------------------
SELF_KEYS_EXACT = ("type_acc", "blend_iou", "blend_precision", "blend_recall", "seg_miou_area",
                   "seg_miou_mean", "n_pred_patches", "over_segmented", "under_segmented", "missed_blends",
                   "fit_skipped_area_frac")
SELF_KEYS_REL = ("fit_dist_mean", "fit_dist_p95", "fit_dist_max", "radius_rel_err_median",
                 "radius_rel_err_max", "traj_err_rel_median", "prim_radius_rel_err_median")
SELF_KEYS_ANGLE = ("prim_axis_angle_deg_median",)


def metric_mismatches(a, b):
    """differences between two evaluator results that a correct transform
    cannot explain (float32 vertex rounding only)."""
    out = []
    if a.get("status") != "ok" or b.get("status") != "ok":
        return ["status %s vs %s" % (a.get("status"), b.get("status"))]
    for k in SELF_KEYS_EXACT:
        x, y = a.get(k), b.get(k)
        if (x is None) != (y is None) or (x is not None and abs(x - y) > 1e-6):
            out.append("%s %r vs %r" % (k, x, y))
    for k in SELF_KEYS_REL:
        x, y = a.get(k), b.get(k)
        if (x is None) != (y is None):
            out.append("%s %r vs %r" % (k, x, y))
        elif x is not None and abs(x - y) > 1e-6 + 1e-3 * max(abs(x), abs(y)):
            out.append("%s %.6g vs %.6g" % (k, x, y))
    for k in SELF_KEYS_ANGLE:
        x, y = a.get(k), b.get(k)
        if (x is None) != (y is None) or (x is not None and abs(x - y) > 1e-3):
            out.append("%s %r vs %r" % (k, x, y))
    return out


def self_test(a):
    gt_dir = os.path.join(a.shared, "data", "gt")
    filt = [w.strip() for w in a.meshes.split(",") if w.strip()] if a.meshes else []
    with open(a.thresholds) as fh:
        names = selected_gt(gt_dir, filt, json.load(fh))
    if not names:
        raise HarnessError("no GT mesh matches --meshes %s" % a.meshes)
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="self-test-", dir=a.out)  # removed at the end
    fails = []
    n_checks = 0

    def check(cond, what):
        nonlocal n_checks
        n_checks += 1
        if not cond:
            fails.append(what)
            log("  FAIL " + what)

    try:
        # verdict logic and floors
        check(verdict(0.96, 0.95, 0.9, "higher") == "PASS", "verdict PASS")
        check(verdict(0.92, 0.95, 0.9, "higher") == "BELOW-TARGET", "verdict BELOW-TARGET")
        check(verdict(0.89, 0.95, 0.9, "higher") == "FAIL", "verdict FAIL")
        check(verdict(None, 0.95, 0.9, "higher") == "FAIL", "verdict FAIL on missing value")
        check(verdict(5e-5, 1e-4, 1e-3, "lower") == "PASS", "verdict lower PASS")
        check(verdict(5e-4, 1e-4, 1e-3, "lower") == "BELOW-TARGET", "verdict lower BELOW-TARGET")
        check(verdict(2e-3, 1e-4, 1e-3, "lower") == "FAIL", "verdict lower FAIL")
        pol = {"score_margin": 0.02, "fit_dist_factor": 2.0, "frac_margin": 0.01}
        check(suggest_floor(0.733, 0.95, "higher", pol, "score") == 0.71, "floor = value - margin")
        check(suggest_floor(0.99, 0.85, "higher", pol, "score") == 0.85, "floor capped at target")
        check(suggest_floor(3e-6, 1e-4, "lower", pol, "fit_dist") == 1e-4, "lower floor capped at target")
        check(suggest_floor(0.3, 0.01, "lower", pol, "frac") == 0.31, "frac floor = value + margin")
        # thresholds file
        with open(a.thresholds) as fh:
            th = json.load(fh)
        errs = validate_thresholds(th, set(list_gt(gt_dir, [])))
        check(not errs, "thresholds.json valid: %s" % "; ".join(errs))
        bad = copy.deepcopy(th)
        bad["checks"][0]["floor"] = bad["checks"][0]["target"] + 1 if bad["checks"][0]["better"] == "higher" \
            else bad["checks"][0]["target"] - 1
        check(bool(validate_thresholds(bad, set(list_gt(gt_dir, [])))), "a floor stricter than its target is refused")

        log("GT transform self-test: %d meshes x %d variants" % (len(names), 3))
        negative_done = False
        for n in names:
            src = os.path.join(gt_dir, n + ".ply")
            with open(os.path.join(gt_dir, n + ".json")) as fh:
                meta = json.load(fh)
            base_perfect = os.path.join(work, "base", n, "perfect")
            base_merged = os.path.join(work, "base", n, "merged")
            mt.make_prediction(src, base_perfect, "perfect")
            mt.make_prediction(src, base_merged, "merged")
            r_bp = ev.evaluate(src, base_perfect)
            r_bm = ev.evaluate(src, base_merged)
            check(r_bp.get("status") == "ok" and r_bp.get("type_acc") == 1.0 and r_bp.get("seg_miou_area") == 1.0,
                  "%s: perfect prediction scores 1 on the base GT" % n)
            frac = pred_blend_area_frac(src, base_perfect)
            check(abs(frac - (r_bp.get("gt_blend_area_frac") or 0.0)) < 1e-9,
                  "%s: pred_blend_area_frac of the perfect prediction (%.6f) = evaluator's gt_blend_area_frac (%s)"
                  % (n, frac, r_bp.get("gt_blend_area_frac")))
            with open(os.path.join(base_merged, "result.json")) as fh:
                merged_res = json.load(fh)
            for v in ("motion", "scale1e-3", "scale1e3"):
                M = make_motion(a.seed, v, n, VARIANT_SCALE[v], float(meta["bbox_diag"]))
                vdir = os.path.join(work, v)
                gt_ply = write_transformed_gt(src, vdir, M, "self-test")
                # (1) perfect from the transformed GT
                pp = os.path.join(work, v, n, "perfect")
                mt.make_prediction(gt_ply, pp, "perfect")
                mm = metric_mismatches(r_bp, ev.evaluate(gt_ply, pp))
                check(not mm, "%s/%s perfect: %s" % (n, v, "; ".join(mm)))
                # (2) the merged prediction moved into the frame
                pm = os.path.join(work, v, n, "merged")
                os.makedirs(pm, exist_ok=True)
                with open(os.path.join(pm, "result.json"), "w") as fh:
                    json.dump(transform_prediction(merged_res, M), fh)
                mm = metric_mismatches(r_bm, ev.evaluate(gt_ply, pm))
                check(not mm, "%s/%s merged: %s" % (n, v, "; ".join(mm)))
                # (3) broken transforms must be detected (once, on a mesh with
                # blend trajectories, planes and a scale)
                has_traj = any((p.get("blend") or {}).get("trajectory") for p in meta["patches"])
                if not negative_done and has_traj and v == "scale1e3":
                    negative_done = True
                    with open(ev.gt_json_path(gt_ply)) as fh:
                        good = json.load(fh)
                    breaks = {
                        "trajectories not moved": lambda g: [
                            p["blend"].__setitem__("trajectory", o["blend"]["trajectory"])
                            for p, o in zip(g["patches"], meta["patches"]) if o.get("blend")],
                        "normals not rotated": lambda g: [
                            p["params"].__setitem__("normal", o["params"]["normal"])
                            for p, o in zip(g["patches"], meta["patches"]) if "normal" in o.get("params", {})],
                        "bbox_diag not scaled": lambda g: g.__setitem__("bbox_diag", meta["bbox_diag"]),
                    }
                    for what, brk in breaks.items():
                        bdir = os.path.join(work, "broken", re.sub(r"\W+", "_", what))
                        os.makedirs(bdir, exist_ok=True)
                        bply = os.path.join(bdir, n + ".ply")
                        shutil.copyfile(gt_ply, bply)
                        g = copy.deepcopy(good)
                        brk(g)
                        with open(os.path.join(bdir, n + ".json"), "w") as fh:
                            json.dump(g, fh)
                        bp = os.path.join(bdir, "perfect")
                        mt.make_prediction(bply, bp, "perfect")
                        why = metric_mismatches(r_bp, ev.evaluate(bply, bp)) + \
                            metric_mismatches(r_bm, ev.evaluate(bply, pm))
                        check(bool(why), "%s/%s: a GT transform with %s goes unnoticed" % (n, v, what))
                        log("  negative control (%s, %s): %s" % (
                            n, what, ("detected: " + "; ".join(why[:2])) if why else "NOT detected"))
            log("  %-26s ok" % n if not any(f.startswith(n + ":") or f.startswith(n + "/") for f in fails)
                else "  %-26s FAILED" % n)
        if not negative_done and not filt:
            check(False, "no GT mesh with blend trajectories for the negative controls")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    log("")
    log("%d passed, %d failed" % (n_checks - len(fails), len(fails)))
    return 0 if not fails else 1


# --------------------------------------------------------------------------
def main(argv=None):
    global np, ev, mt
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", help="build folder with bin/blendseg-server, bin/blendseg, bin/blendseg-vsa-baseline")
    ap.add_argument("--shared", required=True, help="the shared folder (data/gt, tools/eval)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--variants", default=",".join(DEFAULT_VARIANTS))
    ap.add_argument("--meshes", default="", help="comma-separated words; keep GT names containing one")
    ap.add_argument("--thresholds", default=os.path.join(HERE, "thresholds.json"))
    ap.add_argument("--seed", type=int, default=20240611)
    ap.add_argument("--budget-s", type=float, default=600.0,
                    help="time for all segmentations; meshes past it are not run and the test fails "
                         "(default 600 s; ctest's TIMEOUT is 900 s)")
    ap.add_argument("--no-vsa", action="store_true", help="skip the VSA baseline")
    ap.add_argument("--suggest-floors", action="store_true", help="write OUT/suggested_thresholds.json")
    ap.add_argument("--keep-gt", action="store_true", help="keep the transformed GT in OUT/gt_VARIANT")
    ap.add_argument("--self-test", action="store_true", help="check the GT transform and the harness logic")
    a = ap.parse_args(argv)
    if not a.self_test and not a.build:
        ap.error("--build is required (except with --self-test)")

    gt_dir = os.path.join(a.shared, "data", "gt")
    eval_dir = os.path.join(a.shared, "tools", "eval")
    if not os.path.isdir(gt_dir) or not list_gt(gt_dir, []):
        log("SKIPPED: no ground truth at %s (NAME.ply + NAME.json); the accuracy test needs ../shared" % gt_dir)
        return SKIP
    if not os.path.exists(os.path.join(eval_dir, "evaluate.py")):
        log("SKIPPED: the evaluator %s/evaluate.py is absent" % eval_dir)
        return SKIP
    try:
        import numpy
    except ImportError:
        log("SKIPPED: numpy is not installed for %s (Debian: apt-get install python3-numpy)" % sys.executable)
        return SKIP
    np = numpy
    sys.path.insert(0, eval_dir)
    import evaluate
    ev = evaluate
    try:
        import make_testdata
        mt = make_testdata
    except ImportError:
        mt = None
        if a.self_test:
            log("SKIPPED: %s/make_testdata.py is absent" % eval_dir)
            return SKIP

    def on_signal(signum, frame):
        raise Interrupted("signal %d" % signum)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        return self_test(a) if a.self_test else main_run(a)
    except (HarnessError, Interrupted) as e:
        log("accuracy: FAIL: %s" % e)
        return 1


if __name__ == "__main__":
    sys.exit(main())
