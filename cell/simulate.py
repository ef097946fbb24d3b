"""``screwcell simulate``: the whole panel in one Drake simulation, with its records.

Outputs in the run folder:

* ``log.jsonl`` -- one line per finished hole, written, flushed and fsynced the moment the
  hole is done (the traceability record of a VDI/VDE 2862 category-A joint);
* ``curves/<hole>.csv`` -- each hole's angle-torque curve;
* ``report.json`` -- the summary, calibration figures and ``holes: [...]``;
* ``plots/`` -- curves against templates, Frechet distances per class, positioning error
  per iteration, and the plan map with each hole's result;
* ``playback.html`` -- a self-contained Meshcat recording (opens offline);
* ``run.json`` -- what was run (scenario), so ``--resume DIR`` can continue it.

Resume never redoes a finished hole: the log is the truth of what was done. A last log line
cut short by a kill is detected and dropped with a warning.
"""
from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from models.errors import InputError

LOG = "log.jsonl"
CHUNK_S = 0.5


# ---------------------------------------------------------------------------- files
def atomic_write(path: Path, text: str | bytes) -> None:
    """Write to a temporary file in the same folder and rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    mode = "wb" if isinstance(text, bytes) else "w"
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, mode) as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_log(path: Path, warn=print) -> list[dict]:
    """Records of a run log. A last line that does not parse (cut by a kill) is dropped with a
    warning; a bad line elsewhere is an error naming the line."""
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_bytes().split(b"\n")
    records = []
    for n, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            records.append(json.loads(raw))
        except ValueError:
            if all(not x.strip() for x in lines[n:]):
                warn(f"screwcell: warning: {path}: line {n}: incomplete last record (interrupted run) dropped")
                _truncate_to(path, sum(len(x) + 1 for x in lines[:n - 1]))
                break
            raise InputError(str(path), f"line {n}", "corrupt log record") from None
    return records


def _truncate_to(path: Path, size: int) -> None:
    with open(path, "r+b") as f:
        f.truncate(size)
        f.flush()
        os.fsync(f.fileno())


class RunLog:
    """Append-only JSON-lines log, durable line by line."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._f = open(self.path, "a", encoding="utf-8")

    def append(self, record: dict) -> None:
        self._f.write(json.dumps(record, default=_json_default) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self):
        self._f.close()


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)


def write_curve_csv(path: Path, curve) -> None:
    rows = ["angle_deg,torque_Nm,step"]
    step = curve.step if curve.step is not None else np.full(len(curve.angle_deg), -1)
    rows += [f"{a:.4f},{t:.5f},{int(s)}" for a, t, s in zip(curve.angle_deg, curve.torque_Nm, step)]
    atomic_write(path, "\n".join(rows) + "\n")


# ---------------------------------------------------------------------------- progress
class Progress:
    """holes done / total with an ETA, on one terminal line (plain lines when not a tty)."""

    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.done = total, 0
        self.t0 = time.perf_counter()
        self.stream = stream
        self.tty = stream.isatty()
        self.phase = "starting"

    def update(self, done=None, phase=None, sim_t=None):
        if done is not None:
            self.done = done
        if phase:
            self.phase = phase
        el = time.perf_counter() - self.t0
        eta = (el / self.done * (self.total - self.done)) if self.done else float("nan")
        w = 30
        k = int(w * self.done / max(self.total, 1))
        bar = "#" * k + "-" * (w - k)
        sim = f" sim {sim_t:6.1f}s" if sim_t is not None else ""
        eta_s = f"ETA {eta:5.0f}s" if math.isfinite(eta) else "ETA   --"
        line = f"[{bar}] {self.done}/{self.total} holes  {el:5.0f}s  {eta_s}{sim}  {self.phase}"
        if self.tty:
            self.stream.write("\r" + line[:120].ljust(120))
        elif done is not None or phase:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        if self.tty:
            self.stream.write("\n")


# ---------------------------------------------------------------------------- the run
def run_simulation(scenario_spec: str, out_dir, resume: bool = False, progress: bool = True,
                   playback: bool = True, plots: bool = True, max_holes: int | None = None, stream=sys.stderr) -> dict:
    from .scenario import load_scenario

    out = Path(out_dir)
    if resume:
        run_json = out / "run.json"
        if not run_json.exists():
            raise InputError(str(out), "run.json", "not a screwcell run folder (nothing to resume)")
        meta = json.loads(run_json.read_text())
        scenario_spec = meta["scenario"]
        max_holes = meta.get("max_holes")
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(scenario_spec)
    from models.panel import load_panel
    from .scenario import panel_path
    from .station import sample_truth

    sample_truth(scenario, load_panel(panel_path(scenario)))   # bad panels and faults fail here, before any work
    if max_holes:
        scenario.max_holes = int(max_holes)
    prior = read_log(out / LOG, warn=lambda m: print(m, file=stream)) if resume else []
    if not resume:
        for stale in (out / LOG, out / "report.json"):
            if stale.exists():
                stale.unlink()
        atomic_write(out / "run.json", json.dumps({"scenario": str(scenario_spec), "max_holes": max_holes,
                                                  "started": time.strftime("%Y-%m-%dT%H:%M:%S")}, indent=2))
    done_ids = {r["hole_id"] for r in prior if r.get("type") == "hole"}
    saved_cal = _load_calibration(out) if resume else None
    return _run(scenario, scenario_spec, out, prior, done_ids, saved_cal, progress, playback, plots, stream)


def _load_calibration(out: Path):
    p = out / "calibration.json"
    if not p.exists():
        return None
    from perception.calibration import nine_point_affine

    data = json.loads(p.read_text())
    return nine_point_affine(np.array(data["pixels"]), np.array(data["points"]))


def _run(scenario, spec, out, prior, done_ids, saved_cal, show_progress, playback, plots, stream):
    from pydrake.systems.analysis import Simulator

    from .diagram import MakeCellDiagram

    meshcat = None
    if playback:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))
    t_build = time.perf_counter()
    cell = MakeCellDiagram(scenario, meshcat=meshcat, skip_holes=done_ids, saved_calibration=saved_cal,
                           log=lambda m: print(f"screwcell: {m}", file=stream))
    truth = cell.truth
    panel = truth.panel
    n_total = min(len(panel.holes), scenario.max_holes or len(panel.holes))
    build_s = time.perf_counter() - t_build
    sim = Simulator(cell.diagram)
    ctx = sim.get_mutable_context()
    plant = cell.station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyContextFromRoot(ctx), plant.GetModelInstanceByName("arm"), cell.controller._q_start)
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        visualizer = next((s for s in cell.station.GetSystems() if isinstance(s, MeshcatVisualizer)), None)
        if visualizer is not None:
            visualizer.StartRecording(set_transforms_while_recording=False)
        _add_screw_objects(meshcat, truth)
    sim.Initialize()
    cctx = cell.controller.GetMyContextFromRoot(ctx)
    ev_port = cell.controller.GetOutputPort("controller.events")
    mode_port = cell.controller.GetOutputPort("controller.mode")
    log = RunLog(out / LOG)
    prog = Progress(n_total, stream) if show_progress else None
    holes_done = len(done_ids)
    if prog:
        prog.update(done=holes_done, phase="framing")
    events, seen = [], 0
    records = list(r for r in prior if r.get("type") == "hole")
    t_wall0 = time.perf_counter()
    last_hole_t = None
    last_hole_wall = time.perf_counter()
    error = None
    sim_limit = 240.0 + 60.0 * n_total
    try:
        while True:
            sim.AdvanceTo(ctx.get_time() + CHUNK_S)
            evs = ev_port.Eval(cctx)
            for e in evs[seen:]:
                events.append(e)
                if e["type"] == "calibration" and saved_cal is None:
                    _save_calibration(out, cell.program)
                if e["type"] == "plan":
                    last_hole_t = e.get("t_emit")
                    if prog:
                        prog.update(phase="screwing")
                if e["type"] == "hole":
                    rec = _hole_record(e, cell.scorer.records, out, last_hole_t, last_hole_wall)
                    last_hole_t, last_hole_wall = e.get("t_emit"), time.perf_counter()
                    log.append(rec)
                    records.append(rec)
                    holes_done += 1
                    if meshcat is not None and visualizer is not None:
                        _show_screw(meshcat, visualizer, truth, rec, e.get("t_emit", ctx.get_time()))
                    if prog:
                        prog.update(done=holes_done, sim_t=ctx.get_time())
            seen = len(evs)
            if prog:
                prog.update(sim_t=ctx.get_time())
            if mode_port.Eval(cctx) == "done":
                break
            if ctx.get_time() > sim_limit:
                error = f"simulation time limit {sim_limit:.0f} s reached in mode {mode_port.Eval(cctx)!r}"
                break
    except RuntimeError as e:   # the program gave up (e.g. no laser return): report it, keep the log
        error = str(e).splitlines()[-1] if str(e) else type(e).__name__
    finally:
        log.close()
        if prog:
            prog.close()
    wall = time.perf_counter() - t_wall0
    sim_t = ctx.get_time()
    report = build_report(scenario, spec, cell, events, records, sim_t, wall, build_s, error)
    atomic_write(out / "report.json", json.dumps(report, indent=2, default=_json_default))
    if plots:
        from .plots import write_plots

        write_plots(out, cell, report, records, events)
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        # look at the plate from the front-left, above: the whole cell, the holes still visible
        c = truth.X_WF_true @ (np.array([panel.width_mm / 2, panel.height_mm / 2, 0.0]) * 1e-3)
        meshcat.SetCameraPose(c + np.array([-0.52, -0.64, 0.69]), c + np.array([0.08, 0.0, 0.11]))
        atomic_write(out / "playback.html", meshcat.StaticHtml())
    print_summary(report, stream=sys.stdout)
    return report


def _save_calibration(out, program):
    """The nine-point data (pixels and camera positions in {F}), so a resumed run refits the
    same affine instead of calibrating again."""
    k = program.k
    if k.affine is None or not k.cal_pixels:
        return
    data = {"pixels": k.cal_pixels, "points": k.cal_points, "matrix": np.asarray(k.affine.matrix).tolist()}
    atomic_write(out / "calibration.json", json.dumps(data, indent=2))


def _hole_record(e, scorer_records, out, t_prev, wall_prev) -> dict:
    hid = e["id"]
    truth = [r for r in scorer_records if r.get("hole") == hid]
    photos = [r for r in truth if r["tag"] == "precise_photo"]
    tight = [r for r in truth if r["tag"] == "tighten"]
    iters = []
    for k, it in enumerate(e.get("iterations", [])):
        true_mm = photos[k]["true_mm"] if k < len(photos) else None
        iters.append({"measured_mm": it["measured_mm"], "true_mm": true_mm})
    curve_file = None
    curve = e.get("curve")
    if curve is not None:
        curve_file = f"curves/{hid}.csv"
        write_curve_csv(out / curve_file, curve)
    screwed = tight[-1]["screwed_hole_id"] if tight else None
    final = tight[-1]["bit_error_mm"] if tight else None
    cam = iters[-1]["true_mm"] if iters else None
    t_end = e.get("t_emit")
    return {
        "type": "hole", "hole_id": hid, "id": hid, "size": e["size"], "photo": e["photo"],
        "result": e["result"], "reason": e.get("reason", ""),
        "iterations": iters, "precise_iterations": e.get("precise_iterations", 0),
        "final_measured_mm": e.get("final_measured_mm"), "camera_error_mm": cam,
        "final_error_mm": final, "final_error_xy_mm": tight[-1].get("bit_error_xy_mm") if tight else None,
        "screwed_hole_id": screwed, "wrong_hole": bool(screwed is not None and screwed != hid),
        "curve_file": curve_file,
        "verdict": {"label": e.get("verdict"), "distances": e.get("distances", {})},
        "approx_error_mm": e.get("approx_error_mm"), "notes": list(e.get("notes", [])),
        "timings": {"t_end_s": t_end, "cycle_s": (t_end - t_prev) if (t_end is not None and t_prev is not None) else None,
                    "wall_s": time.perf_counter() - wall_prev},
        "logged_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }


def _add_screw_objects(meshcat, truth):
    from pydrake.geometry import Cylinder, Rgba

    for h in truth.panel.holes:
        p = truth.hole_xyz_W[h.id]
        base = f"/results/{h.id}"
        meshcat.SetObject(f"{base}/screw", Cylinder(0.5e-3 * h.countersink_mm, 0.004), Rgba(0.85, 0.7, 0.25, 1.0))
        meshcat.SetObject(f"{base}/failed", Cylinder(0.9e-3 * h.countersink_mm, 0.003), Rgba(0.9, 0.1, 0.1, 1.0))
        from pydrake.math import RigidTransform

        up = truth.X_WF_true.rotation().col(2)
        meshcat.SetTransform(f"{base}/screw", RigidTransform(truth.X_WF_true.rotation(), p + up * 0.002))
        meshcat.SetTransform(f"{base}/failed", RigidTransform(truth.X_WF_true.rotation(), p + up * 0.0015))
        meshcat.SetProperty(f"{base}/screw", "visible", False)
        meshcat.SetProperty(f"{base}/failed", "visible", False)


def _show_screw(meshcat, visualizer, truth, rec, t):
    """Screws appear in their holes as they are tightened; failed holes get a red mark."""
    anim = visualizer.get_mutable_recording()
    frame = anim.frame(t)
    hid = rec["screwed_hole_id"] if rec["result"] == "ok" and rec.get("screwed_hole_id") else rec["hole_id"]
    path = f"/results/{hid}/" + ("screw" if rec["result"] == "ok" else "failed")
    anim.SetProperty(0, path, "visible", False)
    anim.SetProperty(frame, path, "visible", True)


# ---------------------------------------------------------------------------- report
def _stats(values):
    v = np.array([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return {"n": 0}
    return {"n": int(len(v)), "mean": float(v.mean()), "rms": float(np.sqrt((v ** 2).mean())), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


def calibration_figures(cell, events) -> dict:
    """The calibration results against the truth (simulation only)."""
    truth = cell.truth
    k = cell.program.k
    fig = {}
    if k.X_WF is not None:
        dX = truth.X_WF_true.inverse() @ k.X_WF
        hole_err = [np.linalg.norm((k.X_WF @ (np.array([h.x_mm, h.y_mm, 0]) * 1e-3)) - truth.hole_xyz_W[h.id]) * 1e3 for h in truth.panel.holes]
        fig["frame_error"] = {"origin_mm": float(np.linalg.norm(dX.translation()) * 1e3),
                              "angle_deg": float(math.degrees(dX.rotation().ToAngleAxis().angle())),
                              "hole_position_error_max_mm": float(max(hole_err)) if hole_err else None}
    if k.affine is not None:
        A = np.asarray(k.affine.matrix, float)[:, :2]
        fig["affine"] = {"rms_mm": float(k.affine.rms_mm), "max_mm": float(k.affine.max_mm), "outliers": list(k.affine.outliers)}
        A_true = true_affine(cell)
        if A_true is not None:
            s_est, s_true = math.sqrt(abs(np.linalg.det(A))), math.sqrt(abs(np.linalg.det(A_true)))
            Rrel = A @ np.linalg.inv(A_true)
            fig["affine"].update({"scale_mm_per_px": s_est, "true_scale_mm_per_px": s_true,
                                  "scale_error_pct": 100.0 * (s_est / s_true - 1.0),
                                  "rotation_error_deg": float(math.degrees(math.atan2(Rrel[1, 0] - Rrel[0, 1], Rrel[0, 0] + Rrel[1, 1])))})
    fig["offset"] = {"correction_mm": np.asarray(k.offset_mm).tolist(), "correction_flipped_mm": np.asarray(k.offset_flipped_mm).tolist(),
                     "check_residual_mm": k.offset_check_mm}
    return fig


def true_affine(cell):
    """The affine a perfect nine-point calibration would give: camera move per pixel, from the
    true camera pose at the calibration's centre pose (over the marker) and its intrinsics."""
    from .station import camera_intrinsics

    truth = cell.truth
    from models.robot import add_arm_and_tool
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    add_arm_and_tool(plant, truth.dh_true, tool_errors_m=truth.tool_errors_m)
    plant.Finalize()
    c = plant.CreateDefaultContext()
    q = cell.program.k.cal_q_centre
    if q is None:
        return None
    plant.SetPositions(c, plant.GetModelInstanceByName("arm"), q)
    X_FC = truth.X_WF_true.inverse() @ plant.CalcRelativeTransform(c, plant.world_frame(), plant.GetFrameByName("camera_optical"))
    intr = camera_intrinsics(cell.program.sc)
    Z = X_FC.translation()[2]
    R = X_FC.rotation().matrix()
    # a feature fixed on the plate moves in the image opposite to the camera: camera move per
    # pixel = -(Z / f) * (image axes in {F}); pixel order (row, col) = (Y_C, X_C)
    s_r, s_c = abs(Z) * 1e3 / intr.focal_y(), abs(Z) * 1e3 / intr.focal_x()   # mm per px
    return -np.column_stack([R[:2, 1] * s_r, R[:2, 0] * s_c])


def build_report(scenario, spec, cell, events, records, sim_t, wall, build_s, error) -> dict:
    panel = cell.truth.panel
    by = lambda t: [e for e in events if e.get("type") == t]
    per_size = {}
    for r in records:
        d = per_size.setdefault(r["size"], {"ok": 0, "failed": 0, "why": {}})
        if r["result"] == "ok":
            d["ok"] += 1
        else:
            d["failed"] += 1
            why = r.get("reason", "").split(":")[0] or "failed"
            d["why"][why] = d["why"].get(why, 0) + 1
    holes = [{k: r.get(k) for k in ("id", "size", "result", "final_error_mm", "precise_iterations", "screwed_hole_id",
                                      "camera_error_mm", "final_measured_mm", "reason", "photo", "curve_file")}
             | {"verdict": (r.get("verdict") or {}).get("label")} for r in records]
    plan = by("plan")[-1] if by("plan") else {}
    hole_times = [r["timings"]["cycle_s"] for r in records if r.get("timings", {}).get("cycle_s")]
    screwed = [r for r in records if r.get("screwed_hole_id")]
    report = {
        "scenario": str(spec), "panel": panel.name, "n_holes": len(panel.holes),
        "summary": {
            "holes_done": len(records), "ok": sum(r["result"] == "ok" for r in records),
            "failed": sum(r["result"] != "ok" for r in records),
            "wrong_hole": sum(bool(r.get("wrong_hole")) for r in records),
            "per_size": per_size,
            "sim_time_s": sim_t, "wall_time_s": wall, "build_time_s": build_s,
            "real_time_factor": sim_t / wall if wall > 0 else None,
            "cycle_time_s": sim_t, "mean_hole_cycle_s": float(np.mean(hole_times)) if hole_times else None,
            "final_error_mm": _stats([r.get("final_error_mm") for r in screwed]),
            "camera_error_mm": _stats([r.get("camera_error_mm") for r in records]),
            "precise_iterations": _stats([r.get("precise_iterations") for r in records if r["result"] == "ok"]),
            "error": error,
        },
        "calibration": calibration_figures(cell, events),
        "framing": by("framing")[-1] if by("framing") else None,
        "plan": plan,
        "holes": holes,
    }
    return report


def print_summary(report, stream=sys.stdout):
    s = report["summary"]
    w = stream.write
    w(f"\nscrewcell simulate: {report['panel']} ({report['scenario']})\n")
    w(f"  {'size':<6}{'ok':>5}{'failed':>8}  why\n")
    for size in sorted(s["per_size"], key=lambda x: float(x[1:])):
        d = s["per_size"][size]
        why = ", ".join(f"{k} x{v}" for k, v in d["why"].items())
        w(f"  {size:<6}{d['ok']:>5}{d['failed']:>8}  {why}\n")
    w(f"  total {s['ok']} ok, {s['failed']} failed, {s['wrong_hole']} into a wrong hole, of {s['holes_done']} holes done\n")
    fe, ce, it = s["final_error_mm"], s["camera_error_mm"], s["precise_iterations"]
    if fe.get("n"):
        w(f"  screwdriver-axis error (true): mean {fe['mean']:.4f} mm, p95 {fe['p95']:.4f} mm, max {fe['max']:.4f} mm\n")
    if ce.get("n"):
        w(f"  camera centring error (true): mean {ce['mean']:.4f} mm, max {ce['max']:.4f} mm\n")
    if it.get("n"):
        w(f"  precise iterations: mean {it['mean']:.2f}, max {it['max']:.0f}\n")
    cal = report.get("calibration", {})
    if "frame_error" in cal:
        f = cal["frame_error"]
        w(f"  three-point frame error: {f['origin_mm']:.3f} mm / {f['angle_deg']:.4f} deg\n")
    if "affine" in cal and "scale_error_pct" in cal["affine"]:
        a = cal["affine"]
        w(f"  nine-point affine: rms {a['rms_mm']:.4f} mm, scale error {a['scale_error_pct']:+.3f} %, rotation error {a['rotation_error_deg']:+.4f} deg\n")
    w(f"  cycle time {s['sim_time_s']:.1f} s simulated in {s['wall_time_s']:.1f} s wall (real-time factor {s['real_time_factor']:.2f})\n")
    if s.get("error"):
        w(f"  stopped early: {s['error']}\n")
