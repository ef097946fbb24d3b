"""The half-turn probe on the true kinematics (issue 15; docs/attitude.md, "The half-turn probe").

Before building ``servo.attitude: probe`` (``cell/steps/attitude.py``): on the cells' true
kinematics without rendering (``servo_truth.TrueCell``, the bit landing where its axis meets the
face), the laser read at rest at 0 deg, at the fewest stops between and at 180 deg of the offset
move's own half turn (``plan_tri``: three J6 angles in the half turn's way, either way round, whose
spots the drawing puts on the face), the coupon read the same way as if it had a face (the cell
gets the reference ledge for it), the driver's axis as the line measured by two presses lifted
+-2 mm (``servo_attitude.axis_study``'s), and where no three spots fit, the attitude from a
quadratic field through the holes probed in that orientation. Max / mean true bit error over all 30
holes in both orientations (60 stops), against the driver pixel alone:

``python tests/servo_halfturn.py tri CELL ...`` (CELL a population seed with a run in
``/work/pop9/sweep_population``, or tSEED for a tuning seed on its true frame).
"""
import glob
import sys

import numpy as np
from pydrake.math import RigidTransform

from cell.steps.base import flip_j6
from models.end_effector import WORKING_DISTANCE as WD
from servo_attitude import J6_RESIDUAL_MM, PLAN_MARGIN_MM, axis_hit, j6, line_ray, predicted_spot, probe_attitude
from servo_truth import TrueCell, _nominal_move, framing_estimate, on_face


def plan_tri(c, q, min_area=1500.0):
    best, area = None, min_area
    for sg in (1.0, -1.0):
        A = [sg * a for a in np.arange(0.0, 181.0, 15.0)
             if on_face(c, predicted_spot(c, j6(q, sg * a)), PLAN_MARGIN_MM + J6_RESIDUAL_MM * abs(np.sin(np.radians(a) / 2)))]
        P = {a: predicted_spot(c, j6(q, a)) for a in A}
        for i, a in enumerate(A):
            for j, b in enumerate(A[i + 1:], i + 1):
                for d in A[j + 1:]:
                    u, v = P[b] - P[a], P[d] - P[a]
                    ar = 0.5 * abs(u[0] * v[1] - u[1] * v[0])
                    stops = sum(1 for x in (a, b, d) if abs(x) not in (0.0, 180.0))
                    key = ar - 1e4 * stops
                    if ar >= min_area and (best is None or key > area):
                        best, area = (float(a), float(b), float(d)), key
    return best

def plan_half(c, q, sets):
    if sets == "tri":
        return plan_tri(c, q)
    for s in sets:
        if all(on_face(c, predicted_spot(c, j6(q, a)), PLAN_MARGIN_MM + J6_RESIDUAL_MM * abs(np.sin(np.radians(a) / 2))) for a in s):
            return s
    return None

def run(c, seed, sets):
    rng = np.random.default_rng([seed, 15])
    out = {"pixel": [], "half": [], "half_else_pixel": [], "coupon_plan": [], "half_else_field": []}
    for o in (1, -1):
        q_c = c.servo(c.coupon_press(), o)
        ray_c = c.ray_to(q_c, axis_hit(c, flip_j6(q_c)))
        sc = plan_half(c, q_c, sets) or (0.0, 90.0, 180.0)
        out["coupon_plan"].append(sc)
        a_cp, _ = probe_attitude(c, q_c, sc, rng)
        T0, X = c.kin.tool_pose_W("camera_optical", q_c), []
        for sg in (1.0, -1.0):
            T = T0.copy(); T[:3, 3] += T0[:3, 2] * sg * 0.002
            q2 = _nominal_move(c, q_c, T)
            r = c.ray_to(q2, axis_hit(c, flip_j6(q2)))
            X.append(r * ((a_cp[2] * WD - sg * 0.002) / (1.0 - a_cp[:2] @ r[:2])))
        d_p = X[0] - X[1]
        probed, later = [], []
        for h in c.panel.holes:
            p = c.hole(h.id)
            q = c.servo(p, o, ray_c)
            e0 = float(np.hypot(*(axis_hit(c, flip_j6(q)) - p)))
            out["pixel"].append(e0)
            s = plan_half(c, q, sets)
            if s is None:
                out["half"].append(None); out["half_else_pixel"].append(e0); later.append((p, q)); continue
            out.setdefault("plans", []).append(s)
            a_h = probe_attitude(c, q, s, rng)[0]
            probed.append((p, a_h))
            r = line_ray(d_p, ray_c, a_cp, a_h)
            e = float(np.hypot(*(axis_hit(c, flip_j6(c.servo(p, o, r))) - p)))
            out["half"].append(e); out["half_else_pixel"].append(e); out["half_else_field"].append(e)
        if len(probed) < 6:
            for p, q in later: out["half_else_field"].append(None)
            continue
        P = np.array([x[0] for x in probed]); Aa = np.array([x[1] for x in probed])
        deg = int(FIELD_DEG)
        def basis(pp):
            x, y = (pp[..., 0] - 250.0) / 250.0, (pp[..., 1] - 100.0) / 100.0
            cols = [np.ones_like(x), x, y] + ([x * x, x * y, y * y] if deg >= 2 else [])
            return np.stack(cols, -1)
        coef = np.linalg.lstsq(basis(P), Aa, rcond=None)[0]
        for p, q in later:
            a_h = basis(np.asarray(p)[None])[0] @ coef
            r = line_ray(d_p, ray_c, a_cp, a_h)
            out["half_else_field"].append(float(np.hypot(*(axis_hit(c, flip_j6(c.servo(p, o, r))) - p))))
    return out
FIELD_DEG = 2

SETS = {"tri": "tri", "half": ((0.0, 90.0, 180.0), (0.0, -90.0, -180.0)),
        "half+45": ((0.0, 90.0, 180.0), (0.0, -90.0, -180.0), (0.0, 45.0, 180.0), (0.0, -45.0, -180.0), (0.0, 135.0, 180.0), (0.0, -135.0, -180.0)),
        "halfany": tuple((0.0, sg * a, sg * 180.0) for a in (90.0, 60.0, 120.0, 45.0, 135.0, 30.0, 150.0) for sg in (1.0, -1.0))}
def main(argv):
  name = argv[0]
  for tok in argv[1:]:
      if tok.startswith("t"):
          seed = int(tok[1:]); X = TrueCell(seed, RigidTransform()).truth.X_WF_true; lab = f"{seed} true frame"
      else:
          seed = int(tok); rep = glob.glob(f"/work/pop9/sweep_population/cell{seed}_*/report.json")[0]
          X = framing_estimate(rep); lab = str(seed)
      c = TrueCell(seed, X)
      r = run(c, seed, SETS[name])
      f = lambda v: (lambda w: f"{max(w):.3f} / {np.mean(w):.3f}" if w else "-")([x for x in v if x is not None])
      nst = [sum(1 for x in t if abs(x) not in (0.0, 180.0)) for t in r.get("plans", [])]
      print(f"{lab} ({c.arm_mm:.2f} mm) pixel {f(r['pixel'])}  {name} {f(r['half'])} at {sum(x is not None for x in r['half'])}/60  else pixel {f(r['half_else_pixel'])}  else field {f(r['half_else_field'])}  coupon {r['coupon_plan']} mid-turn stops {np.bincount(nst).tolist() if nst else []}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
