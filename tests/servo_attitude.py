"""Can a real sensor on this tool give the camera's attitude to the plate per hole? (issue 15)

``tests/servo_truth.py --attitude`` moves the driver pixel by K x (attitude at the hole -
attitude at the coupon) with the *true* attitudes. Here the attitude comes from the cell's own
laser, as the controller could read it, on the true kinematics without rendering:

- **probe** (``probe_attitude``): at a stop q the laser is read at a few J6 angles q6 + theta_k
  (true reading: the true beam of the cell's tool, ``c.X_TL``, to the true face, plus the
  scenario's noise, seeded). The controller knows only the nominal geometry and its encoders:
  each spot is placed in the *nominal* camera frame at q through the nominal kinematics of the
  J6 turn, and a plane z = h + g . (x, y) through the spots gives the attitude
  a = (g_x, g_y, h / WD) (the depth gradient and the depth on the optical axis, camera frame).
  The constant errors (tool mounting, camera mount) cancel to first order in the change
  a(hole) - a(coupon), which is all the correction uses; the true J6 axis (the last link's
  twist) does not quite: the probe's error is 7-16 % of the change (docs/attitude.md).
- **angles** (``plan_angles``): the J6 angles are chosen from the drawing: each spot predicted
  through the nominal kinematics and the frame estimate must fall on the plate or the coupon,
  clear of every countersink (``on_face``) by a margin; preferred sets first, else the widest
  triangle on a 15 deg grid.
- **K** identified at the coupon by presses (``servo_truth.attitude_gain``) or from the nominal
  geometry (``tip_ray``: the nominal extended tip after a J6 half turn, in the nominal camera
  frame, moved sideways until its foot on the coupon's plane is seen on the measured driver
  pixel; the simulation lands the bit at the tip's place in the plate; pinhole).
- **sweep** (``plan_sweep``): the readings taken during the offset move's own half turn (on the
  fly), the correction then applied as the offset move's in-plane shift (``shift_correction``).
- **field** (``field_model``): the probe read at a grid of stops only, the attitude at each hole
  and at the coupon interpolated (tensor-product polynomial through the grid).
- **axis** (``axis_study``, ``landing_rule_gap``): the simulation lands the bit at the extended
  tip's place in the plate; the same transfer with the bit landing where its axis meets the face
  (a real bit), corrected by the line measured by two lifted presses (``line_ray``).

``python tests/servo_attitude.py SEED [REPORT_JSON | --true-frame] [--field] [--json OUT] [--coupon-angles | --axis]``.
"""
from __future__ import annotations

import sys

import numpy as np
from pydrake.math import RigidTransform

from cell.scenario import load_scenario
from cell.steps.base import flip_j6
from models.end_effector import WORKING_DISTANCE as WD
from servo_truth import TrueCell, attitude_gain, framing_estimate, on_face

PREFERRED = ((0.0, 120.0, 240.0), (0.0, 90.0, 180.0), (0.0, -90.0, -180.0), (0.0, 120.0, -120.0))
PLAN_MARGIN_MM = 3.5          # on_face's 2.5 mm plus the spot's prediction error at J6 = 0 (tilt x 10 mm, yaw) ...
J6_RESIDUAL_MM = 12.0         # ... plus |sin(theta / 2)| x the J6 half-turn residual (3-12 mm at 6-8 mm of arm error)


# ------------------------------------------------------------------ attitude in the camera frame
def plane_attitude(R, t) -> np.ndarray:
    """Attitude of the plane z_F = 0 seen from a camera at (R, t) in {F} (m): the depth along the
    optical axis is z = h + g_x x + g_y y in the camera frame; returns (g_x, g_y, h / WD)."""
    return np.array([-R[2, 0] / R[2, 2], -R[2, 1] / R[2, 2], -t[2] / R[2, 2] / WD])


def true_attitude(c: TrueCell, q) -> np.ndarray:
    T = c._camera_F(q)
    return plane_attitude(T[:3, :3], T[:3, 3])


def j6(q, deg):
    q = np.array(q, float)
    q[5] += np.radians(deg)
    return q


def true_reading(c: TrueCell, q):
    """True range (m) along the cell's true beam to the true face plane, and the spot (true {F}, mm)."""
    from models.arm import fk_flange

    T = c.X_FW @ fk_flange(c.truth.dh_true, q) @ c.X_TL
    o, d = T[:3, 3], T[:3, 2]
    s = -o[2] / d[2]
    return float(s), (o + s * d)[:2] * 1e3


def predicted_spot(c: TrueCell, q):
    """The spot as the controller predicts it: nominal kinematics, the frame estimate ({F} mm)."""
    T = c.X_WF_est.inverse().GetAsMatrix4() @ c.kin.tool_pose_W("laser_beam", q)
    o, d = T[:3, 3], T[:3, 2]
    return (o - (o[2] / d[2]) * d)[:2] * 1e3


def plan_angles(c: TrueCell, q, margin_mm=PLAN_MARGIN_MM, preferred=PREFERRED, min_area_mm2=1500.0):
    """J6 angle offsets (deg) whose predicted spots all lie on a face with ``margin_mm``: the first
    preferred set that does, else the widest triangle (area of the spots) on a 15 deg grid within
    +-180 deg, else None (no probe here)."""
    ok = {}

    def good(a):
        if a not in ok:
            ok[a] = on_face(c, predicted_spot(c, j6(q, a)), margin_mm + J6_RESIDUAL_MM * abs(np.sin(np.radians(a) / 2)))
        return ok[a]

    for s in preferred:
        if all(good(a) for a in s):
            return tuple(s), "preferred"
    grid = [a for a in np.arange(-180.0, 181.0, 15.0) if good(float(a))]
    best, area = None, min_area_mm2
    P = {a: predicted_spot(c, j6(q, a)) for a in grid}
    for i, a in enumerate(grid):
        for j, b in enumerate(grid[i + 1:], i + 1):
            for d in grid[j + 1:]:
                u, v = P[b] - P[a], P[d] - P[a]
                ar = 0.5 * abs(u[0] * v[1] - u[1] * v[0])
                if ar > area + 1e-9:
                    best, area = (float(a), float(b), float(d)), ar
    return (best, "grid") if best else (None, "none")


SWEEP_DEG = tuple(float(a) for a in np.arange(0.0, 181.0, 10.0))   # readings every 2 ticks during the half turn: 35 at most


def plan_sweep(c: TrueCell, q, margin_mm=PLAN_MARGIN_MM, min_area_mm2=1500.0):
    """The readings of a sweep probe: the laser read during the offset move's J6 half turn
    itself (0 and 180 deg at rest, the others on the fly, each spot placed by the encoders at
    its tick), those whose predicted spot lies on a face with the margin. The half turn may go
    either way (+180 or -180 deg: the same pose): the way with more readings. None if fewer than
    3 or their widest triangle is under ``min_area_mm2``."""
    best = None
    for sgn in (1.0, -1.0):
        keep = [sgn * a for a in SWEEP_DEG
                if on_face(c, predicted_spot(c, j6(q, sgn * a)), margin_mm + J6_RESIDUAL_MM * abs(np.sin(np.radians(a) / 2)))]
        if len(keep) < 3:
            continue
        P = np.array([predicted_spot(c, j6(q, a)) for a in keep])
        area = max(0.5 * abs((P[j] - P[i])[0] * (P[k] - P[i])[1] - (P[j] - P[i])[1] * (P[k] - P[i])[0])
                   for i in range(len(P)) for j in range(i + 1, len(P)) for k in range(j + 1, len(P)))
        if area >= min_area_mm2 and (best is None or len(keep) > len(best)):
            best = tuple(keep)
    return best


def shift_correction(c: TrueCell, q, dray, depth_m):
    """The driver pixel's move ``dray`` (camera frame, at the hole's stop q) as the bit's landing
    error in {F} (mm, nominal camera orientation on the frame estimate): applied after the half
    turn as the offset move's in-plane correction (``TrueCell.land``), not as a servo target."""
    R = (c.X_WF_est.inverse().GetAsMatrix4() @ c.kin.tool_pose_W("camera_optical", q))[:3, :3]
    return (R @ np.r_[dray[:2] * depth_m, 0.0])[:2] * 1e3


def probe_attitude(c: TrueCell, q, angles, rng=None, sigma_m=None):
    """The laser probe at stop q: readings at J6 offsets ``angles`` (deg), each spot placed in the
    nominal camera frame at q by the nominal kinematics, the plane through them. Returns
    (attitude, every true spot on a face)."""
    sigma_m = load_scenario("fast").laser.noise_sigma_mm * 1e-3 if sigma_m is None else sigma_m
    T_C = c.kin.tool_pose_W("camera_optical", q)
    P, on = [], True
    for a in angles:
        qk = j6(q, a)
        L, spot = true_reading(c, qk)
        on = on and on_face(c, spot)
        if rng is not None and sigma_m > 0:
            L += rng.normal(0.0, sigma_m)
        T_L = c.kin.tool_pose_W("laser_beam", qk)
        P.append(np.linalg.solve(T_C, np.r_[T_L[:3, 3] + L * T_L[:3, 2], 1.0])[:3])
    P = np.array(P)
    A = np.c_[np.ones(len(P)), P[:, 0], P[:, 1]]
    h, gx, gy = np.linalg.lstsq(A, P[:, 2], rcond=None)[0]
    return np.array([gx, gy, h / WD]), on


# ------------------------------------------------------------------ K: identified, or the nominal geometry
def tip_ray(P, ray_c, a_c, a_h, iterations=4):
    """The driver pixel over a plate of attitude a_h when the bit lands on the plate's point
    under a point P fixed in the camera frame (the extended tip after the half turn; the
    simulation marks and screws at the tip's place in the plate, ``cell.truth.BitTruth``): P is
    first moved sideways until its foot on the coupon's plane a_c is seen on ``ray_c``."""
    def foot(P, a):
        n = np.array([-a[0], -a[1], 1.0])
        return P - ((n @ P - a[2] * WD) / (n @ n)) * n

    P = np.array(P, float)
    for _ in range(iterations):
        X = foot(P, a_c)
        P[:2] += np.asarray(ray_c, float)[:2] * X[2] - X[:2]
    X = foot(P, a_h)
    return X / X[2]


def nominal_tip(c: TrueCell):
    """The nominal extended tip after a J6 half turn in the nominal camera frame (m)."""
    q0 = np.zeros(6)
    T_C = c.kin.tool_pose_W("camera_optical", q0)
    return np.linalg.solve(T_C, c.kin.tool_pose_W("driver_axis", flip_j6(q0))[:, 3])[:3]


def ray_gain(ray_fn, a_c, eps=1e-5):
    """d(driver ray)/d(attitude) at a_c of a geometric model ``ray_fn(a_h)`` (numeric): its K."""
    K = np.zeros((2, 3))
    for i in range(3):
        e = np.zeros(3)
        e[i] = eps
        K[:, i] = (ray_fn(a_c + e)[:2] - ray_fn(a_c - e)[:2]) / (2 * eps)
    return K


def gain_K(c, q_c, ray_c):
    """K identified by the six presses, in this module's attitude."""
    return attitude_gain(c, q_c, ray_c, attitude=lambda cc, q: true_attitude(cc, q))


# ------------------------------------------------------------------ the study
def landing_rule_gap(c: TrueCell, q) -> float:
    """mm between where the simulation lands the bit (the extended tip's place in the plate,
    ``cell.truth.BitTruth``) and where its axis meets the true face (a real bit's contact)."""
    from models.arm import fk_flange

    T = c.X_FW @ fk_flange(c.truth.dh_true, q) @ c.X_TD
    o, d = T[:3, 3], T[:3, 2]
    return float(np.hypot(*((o - (o[2] / d[2]) * d)[:2] - o[:2])) * 1e3)


def land_on(c, p, o, r):
    return float(np.hypot(*(c.land(c.servo(p, o, r), np.zeros(2)) - p)))


def coupon_stop(c, o):
    q_c = c.servo(c.coupon_press(), o)
    return q_c, c.ray_to(q_c, c.land(q_c, np.zeros(2)))


def moved(ray_c, K, dA):
    r = np.array(ray_c, float)
    r[:2] += K @ dA
    return r


METHODS = ("pixel", "true", "probe", "true+nominal", "probe+nominal", "true (shift)",
           "sweep (shift)", "sweep+nominal (shift)")


def study(c: TrueCell, seed: int, noise_seed=15, field_grids=(), angles=None, coupon_angles=PREFERRED[0]) -> dict:
    """Every hole, both orientations, bit error (mm): the driver pixel as learnt (``pixel``);
    moved by K (identified by the six presses) x the attitude change, true (``true``) or the
    probe's (``probe``); by the nominal geometry (``+nominal``, ``tip_ray``) with the true or the
    probe's attitudes; the true change applied as the offset move's shift (``true (shift)``) and
    the sweep probe's likewise (``sweep (shift)``); and per field grid
    (nx, ny) by K x (field(hole) - field(coupon)), the field interpolated from probes at the
    grid's stops only. The coupon's probe is read at ``coupon_angles`` whether its spots land on
    a face or not (recorded: on this fixture they do not; the figure is what a face there gives).
    Also the probe's attitude-change errors (tilt deg, height mm), its plans and spots."""
    rng = np.random.default_rng([seed, noise_seed])
    out = {k: [] for k in METHODS + ("tilt error deg", "height error mm", "tilt change deg", "height change mm",
                                     "plan", "spots on face", "sweep readings", "sweep spots on face",
                                     "landing rule gap mm")}
    out["coupon"], out["K"] = {}, {}
    for g in field_grids:
        out[f"field {g[0]}x{g[1]}"] = []
        out[f"field {g[0]}x{g[1]}+nominal"] = []
    for o in (1, -1):
        q_c, ray_c = coupon_stop(c, o)
        plan_c = plan_angles(c, q_c)
        a_cp, on_c = probe_attitude(c, q_c, coupon_angles, rng)
        a_c = true_attitude(c, q_c)
        K = gain_K(c, q_c, ray_c)
        P_tip = nominal_tip(c)
        out["K"][o] = {"identified": K.tolist(),
                       "nominal": ray_gain(lambda a: tip_ray(P_tip, ray_c, a_c, a), a_c).tolist()}
        out["coupon"][o] = {"plan": plan_c[1], "angles": plan_c[0], "spots of " + str(coupon_angles) + " on a face": bool(on_c)}
        fields = {g: field_model(c, o, g, rng) for g in field_grids}
        for h in c.panel.holes:
            p = c.hole(h.id)
            q0 = c.servo(p, o, ray_c)
            a_h = true_attitude(c, q0)
            out["pixel"].append(land_on(c, p, o, ray_c))
            out["true"].append(land_on(c, p, o, moved(ray_c, K, a_h - a_c)))
            out["true+nominal"].append(land_on(c, p, o, tip_ray(P_tip, ray_c, a_c, a_h)))
            out["tilt change deg"].append(float(np.degrees(np.hypot(*(a_h - a_c)[:2]))))
            out["height change mm"].append(float(abs(a_h[2] - a_c[2]) * WD * 1e3))
            dK = K @ (a_h - a_c)
            out["true (shift)"].append(float(np.hypot(*(c.land(q0, shift_correction(c, q0, dK, a_h[2] * WD)) - p))))
            sw = plan_sweep(c, q0)
            out["sweep readings"].append(0 if sw is None else len(sw))
            if sw is None:
                out["sweep (shift)"].append(None)
                out["sweep+nominal (shift)"].append(None)
            else:
                a_s, on = probe_attitude(c, q0, sw, rng)
                out["sweep spots on face"].append(bool(on))
                dK = K @ (a_s - a_cp)
                out["sweep (shift)"].append(float(np.hypot(*(c.land(q0, shift_correction(c, q0, dK, a_s[2] * WD)) - p))))
                dN = tip_ray(P_tip, ray_c, a_cp, a_s) - ray_c
                out["sweep+nominal (shift)"].append(float(np.hypot(*(c.land(q0, shift_correction(c, q0, dN, a_s[2] * WD)) - p))))
            ang, how = (angles, "given") if angles else plan_angles(c, q0)
            out["plan"].append(how)
            if ang is None:
                out["spots on face"].append(None)
                for k in ("probe", "probe+nominal", "tilt error deg", "height error mm"):
                    out[k].append(None)
            else:
                a_p, on = probe_attitude(c, q0, ang, rng)
                out["spots on face"].append(bool(on))
                dA = (a_p - a_cp) - (a_h - a_c)
                out["tilt error deg"].append(float(np.degrees(np.hypot(*dA[:2]))))
                out["height error mm"].append(float(abs(dA[2]) * WD * 1e3))
                out["probe"].append(land_on(c, p, o, moved(ray_c, K, a_p - a_cp)))
                out["probe+nominal"].append(land_on(c, p, o, tip_ray(P_tip, ray_c, a_cp, a_p)))
            for g, f in fields.items():
                dA = f(p) - f(c.coupon_press()) if f is not None else np.zeros(3)
                out[f"field {g[0]}x{g[1]}"].append(land_on(c, p, o, moved(ray_c, K, dA)))
                r = ray_c if f is None else tip_ray(P_tip, ray_c, f(c.coupon_press()), f(p))
                out[f"field {g[0]}x{g[1]}+nominal"].append(land_on(c, p, o, r))
            out["landing rule gap mm"].append(landing_rule_gap(c, flip_j6(q0)))
    if (2, 2) in field_grids:      # the per-hole probe where it has a plan, else the field
        for m, f in (("probe", "field 2x2"), ("sweep (shift)", "field 2x2"), ("probe+nominal", "field 2x2+nominal"),
                     ("sweep+nominal (shift)", "field 2x2+nominal")):
            out[m + " | " + f] = [b if v is None else v for v, b in zip(out[m], out[f])]
    return out


NUDGES_MM = ((0, 0), (0, 10), (0, -10), (10, 0), (-10, 0), (10, 10), (-10, -10), (10, -10), (-10, 10),
             (0, 20), (0, -20), (20, 0), (-20, 0))


def field_points(c: TrueCell, nx, ny, inset_mm=50.0):
    W, H = c.panel.width_mm, c.panel.height_mm
    xs = [W / 2] if nx == 1 else np.linspace(inset_mm, W - inset_mm, nx)
    ys = [H / 2] if ny == 1 else np.linspace(inset_mm, H - inset_mm, ny)
    return np.array(xs, float), np.array(ys, float)


def field_model(c: TrueCell, o, grid, rng):
    """The attitude field of one camera orientation: the probe at the camera stops of an
    nx x ny grid (drawn points, nominal IK on the frame estimate; the camera is not servoed
    there), interpolated by the tensor-product polynomial through them. A stop whose probe has
    no plan is moved by up to 20 mm (``NUDGES_MM``) and the probe's attitude taken as the grid
    point's (the field changes < 0.05 deg over 20 mm). None if a stop has no probe at all."""
    xs, ys = field_points(c, *grid)
    A = np.zeros((len(xs), len(ys), 3))
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            for dx, dy in NUDGES_MM:
                q = c.camera_q((x + dx, y + dy), o)
                ang, _ = plan_angles(c, q)
                if ang is not None:
                    break
            else:
                return None
            A[i, j] = probe_attitude(c, q, ang, rng)[0]

    def lag(nodes, t):
        return np.array([np.prod([(t - nodes[m]) / (nodes[k] - nodes[m]) for m in range(len(nodes)) if m != k])
                         for k in range(len(nodes))])

    return lambda p: np.einsum("i,j,ijk->k", lag(xs, p[0]), lag(ys, p[1]), A)


# ------------------------------------------------------------------ cost
def probe_cost(angles_seq, tick_s=None):
    """Controller time (s) of a probe sequence: J6 moves between the given angles (deg, from the
    stop at 0 and back to ``angles_seq[-1]``'s end), each the ruckig limits' time
    (``planning.moves.move_duration``) plus the time to in position and still (the cycle model's
    ``ARM_STILL_S``), rounded up to ticks; each reading 2 ticks (trigger, read)."""
    import math

    from cell.controller import PERIOD_S
    from cell.cycle_inputs import ARM_STILL_S
    from planning.moves import move_duration

    tick = PERIOD_S if tick_s is None else tick_s
    T, S = np.array(ARM_STILL_S, float).T
    t, prev, rows = 0.0, 0.0, []
    for kind, a in angles_seq:
        if kind == "read":
            t += 2 * tick
            rows.append(("read", 2 * tick))
            continue
        q0, q1 = np.zeros(6), np.zeros(6)
        q1[5] = np.radians(a - prev)
        m = float(move_duration(q0, q1))
        d = math.ceil((m + float(np.interp(m, T, S))) / tick - 1e-9) * tick
        t += d
        rows.append((f"J6 {a - prev:+.0f} deg", d))
        prev = a
    return t, rows


def axis_hit(c: TrueCell, q):
    """Where the true driver axis meets the true face at q ({F} mm): a real bit's contact."""
    from models.arm import fk_flange

    T = c.X_FW @ fk_flange(c.truth.dh_true, q) @ c.X_TD
    o, d = T[:3, 3], T[:3, 2]
    return (o - (o[2] / d[2]) * d)[:2] * 1e3


def line_ray(d, ray_c, a_c, a_h):
    """The driver pixel over a plate of attitude a_h when the bit lands where a line of direction d
    (camera frame) meets the face, the line through where ``ray_c`` meets the plane a_c."""
    d = np.asarray(d, float) / d[2]
    r = np.asarray(ray_c, float)
    o = r * (a_c[2] * WD / (1.0 - a_c[:2] @ r[:2]))
    s = (a_h[2] * WD + a_h[:2] @ o[:2] - o[2]) / (d[2] - a_h[:2] @ d[:2])
    X = o + s * d
    return X / X[2]


def axis_study(c: TrueCell, seed: int = 0, noise_seed=15) -> dict:
    """The same offset transfer if the bit landed where its axis meets the face (not at the tip's
    place, the simulation's rule): the driver pixel learnt that way (``pixel``); moved with the
    true attitudes by the nominal line (the flange's Z in the nominal camera frame,
    ``true+nominal``) or by the line measured at the coupon by two presses lifted +-2 mm
    (``true+measured line``); and with the measured line and the probe's attitudes, the rest
    probe's (``probe+measured line``, the pixel moved; the coupon read at 0/120/240 as if it had
    a face) or the sweep's (``sweep+measured line (shift)``, applied after the half turn; None
    where it has no plan)."""
    from servo_truth import _nominal_move

    rng = np.random.default_rng([seed, noise_seed])
    q0 = np.zeros(6)
    T_C = c.kin.tool_pose_W("camera_optical", q0)
    d = np.linalg.solve(T_C[:3, :3], c.kin.tool_pose_W("driver_axis", flip_j6(q0))[:3, 2])
    out = {"pixel": [], "true+nominal": [], "true+measured line": [], "probe+measured line": [],
           "sweep+measured line (shift)": []}
    for o in (1, -1):
        q_c = c.servo(c.coupon_press(), o)
        ray_c = c.ray_to(q_c, axis_hit(c, flip_j6(q_c)))
        a_c = true_attitude(c, q_c)
        a_cp, _ = probe_attitude(c, q_c, PREFERRED[0], rng)

        def line(a_ref):             # two presses from the stop lifted +-2 mm along the camera's axis
            T0, X = c.kin.tool_pose_W("camera_optical", q_c), []
            for sg in (1.0, -1.0):
                T = T0.copy()
                T[:3, 3] += T0[:3, 2] * sg * 0.002
                q2 = _nominal_move(c, q_c, T)
                r = c.ray_to(q2, axis_hit(c, flip_j6(q2)))
                X.append(r * ((a_ref[2] * WD - sg * 0.002) / (1.0 - a_ref[:2] @ r[:2])))
            return X[0] - X[1]

        d_m, d_p = line(a_c), line(a_cp)
        for h in c.panel.holes:
            p = c.hole(h.id)
            q = c.servo(p, o, ray_c)
            a_h = true_attitude(c, q)
            out["pixel"].append(float(np.hypot(*(axis_hit(c, flip_j6(q)) - p))))
            for k, dd in (("true+nominal", d), ("true+measured line", d_m)):
                r = line_ray(dd, ray_c, a_c, a_h)
                out[k].append(float(np.hypot(*(axis_hit(c, flip_j6(c.servo(p, o, r))) - p))))
            ang, _ = plan_angles(c, q)
            if ang is None:
                out["probe+measured line"].append(None)
            else:
                r = line_ray(d_p, ray_c, a_cp, probe_attitude(c, q, ang, rng)[0])
                out["probe+measured line"].append(float(np.hypot(*(axis_hit(c, flip_j6(c.servo(p, o, r))) - p))))
            sw = plan_sweep(c, q)
            if sw is None:
                out["sweep+measured line (shift)"].append(None)
            else:
                a_s = probe_attitude(c, q, sw, rng)[0]
                corr = shift_correction(c, q, line_ray(d_p, ray_c, a_cp, a_s) - ray_c, a_s[2] * WD)
                qd = c.kin.shift_q(flip_j6(q), "driver_axis", -corr, c.X_WF_est)
                out["sweep+measured line (shift)"].append(float(np.hypot(*(axis_hit(c, qd) - p))))
    return out


def coupon_face_angles(c: TrueCell, step_deg=15.0):
    """At the coupon's stop of each orientation: the J6 offsets (deg, -180..165) whose true spot
    lands on a face (``on_face``), and those the drawing predicts clear by the plan's margin."""
    out = {}
    for o in (1, -1):
        q_c, _ = coupon_stop(c, o)
        A = np.arange(-180.0, 180.0, step_deg)
        out[o] = {"true": [float(a) for a in A if on_face(c, true_reading(c, j6(q_c, a))[1])],
                  "planned": [float(a) for a in A if on_face(c, predicted_spot(c, j6(q_c, a)),
                                                             PLAN_MARGIN_MM + J6_RESIDUAL_MM * abs(np.sin(np.radians(a) / 2)))]}
    return out


def main(argv):
    args = [a for i, a in enumerate(argv) if not a.startswith("--") and (i == 0 or argv[i - 1] != "--json")]
    seed = int(args[0])
    if "--true-frame" in argv:
        X = TrueCell(seed, RigidTransform()).truth.X_WF_true
    else:
        X = framing_estimate(args[1])
    c = TrueCell(seed, X)
    if "--axis" in argv:
        a = axis_study(c, seed)
        print(f"seed {seed}: bit landing on its axis, bit error max / mean mm: "
              + "  ".join(f"{k} {max(x for x in v if x is not None):.3f} / {np.mean([x for x in v if x is not None]):.3f}"
                          f"{'' if None not in v else ' at %d/60' % sum(x is not None for x in v)}" for k, v in a.items()))
        return
    if "--coupon-angles" in argv:
        print(f"seed {seed}: J6 offsets at the coupon stop with the spot on a face {coupon_face_angles(c)}")
        return
    grids = ((2, 2), (3, 2), (3, 3), (4, 3)) if "--field" in argv else ()
    s = study(c, seed, field_grids=grids)

    def mm(v):
        v = [x for x in v if x is not None]
        return f"{max(v):.3f} / {np.mean(v):.3f}" if v else "-"

    plans = {k: s["plan"].count(k) for k in ("preferred", "grid", "none")}
    off = sum(1 for v in s["spots on face"] if v is False)
    sw = s["sweep readings"]
    gap = s["landing rule gap mm"]
    sweep_note = (f"; sweep probe: {sum(1 for n in sw if n)} of {len(sw)} stops ({min(n for n in sw if n) if any(sw) else 0}-"
                  f"{max(sw)} readings), a kept spot truly off a face at {sum(1 for v in s['sweep spots on face'] if not v)}"
                  f"; landing rule gap (the tip's place - its axis on the face) max {max(gap):.3f} mean {np.mean(gap):.3f} mm")
    print(f"seed {seed} ({c.arm_mm:.2f} mm){' true frame' if '--true-frame' in argv else ''} bit error max / mean mm: "
          + "  ".join(f"{k} {mm(s[k])}" for k in METHODS + tuple(k for k in s if "field" in k)))
    print("  per-hole probes where planned: probe " + str(sum(v is not None for v in s["probe"])) + ", sweep "
          + str(sum(v is not None for v in s["sweep (shift)"])) + f" of {len(s['pixel'])} stops")
    print(f"  probe's attitude-change error: tilt {mm(s['tilt error deg'])} deg, height {mm(s['height error mm'])} mm "
          f"(changes: tilt {mm(s['tilt change deg'])} deg, height {mm(s['height change mm'])} mm); hole plans {plans}, "
          f"a planned spot truly off a face {off}{sweep_note}; coupon {s['coupon']}")
    for o, k in s["K"].items():
        Ki = np.array(k["identified"])
        print(f"  K ({o:+d}) identified {np.round(Ki, 4).tolist()}; " + "; ".join(
            f"{m} {np.round(k[m], 4).tolist()} (|dK|/|K| {np.linalg.norm(np.array(k[m]) - Ki) / np.linalg.norm(Ki):.2f})"
            for m in ("nominal",)))
    if "--json" in argv:
        import json
        json.dump(s, open(argv[argv.index("--json") + 1], "w"))


if __name__ == "__main__":
    main(sys.argv[1:])
