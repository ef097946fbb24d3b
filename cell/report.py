"""The run's report: per-hole log records and the summary, from the scored events.

Everything here is computed from what the run recorded -- the controller's events with the
scorer's truth joined to them (``sim.scored_events``) -- and, for the calibration figures,
from the sampled true cell. No Python object of the running program is read.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .records import write_curve_csv
from .scenario import scenario_label


def hole_record(e, out, t_prev, wall_prev=None) -> dict:
    """The log record of one finished hole (a scored ``hole`` event); writes its curve CSV."""
    hid = e["id"]
    truth = e.get("truth") or {}
    true_iters = truth.get("iterations_true_mm", [])
    iters = [{"measured_mm": it["measured_mm"], "true_mm": true_iters[k] if k < len(true_iters) else None}
             for k, it in enumerate(e.get("iterations", []))]
    curve_file = None
    curve = e.get("curve")
    if curve is not None:
        curve_file = f"curves/{hid}.csv"
        write_curve_csv(out / curve_file, curve)
    screwed = truth.get("screwed_hole_id")
    t_end = e.get("t_emit")
    return {
        "type": "hole", "hole_id": hid, "id": hid, "size": e["size"], "photo": e["photo"],
        "result": e["result"], "reason": e.get("reason", ""),
        "iterations": iters, "precise_iterations": e.get("precise_iterations", 0),
        "final_measured_mm": e.get("final_measured_mm"),
        # with the verifying photo skipped (process fast) the last frame is the one before the
        # correction: no photo saw the final camera pose, the bit error below is the truth
        "camera_error_mm": iters[-1]["true_mm"] if iters and not e.get("verify_skipped") else None,
        "verify_skipped": bool(e.get("verify_skipped")), "predicted_error_mm": e.get("predicted_error_mm"),
        "final_error_mm": truth.get("bit_error_mm"), "final_error_xy_mm": truth.get("bit_error_xy_mm"),
        "screwed_hole_id": screwed, "wrong_hole": bool(screwed is not None and screwed != hid),
        "curve_file": curve_file,
        "verdict": {"label": e.get("verdict"), "distances": e.get("distances", {}),
                    "p_value": e.get("verdict_p_value"), "direction": e.get("verdict_direction"),
                    "reason": e.get("verdict_reason"), "nearest": e.get("verdict_nearest")},
        "approx_error_mm": e.get("approx_error_mm"), "notes": list(e.get("notes", [])),
        **({"attitude": e["attitude"]} if e.get("attitude") is not None else {}),   # servo.attitude: probe
        "plate_drift": truth.get("plate_drift"), "measured_drift": e.get("measured_drift"),
        "timings": {"t_end_s": t_end, "cycle_s": (t_end - t_prev) if (t_end is not None and t_prev is not None) else None,
                    "compute_s": e.get("compute_s"),
                    "wall_s": (time.perf_counter() - wall_prev) if wall_prev is not None else None},
        "logged_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }


WALL_KEYS = ("logged_at", "wall_s")    # the only fields of a log record that depend on the machine


def _stats(values):
    v = np.array([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return {"n": 0}
    return {"n": int(len(v)), "mean": float(v.mean()), "rms": float(np.sqrt((v ** 2).mean())), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


def _last(events, kind):
    found = [e for e in events if e.get("type") == kind]
    return found[-1] if found else None


def calibration_figures(truth, scenario, events) -> dict:
    """The calibration results (from the framing and calibration events) against the truth."""
    from pydrake.math import RigidTransform

    fig = {}
    fr = _last(events, "framing")
    if fr is not None and fr.get("X_WF") is not None:
        X = RigidTransform(np.array(fr["X_WF"]))
        dX = truth.X_WF_true.inverse() @ X
        hole_err = [np.linalg.norm((X @ (np.array([h.x_mm, h.y_mm, 0]) * 1e-3)) - truth.hole_xyz_W[h.id]) * 1e3 for h in truth.panel.holes]
        fig["frame_error"] = {"origin_mm": float(np.linalg.norm(dX.translation()) * 1e3),
                              "angle_deg": float(math.degrees(dX.rotation().ToAngleAxis().angle())),
                              "hole_position_error_max_mm": float(max(hole_err)) if hole_err else None}
    cal = _last(events, "calibration")
    if cal is None:
        return fig
    aff = cal["affine"]
    A = np.asarray(aff["matrix"], float)[:, :2]
    fig["affine"] = {"rms_mm": float(aff["rms_mm"]), "max_mm": float(aff["max_mm"]), "outliers": list(aff["outliers"])}
    q = cal.get("cal_q_centre")
    A_true = true_affine(truth, scenario, q) if q is not None else None
    if A_true is not None:
        s_est, s_true = math.sqrt(abs(np.linalg.det(A))), math.sqrt(abs(np.linalg.det(A_true)))
        Rrel = A @ np.linalg.inv(A_true)
        fig["affine"].update({"scale_mm_per_px": s_est, "true_scale_mm_per_px": s_true,
                              "scale_error_pct": 100.0 * (s_est / s_true - 1.0),
                              "rotation_error_deg": float(math.degrees(math.atan2(Rrel[1, 0] - Rrel[0, 1], Rrel[0, 0] + Rrel[1, 1])))})
    fig["offset"] = {"correction_mm": list(cal["offset_mm"]), "correction_flipped_mm": list(cal["offset_flipped_mm"]),
                     "check_residual_mm": cal["offset_check_mm"]}
    if _last(events, "offset_check") is not None:    # the offset's verification (cell.steps.offset)
        fig["offset"]["verification"] = {k: v for k, v in _last(events, "offset_check").items() if k != "type"}
    if _last(events, "offset_map") is not None:      # calibration.offset: map (cell.steps.offset)
        fig["offset_map"] = {k: v for k, v in _last(events, "offset_map").items() if k != "type"}
    if _last(events, "attitude_reference") is not None:   # servo.attitude: probe (cell.steps.attitude)
        fig["attitude_reference"] = {k: v for k, v in _last(events, "attitude_reference").items() if k != "type"}
    return fig


def true_affine(truth, scenario, q):
    """The affine a perfect nine-point calibration would give: camera move per pixel, from the
    true camera pose at the calibration's centre pose (over the marker) and its intrinsics."""
    from pydrake.multibody.plant import MultibodyPlant

    from models.robot import add_arm_and_tool

    from .station import camera_intrinsics

    plant = MultibodyPlant(0.0)
    add_arm_and_tool(plant, truth.dh_true, tool_errors_m=truth.tool_errors_m)
    plant.Finalize()
    c = plant.CreateDefaultContext()
    plant.SetPositions(c, plant.GetModelInstanceByName("arm"), np.asarray(q, float))
    X_FC = truth.X_WF_true.inverse() @ plant.CalcRelativeTransform(c, plant.world_frame(), plant.GetFrameByName("camera_optical"))
    intr = camera_intrinsics(scenario)
    Z = X_FC.translation()[2]
    R = X_FC.rotation().matrix()
    # a feature fixed on the plate moves in the image opposite to the camera: camera move per
    # pixel = -(Z / f) * (image axes in {F}); pixel order (row, col) = (Y_C, X_C)
    s_r, s_c = abs(Z) * 1e3 / intr.focal_y(), abs(Z) * 1e3 / intr.focal_x()   # mm per px
    return -np.column_stack([R[:2, 1] * s_r, R[:2, 0] * s_c])


def _plate_drift(scenario, records):
    from .board import drift_summary

    return drift_summary(scenario, records)


def cycle_time_figures(scenario, truth, events, sim_t) -> dict:
    """The cycle-time model's prediction of this run (``planning.cycle_time``, with the plan
    the controller made) beside the simulated timeline, per phase and kind."""
    from types import SimpleNamespace

    from .cycle_inputs import predict
    from .diagram import controller_config
    from .station import nominal_plate_pose

    tl = _last(events, "timeline")
    plan = _last(events, "plan")
    out = {}
    if tl is not None:
        sim = tl["phases"]
        out["simulated"] = {"total_s": sim_t, "phases": sim,
                            "phase_totals_s": {p: round(sum(k.values()), 4) for p, k in sim.items()}}
    if plan is None:
        return out
    try:
        from .program import CellProgram

        cfg = controller_config(scenario)
        X = nominal_plate_pose(scenario)
        prog = CellProgram(cfg, truth.panel, X)
        photos = [SimpleNamespace(center_mm=tuple(p["center_mm"]), hole_ids=list(p["holes"])) for p in plan["photos"]]
        p = SimpleNamespace(photos=photos, photo_order=plan["photo_order"], sequence=plan["sequence"], home_q=prog.home_q())
        anch = _last(events, "anchoring")      # a loose board: the order it ran
        pred = predict(scenario, cfg, truth.panel, p, X, n_holes=plan.get("holes_todo"),
                       loose_order=None if anch is None else anch.get("order"))
    except Exception as e:       # a report is written whatever the model says; the reason is kept
        out["predicted"] = {"error": f"{type(e).__name__}: {e}"}
        return out
    out["predicted"] = pred.to_json()
    out["error_pct"] = 100.0 * (pred.total_s / sim_t - 1.0) if sim_t else None
    if tl is not None:
        pt = pred.phase_totals()
        out["phase_error_s"] = {k: round(pt.get(k, 0.0) - v, 4) for k, v in out["simulated"]["phase_totals_s"].items()}
    return out


def build_report(scenario, spec, truth, events, records, sim_t, wall, build_s, error) -> dict:
    panel = truth.panel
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
    plan = _last(events, "plan") or {}
    done = _last(events, "done") or {}
    hole_times = [r["timings"]["cycle_s"] for r in records if r.get("timings", {}).get("cycle_s")]
    screwed = [r for r in records if r.get("screwed_hole_id")]
    return {
        "scenario": scenario_label(spec), "panel": panel.name, "n_holes": len(panel.holes),
        "summary": {
            "holes_done": len(records), "ok": sum(r["result"] == "ok" for r in records),
            "failed": sum(r["result"] != "ok" for r in records),
            "wrong_hole": sum(bool(r.get("wrong_hole")) for r in records),
            "per_size": per_size,
            "sim_time_s": sim_t, "wall_time_s": wall, "build_time_s": build_s,
            "real_time_factor": sim_t / wall if wall > 0 else None,
            "cycle_time_s": sim_t, "mean_hole_cycle_s": float(np.mean(hole_times)) if hole_times else None,
            "compute_time_s": done.get("compute_s"),
            "final_error_mm": _stats([r.get("final_error_mm") for r in screwed]),
            "camera_error_mm": _stats([r.get("camera_error_mm") for r in records]),
            "precise_iterations": _stats([r.get("precise_iterations") for r in records if r["result"] == "ok"]),
            "error": error,
            "plate_drift_mm": _plate_drift(scenario, records),
        },
        "calibration": calibration_figures(truth, scenario, events),
        "framing": _last(events, "framing"),
        "plan": plan,
        "anchoring": _last(events, "anchoring"), "drift_checks": _last(events, "drift_checks"),   # loose board only
        "cycle_time": cycle_time_figures(scenario, truth, events, sim_t),
        "holes": holes,
    }
