"""The offset move's error budget (docs/cell.md, "beating the offset move"), from the true and
nominal arm models alone: how far the true screwdriver axis lands from where the true camera
axis looked, after the camera -> driver move, over the plate.

Two offset moves, both planned with the controller's nominal model:

* general IK: the driver axis put over the point by IK with the camera's orientation (all six
  joints move, the flange shifts by the 70 mm camera-driver spacing);
* J6 half turn: the planner's driver stop (``planning.ik.StopIk.driver``), joints 1-5 unchanged;
* J6 turned back: the alternating cell's other orientation (camera half-turned over the point,
  then the driver turned back over it), each orientation calibrated on its own.

For each, e(p) = true driver hit - true camera hit (plate plane, mm) at points p over the plate.
The offset calibration measures e once, at the coupon's press point, and subtracts it, so what
is left over the plate is r(p) = e(p) - e(coupon). The true arm, tool and plate are drawn by
``cell.station.sample_truth`` exactly as the simulation draws them (scenario seed).

    python bench/bench_offset_move.py [--quick] [--seeds 1 2 3] [--scenarios default dense40 dense_panel]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

from cell.scenario import load_scenario  # noqa: E402
from cell.station import coupon_layout_F, sample_truth  # noqa: E402
from models.arm import UR5E_DH, fk_flange  # noqa: E402
from models.end_effector import WORKING_DISTANCE, tool_frame_offsets  # noqa: E402
from planning.ik import R_F_DRIVER, R_F_TOOL, StopIk  # noqa: E402

MOVES = ("general IK", "J6 half turn", "J6 turned back")
GRID = (7, 4)          # 28 points per panel, over the plate inset by 10 %


def axis_hit_F(X_FW, dh, q, frame):
    """Where the tool frame's axis (its z) meets the plate plane z = 0, in {F} mm."""
    T = X_FW @ fk_flange(dh, q) @ frame
    o, d = T[:3, 3], T[:3, 2]
    return (o - o[2] / d[2] * d)[:2] * 1e3


def nominal_ik(q0, X_WF, p_F_m, frame, R_F, iters=30):
    """Nominal-model IK by Gauss-Newton: ``frame`` at p with axes R_F (in {F}), from q0."""
    R_goal = X_WF[:3, :3] @ R_F
    p_goal = X_WF[:3, :3] @ p_F_m + X_WF[:3, 3]

    def residual(q):
        T = fk_flange(UR5E_DH, q) @ frame
        R = R_goal @ T[:3, :3].T
        w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        return np.r_[p_goal - T[:3, 3], w]

    q = np.array(q0, float)
    for _ in range(iters):
        r = residual(q)
        if np.linalg.norm(r) < 1e-12:
            break
        J = np.empty((6, 6))
        for k in range(6):
            dq = np.zeros(6)
            dq[k] = 1e-7
            J[:, k] = -(residual(q + dq) - r) / 1e-7
        q = q + np.linalg.lstsq(J, r, rcond=1e-10)[0]
    assert np.linalg.norm(residual(q)) < 1e-9, "nominal IK did not converge"
    return q


def one_cell(scen_name: str, seed: int, grid) -> dict:
    scen = load_scenario(scen_name)
    scen.random_seed = seed
    truth = sample_truth(scen)
    p = truth.panel
    X_WF = truth.X_WF_true.GetAsMatrix4()          # framing taken as exact: only the offset move counts
    X_FW = np.linalg.inv(X_WF)
    solver = StopIk(X_WF=truth.X_WF_true, plate_size_m=(p.width_mm * 1e-3, p.height_mm * 1e-3, p.thickness_mm * 1e-3))
    nom, true = tool_frame_offsets(), tool_frame_offsets(truth.tool_errors_m)
    xs = np.linspace(0.1, 0.9, grid[0]) * p.width_mm
    ys = np.linspace(0.1, 0.9, grid[1]) * p.height_mm
    press = coupon_layout_F(p)["press"]
    pts = [tuple(press)] + [(x, y) for y in ys for x in xs]
    e = {name: [] for name in MOVES}
    nominal_err = 0.0
    j15 = 0.0
    absolute = []
    q = None
    for (x, y) in pts:
        pF = np.array([x, y, 0.0]) * 1e-3
        qc = solver.camera((x, y), q).q
        q = qc
        qd = solver.driver((x, y), qc).q
        # the alternating cell's other orientation: camera half-turned over p, then turned back
        qc_b = nominal_ik(qd, X_WF, pF + [0.0, 0.0, WORKING_DISTANCE], nom["camera_optical"], R_F_DRIVER)
        qd_b = qc_b.copy()
        qd_b[5] += np.pi if qd_b[5] < 0 else -np.pi     # the nominal self-check below confirms it is the driver stop
        pairs = {"general IK": (qc, nominal_ik(qc, X_WF, pF, nom["driver_axis"], R_F_TOOL)),
                 "J6 half turn": (qc, qd), "J6 turned back": (qc_b, qd_b)}
        for qq, f in ((qc, nom["camera_optical"]), (qd, nom["driver_axis"])):   # cell/sweep.py's definition
            absolute.append(1e3 * np.linalg.norm((fk_flange(UR5E_DH, qq) @ f - fk_flange(truth.dh_true, qq) @ f)[:3, 3]))
        for name in ("J6 half turn", "J6 turned back"):
            a, b = pairs[name]
            j15 = max(j15, float(np.max(np.abs(a[:5] - b[:5]))))
        for name, (a, b) in pairs.items():
            e[name].append(axis_hit_F(X_FW, truth.dh_true, b, true["driver_axis"])
                           - axis_hit_F(X_FW, truth.dh_true, a, true["camera_optical"]))
            nom_e = axis_hit_F(X_FW, UR5E_DH, b, nom["driver_axis"]) - axis_hit_F(X_FW, UR5E_DH, a, nom["camera_optical"])
            nominal_err = max(nominal_err, float(np.hypot(*nom_e)))
    out = {"scenario": scen_name, "panel": p.name, "seed": seed, "points": len(pts) - 1,
           "nominal_model_error_mm": nominal_err, "j6_move_joints_1_5_rad": j15,
           "arm_absolute_error_mm": float(np.mean(absolute))}
    for name, v in e.items():
        v = np.array(v)
        mag = np.hypot(*v[1:].T)
        resid = np.hypot(*(v[1:] - v[0]).T)        # after the offset calibration at the coupon
        out[name] = {"coupon_offset_mm": v[0].tolist(), "error_min_mm": float(mag.min()), "error_max_mm": float(mag.max()),
                     "residual_max_mm": float(resid.max()),
                     "spread_mm": float(max(np.hypot(*(a - b)) for a in v[1:] for b in v[1:]))}
    out["orientation_offset_difference_mm"] = float(np.hypot(*(np.array(e["J6 half turn"][0]) + e["J6 turned back"][0])))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed, the paper plate and dense40")
    ap.add_argument("--seeds", type=int, nargs="+", default=None)
    ap.add_argument("--scenarios", nargs="+", default=None)
    a = ap.parse_args(argv)
    seeds = a.seeds or ([1] if a.quick else [1, 2, 3])
    scens = a.scenarios or (["default", "dense40"] if a.quick else ["default", "dense40", "dense_panel"])
    print(checkout_line("planning"))
    print(load_line())
    print(f"offset move camera -> driver, true vs nominal arm ({GRID[0]} x {GRID[1]} = {GRID[0] * GRID[1]} points per "
          "panel; residual = after the offset calibration at the coupon's press point)")
    head = (f"{'scenario':<12} {'seed':>4} {'move':<13} {'|e| min mm':>10} {'|e| max mm':>10} {'residual max mm':>15} "
            f"{'spread mm':>9}")
    print(head)
    print("-" * len(head))
    rows = []
    for s in scens:
        for seed in seeds:
            r = one_cell(s, seed, GRID)
            rows.append(r)
            for name in MOVES:
                m = r[name]
                print(f"{s:<12} {seed:>4} {name:<13} {m['error_min_mm']:10.3f} {m['error_max_mm']:10.3f} "
                      f"{m['residual_max_mm']:15.4f} {m['spread_mm']:9.4f}")
            print(f"{'':<12} {'':>4} (arm absolute error {r['arm_absolute_error_mm']:.2f} mm, mean over the camera and "
                  f"driver stops; the two J6 orientations' coupon offsets differ by "
                  f"{r['orientation_offset_difference_mm']:.4f} mm beyond a sign change; nominal model self-check: "
                  f"{r['nominal_model_error_mm']:.1e} mm; J6 moves change joints 1-5 by {r['j6_move_joints_1_5_rad']:.1e} rad)")
    for name in MOVES:
        lo = min(r[name]["error_min_mm"] for r in rows)
        hi = max(r[name]["error_max_mm"] for r in rows)
        res = max(r[name]["residual_max_mm"] for r in rows)
        per = ", ".join(f"{s} {max(r[name]['residual_max_mm'] for r in rows if r['scenario'] == s):.3f}" for s in scens)
        print(f"{name}: |e| {lo:.2f}-{hi:.2f} mm; after calibration at the coupon the residual is up to {res:.4f} mm "
              f"({per})")
    (bench_out("offset_move") / "offset_move.json").write_text(json.dumps(rows, indent=2))
    ok = all(r["nominal_model_error_mm"] < 1e-4 and r["j6_move_joints_1_5_rad"] < 1e-9 for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
