"""The offset transfer on the true kinematics of a population cell, without rendering (issue 15).

The controller's own kinematics (``cell.steps.base.Kinematics``: nominal IK, ``shift_q``,
``flip_j6``) drive the cell's true arm and tools (``sample_truth``: perturbed DH table, tool
mounting errors, camera mount). The visual servo is taken as converged: the camera stands where
the true ray through its servo pixel meets the true hole. What is left is the offset move:

- ``procedure``: the correction learnt at the coupon (the fixed point of its mark-and-look,
  a J6 half turn plus an in-plane shift through the nominal kinematics) applied at the hole;
- ``pixel``: the pixel the coupon's marks are seen on after a pure half turn, the hole servoed
  onto it, then the pure half turn.

The working distance (docs/sweep.md, "The working distance: no sensor for it yet"): the
driver pixel scaled by the true height ratio (``--height``) or depth ratio, and by what the
cell's laser would give (``laser_study``, ``--laser``: its true reading along its true beam).

Used by tests/test_servo_driver_pixel.py, tests/test_servo_working_distance.py and for the
figures in docs/sweep.md ("The offset transfer"): ``python tests/servo_truth.py SEED
[FRAMING_REPORT_JSON] [--height | --laser | --attitude]``.
"""
from __future__ import annotations

import json
import sys

import numpy as np
from pydrake.math import RigidTransform

from cell import sweep
from cell.scenario import load_scenario
from cell.station import camera_intrinsics, coupon_layout_F, sample_truth
from cell.steps.base import Kinematics, flip_j6
from models.arm import fk_flange
from models.end_effector import CAMERA_OFFSET, LASER_OFFSET
from models.end_effector import WORKING_DISTANCE as WD
from models.end_effector import tool_frame_offsets


class TrueCell:
    """One population cell (``cell.sweep.population_configs``: seed, arm error drawn from it)
    with the controller's frame estimate ``X_WF_est`` (the framing's, from its report)."""

    def __init__(self, seed: int, X_WF_est: RigidTransform, base: str = "fast", arm_max_mm: float = 8.0,
                 plate=(5.0, 2.0)):
        base = load_scenario(base)
        cfg = sweep.population_configs(1, seed, arm_max_mm, plate)[0]
        poses, arm_base = sweep.working_poses(base), sweep.base_arm_errors(base)

        def measure(scale):
            t = sweep.config_scenario(base, cfg, 0.0)
            t.arm_errors = sweep.scaled_arm(arm_base, scale)
            tr = sample_truth(t)
            return sweep.absolute_error_mm(tr.dh_nominal, tr.dh_true, poses)

        scale, self.arm_mm = sweep.calibrate_arm_scale(measure, cfg["arm_error_mm"])
        sc = sweep.config_scenario(base, cfg, 0.0)
        sc.arm_errors = sweep.scaled_arm(arm_base, scale)
        self.truth = tr = sample_truth(sc)
        self.panel = tr.panel
        self.kin = Kinematics((self.panel.width_mm * 1e-3, self.panel.height_mm * 1e-3, self.panel.thickness_mm * 1e-3))
        self.X_WF_est = X_WF_est
        off = tool_frame_offsets(tr.tool_errors_m)
        color, _ = sc.camera.MakeCameras()
        self.X_TC = (off["camera_optical"] @ tr.X_PB_camera.GetAsMatrix4()
                     @ color.core().sensor_pose_in_camera_body().GetAsMatrix4())
        self.X_TD = off["driver_axis"]
        self.X_TL = off["laser_beam"]
        intr = camera_intrinsics(sc)
        cx, cy = intr.center_x() - 0.5, intr.center_y() - 0.5
        srow, scol = (sc.camera.height - 1) / 2.0, (sc.camera.width - 1) / 2.0
        self.centre_ray = np.array([(scol - cx) / intr.focal_x(), (srow - cy) / intr.focal_y(), 1.0])
        self.X_FW = tr.X_WF_true.inverse().GetAsMatrix4()

    # ---------------------------------------------------------------- the truth
    def _camera_F(self, q):
        return self.X_FW @ fk_flange(self.truth.dh_true, q) @ self.X_TC

    def ray_hit(self, q, ray):
        """Where a camera ray meets the true plate (true {F}, mm)."""
        T = self._camera_F(q)
        o, d = T[:3, 3], T[:3, :3] @ ray
        return (o - (o[2] / d[2]) * d)[:2] * 1e3

    def ray_to(self, q, p):
        """The camera ray (a pixel) on which a point of the true plate is seen."""
        pC = np.linalg.inv(self._camera_F(q)) @ np.r_[np.asarray(p) * 1e-3, 0.0, 1.0]
        return pC[:3] / pC[2]

    def bit(self, q):
        return (self.X_FW @ fk_flange(self.truth.dh_true, q) @ self.X_TD)[:2, 3] * 1e3

    def coupon_press(self, key="press"):
        """A coupon's press point (drawn on the fixture, nominal) in the true {F}, mm; ``far_press``:
        the far coupon of the offset map."""
        p = self.truth.X_WF_nominal @ np.r_[coupon_layout_F(self.panel)[key] * 1e-3, 0.0]
        return (self.truth.X_WF_true.inverse() @ p)[:2] * 1e3

    def hole(self, hid):
        return self.truth.hole_in_F_true(hid)[:2] * 1e3

    # ---------------------------------------------------------------- the controller's moves
    def camera_q(self, t, orient, seed=None):
        """``ProgramBase.camera_q`` on the nominal model (the half-turned camera: the driver
        stop turned back by J6)."""
        s = self.kin.solver(self.X_WF_est)
        if orient > 0:
            return np.array(s.solve("camera_optical", tuple(t), WD, seed).q)
        q = s.solve("camera_optical", *self.kin.camera_target_for("driver_axis", t, 0.0),
                    None if seed is None else flip_j6(seed)).q
        return flip_j6(np.array(q))

    def servo(self, p, orient, ray=None):
        """The converged visual servo: the camera where ``ray`` (default the servo pixel's)
        meets the true point p."""
        ray = self.centre_ray if ray is None else ray
        t, q = np.array(p, float), None
        for _ in range(10):
            q = self.camera_q(t, orient, q)
            e = self.ray_hit(q, ray) - p
            if np.hypot(*e) < 1e-6:
                break
            t = t - e
        return q

    def land(self, q_camera, correction):
        """The bit after the offset move: J6 half turn, then the correction through ``shift_q``."""
        q = flip_j6(q_camera)
        if np.any(correction):
            q = self.kin.shift_q(q, "driver_axis", -np.asarray(correction, float), self.X_WF_est)
        return self.bit(q)

    # ---------------------------------------------------------------- the two calibrations
    def coupon_correction(self, orient, presses: int = 6, key="press"):
        """The offset procedure's result: the fixed point of the corrected mark-and-look at the
        coupon (each press corrected by the estimate, the miss added)."""
        p = self.coupon_press(key)
        q = self.servo(p, orient)
        hit = self.ray_hit(q, self.centre_ray)
        c = self.land(q, np.zeros(2)) - hit
        for _ in range(presses):
            c = c + (self.land(q, c) - hit)
        return c

    def driver_ray(self, orient):
        """The driver pixel: where the camera, back at the stop it pressed from, sees the mark."""
        q = self.servo(self.coupon_press(), orient)
        return self.ray_to(q, self.land(q, np.zeros(2)))

    def bit_error(self, hid, orient, method, cal):
        """True bit error (mm, true {F}) at a hole: ``procedure`` with the coupon correction
        ``cal``, or ``pixel`` with the driver ray ``cal``."""
        p = self.hole(hid)
        if method == "procedure":
            return self.land(self.servo(p, orient), cal) - p
        return self.land(self.servo(p, orient, cal), np.zeros(2)) - p


def pixel_at_true_height(c: TrueCell, hid, orient, ray) -> np.ndarray:
    """The driver pixel's bit error if its offset were scaled by the true ratio of the camera's
    height at the coupon to its height at the hole (what a height measurement per photo could
    give; docs/sweep.md, "what is left")."""
    H_c = c._camera_F(c.servo(c.coupon_press(), orient))[2, 3]
    p, r = c.hole(hid), np.array(ray, float)
    for _ in range(3):
        H_h = c._camera_F(c.servo(p, orient, r))[2, 3]
        r = c.centre_ray + (np.asarray(ray) - c.centre_ray) * (H_c / H_h)
    return c.land(c.servo(p, orient, r), np.zeros(2)) - p


LASER_TO_CAMERA_M = CAMERA_OFFSET[2] - LASER_OFFSET[2]   # the camera's optical centre lies 10 mm nearer the work


def laser_range(c: TrueCell, q):
    """The true laser reading at joint angles q (m along the true beam to the true face plane; the
    coupon's face lies in it: the fixture puts it at the plate's height) and the spot (true {F}, mm)."""
    T = c.X_FW @ fk_flange(c.truth.dh_true, q) @ c.X_TL
    o, d = T[:3, 3], T[:3, 2]
    t = -o[2] / d[2]
    return float(t), (o + t * d)[:2] * 1e3


def on_face(c: TrueCell, spot, margin_mm=2.5) -> bool:
    """The spot lies on the plate's face (inside its edges, clear of every countersink by
    ``margin_mm``) or on the coupon's face: a reading that ranges on the working plane."""
    lay = coupon_layout_F(c.panel)
    x, y = spot
    cp = c.coupon_press("centre")
    if max(abs(x - cp[0]), abs(y - cp[1])) < lay["half"] - margin_mm:
        return True
    if not (margin_mm < x < c.panel.width_mm - margin_mm and margin_mm < y < c.panel.height_mm - margin_mm):
        return False
    return all(np.hypot(x - h.x_mm, y - h.y_mm) > 0.5 * h.countersink_mm + margin_mm for h in c.panel.holes)


def scaled_ray(centre_ray, ray, ratio):
    """The driver pixel moved for a working distance ``ratio`` = D_coupon / D_here (pinhole: a
    point d mm off the optical axis at depth D is seen f d / D px from the principal point; the
    bit lands the same d mm off, so its pixel offset scales by D_coupon / D_here)."""
    return np.asarray(centre_ray, float) + (np.asarray(ray, float) - centre_ray) * ratio


def camera_depth(c: TrueCell, q, p):
    """The true depth of plate point p along the camera's axis at q (m)."""
    pC = np.linalg.inv(c._camera_F(q)) @ np.r_[np.asarray(p) * 1e-3, 0.0, 1.0]
    return float(pC[2])


def pixel_with_laser(c: TrueCell, hid, orient, ray, L_coupon):
    """The driver pixel scaled by the laser's ratio: D = L - 10 mm (the camera 10 mm nearer the
    work than the beam's origin, both axes along the flange's Z) at the coupon's stop and at the
    hole's precise stop. Returns (bit error, laser reading usable at the hole)."""
    p = c.hole(hid)
    q = c.servo(p, orient, ray)
    L_h, spot = laser_range(c, q)
    r = ray
    if L_coupon is not None and on_face(c, spot):
        r = scaled_ray(c.centre_ray, ray, (L_coupon - LASER_TO_CAMERA_M) / (L_h - LASER_TO_CAMERA_M))
    return c.land(c.servo(p, orient, r), np.zeros(2)) - p, on_face(c, spot)


def pixel_at_true_depth(c: TrueCell, hid, orient, ray) -> np.ndarray:
    """As ``pixel_at_true_height`` but with the ratio of the true depths along the camera's axis of
    the point the bit lands on (the mark at the coupon, the hole over the plate): the pinhole's
    own quantity, which a tilted camera makes differ from its height by (offset) x tan(tilt)."""
    qc = c.servo(c.coupon_press(), orient)
    D_c = camera_depth(c, qc, c.land(qc, np.zeros(2)))
    p, r = c.hole(hid), np.array(ray, float)
    for _ in range(3):
        D_h = camera_depth(c, c.servo(p, orient, r), p)
        r = scaled_ray(c.centre_ray, ray, D_c / D_h)
    return c.land(c.servo(p, orient, r), np.zeros(2)) - p


def laser_study(c: TrueCell) -> dict:
    """Over every hole and both orientations: the bit error with the driver pixel as learnt
    (``pixel``), scaled by the true height ratio (``true height``), by the laser's ratio with the
    coupon reading taken at the coupon's own stop of that orientation (``laser``; no correction
    where a spot is off the face), and the laser's height error against the camera's true
    height change (mm), with the tool's tilt off the plate normal (deg)."""
    out = {"pixel": [], "true height": [], "true depth": [], "laser": [], "laser height error": [], "tilt": [], "spot off face": 0,
           "coupon spot on face": {}, "pair height error": []}

    def pair(q):      # the mean of the readings at q and half a turn of J6 later (the J6 axis' foot)
        return 0.5 * (laser_range(c, q)[0] + laser_range(c, flip_j6(q))[0])

    for o in (1, -1):
        ray = c.driver_ray(o)
        qc = c.servo(c.coupon_press(), o)
        Hc = c._camera_F(qc)[2, 3]
        Lc, spot_c = laser_range(c, qc)
        out["coupon spot on face"][o] = bool(on_face(c, spot_c))
        Lc_use = Lc if on_face(c, spot_c) else None
        Pc = pair(qc)
        for h in c.panel.holes:
            p = c.hole(h.id)
            out["pixel"].append(float(np.hypot(*c.bit_error(h.id, o, "pixel", ray))))
            out["true height"].append(float(np.hypot(*pixel_at_true_height(c, h.id, o, ray))))
            out["true depth"].append(float(np.hypot(*pixel_at_true_depth(c, h.id, o, ray))))
            e, ok = pixel_with_laser(c, h.id, o, ray, Lc_use)
            out["laser"].append(float(np.hypot(*e)))
            out["spot off face"] += int(not ok)
            q = c.servo(p, o, ray)
            Hh = c._camera_F(q)[2, 3]
            out["laser height error"].append(float(((laser_range(c, q)[0] - Lc) - (Hh - Hc)) * 1e3))
            out["pair height error"].append(float(((pair(q) - Pc) - (Hh - Hc)) * 1e3))
            Tf = c.X_FW @ fk_flange(c.truth.dh_true, q)
            out["tilt"].append(float(np.degrees(np.arccos(min(1.0, -Tf[2, 2])))))
    return out


def framing_estimate(report_json) -> RigidTransform:
    return RigidTransform(np.array(json.load(open(report_json))["framing"]["X_WF"]))



def framing_only(seed: int, out: str) -> str:
    """Run the cell through its framing only (the sweep's ``run_config``, the nine-point step
    replaced by a stop): its report.json holds the controller's frame estimate."""
    from pathlib import Path

    import cell.program as program
    from cell.controller import Wait
    from cell.steps.base import ProgramError

    def stop(b, saved=None):
        yield Wait(1.0)                      # the framing record reaches the log first
        raise ProgramError("framing only (tests/servo_truth.py)")

    program.nine_point_calibration = stop
    base = load_scenario("fast")
    cfg = sweep.population_configs(1, seed, 8.0, (5.0, 2.0))[0]
    d = Path(out) / f"cell{seed}"
    sweep.run_config(base, cfg, d, sweep.working_poses(base), sweep.base_arm_errors(base), 4)
    return str(d / "report.json")


def plate_errors(c: TrueCell) -> dict:
    """Bit error (mm) at every hole in both camera orientations: the coupon correction
    (``procedure``), the two-coupon line in x (``map``, ``cell.steps.offset.offset_at``), the
    driver pixel (``pixel``)."""
    from cell.steps.base import offset_at

    err = {"procedure": [], "map": [], "pixel": []}
    for o in (1, -1):
        near, far = c.coupon_correction(o), c.coupon_correction(o, key="far_press")
        M = {"x_mm": (c.coupon_press()[0], c.coupon_press("far_press")[0]), o: (near, far)}
        ray = c.driver_ray(o)
        for h in c.panel.holes:
            p = c.hole(h.id)
            err["procedure"].append(float(np.hypot(*c.bit_error(h.id, o, "procedure", near))))
            err["map"].append(float(np.hypot(*c.bit_error(h.id, o, "procedure", offset_at(M, o, p[0])))))
            err["pixel"].append(float(np.hypot(*c.bit_error(h.id, o, "pixel", ray))))
    return err


# ------------------------------------------------------------------ tilt and height (the oracle)

def _rotvec(R):
    return np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0


def _nominal_move(c: TrueCell, q, T_target):
    """Joint angles that put the nominal camera frame at T_target (Gauss-Newton on the nominal
    model's numeric Jacobian, from q): a small commanded tilt or lift, as the controller would."""
    qq = np.array(q, float)
    for _ in range(8):
        T = c.kin.tool_pose_W("camera_optical", qq)
        err = np.r_[T_target[:3, 3] - T[:3, 3], _rotvec(T_target[:3, :3] @ T[:3, :3].T)]
        if np.abs(err).max() < 1e-12:
            break
        J = np.zeros((6, 6))
        for i in range(6):
            d = np.zeros(6)
            d[i] = 1e-7
            T2 = c.kin.tool_pose_W("camera_optical", qq + d)
            J[:, i] = np.r_[T2[:3, 3] - T[:3, 3], _rotvec(T2[:3, :3] @ T[:3, :3].T)] / 1e-7
        qq = qq + np.linalg.solve(J, err)
    return qq


def camera_attitude(c: TrueCell, q) -> np.ndarray:
    """The camera's true attitude to the plate: its axis' tilt off the normal (x, y, rad) and its
    height (in units of the 150 mm working distance)."""
    T = c._camera_F(q)
    z = T[:3, 2]
    return np.r_[z[:2] / abs(z[2]), T[2, 3] * 1e3 / (WD * 1e3)]


def attitude_gain(c: TrueCell, q_c, ray_c, tilt_rad=np.radians(0.5), lift_m=0.002, attitude=None) -> np.ndarray:
    """K (2 x 3): the driver ray's change per change of the camera's attitude, identified at the
    coupon stop q_c as the controller could: presses from the stop tilted +-tilt_rad about the
    camera's x and y axes and lifted +-lift_m along its axis (nominal moves), each mark looked at.
    ``attitude``: another parametrisation (c, q) -> 3-vector (tests/servo_attitude.py's)."""
    camera_attitude_ = camera_attitude if attitude is None else attitude
    T0 = c.kin.tool_pose_W("camera_optical", q_c)
    a_c = camera_attitude_(c, q_c)
    dA, dR = [], []
    for k in range(3):
        for s in (1.0, -1.0):
            T = T0.copy()
            if k < 2:
                a = s * tilt_rad
                ca, sa = np.cos(a), np.sin(a)
                Rk = (np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]]) if k == 0 else
                      np.array([[ca, 0, sa], [0, 1, 0], [-sa, 0, ca]]))
                T[:3, :3] = T0[:3, :3] @ Rk
            else:
                T[:3, 3] = T0[:3, 3] + T0[:3, 2] * s * lift_m
            q2 = _nominal_move(c, q_c, T)
            dR.append(c.ray_to(q2, c.land(q2, np.zeros(2)))[:2] - ray_c[:2])
            dA.append(camera_attitude_(c, q2) - a_c)
    return np.linalg.lstsq(np.array(dA), np.array(dR), rcond=None)[0].T


def attitude_oracle(c: TrueCell) -> dict:
    """Bit error (mm) at every hole, both orientations: the driver pixel as learnt (``pixel``)
    and moved by K (attitude at the hole - attitude at the coupon) with the *true* attitudes
    (``attitude-corrected``: what a sensor of the tool's tilt and height per hole would give),
    with the attitude changes themselves (deg, mm)."""
    out = {"pixel": [], "attitude-corrected": [], "tilt change deg": [], "height change mm": []}
    for o in (1, -1):
        q_c = c.servo(c.coupon_press(), o)
        ray_c = c.ray_to(q_c, c.land(q_c, np.zeros(2)))
        a_c = camera_attitude(c, q_c)
        K = attitude_gain(c, q_c, ray_c)
        for h in c.panel.holes:
            p = c.hole(h.id)
            out["pixel"].append(float(np.hypot(*c.bit_error(h.id, o, "pixel", ray_c))))
            r, a = ray_c.copy(), a_c
            for _ in range(4):
                a = camera_attitude(c, c.servo(p, o, r))
                r = ray_c.copy()
                r[:2] = ray_c[:2] + K @ (a - a_c)
            out["attitude-corrected"].append(float(np.hypot(*(c.land(c.servo(p, o, r), np.zeros(2)) - p))))
            out["tilt change deg"].append(float(np.degrees(np.hypot(*(a - a_c)[:2]))))
            out["height change mm"].append(float(abs(a[2] - a_c[2]) * WD * 1e3))
    return out


if __name__ == "__main__":
    # python tests/servo_truth.py SEED [REPORT_JSON] [--height | --laser | --attitude]: without a report the cell is
    # framed first (a framing-only run into out/servo_truth/cellSEED)
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    seed = int(args[0])
    rep = args[1] if len(args) > 1 else framing_only(seed, "out/servo_truth")
    c = TrueCell(seed, framing_estimate(rep))
    e = plate_errors(c)
    if "--height" in sys.argv:
        e["pixel at the true height"] = [float(np.hypot(*pixel_at_true_height(c, h.id, o, c.driver_ray(o))))
                                         for o in (1, -1) for h in c.panel.holes]
    if "--attitude" in sys.argv:
        s = attitude_oracle(c)
        print(f"seed {seed} ({c.arm_mm:.2f} mm): " + "  ".join(f"{m} max {max(v):.3f} mean {np.mean(v):.3f}"
                                                              for m, v in s.items()))
        sys.exit(0)
    if "--laser" in sys.argv:
        s = laser_study(c)
        print(f"seed {seed} ({c.arm_mm:.2f} mm): " + "  ".join(f"{m} max {max(s[m]):.3f} mean {np.mean(s[m]):.3f}"
                                                              for m in ("pixel", "true height", "true depth", "laser")) + " mm")
        he, pe = np.abs(s["laser height error"]), np.abs(s["pair height error"])
        print(f"  laser height change error vs the camera's: max {he.max():.3f} mean {he.mean():.3f} mm (pair of "
              f"readings half a turn apart: max {pe.max():.3f} mean {pe.mean():.3f} mm); tool tilt "
              f"{min(s['tilt']):.2f}-{max(s['tilt']):.2f} deg; hole spots off the face {s['spot off face']} of "
              f"{len(s['tilt'])}; coupon spot on a face: {s['coupon spot on face']}")
        sys.exit(0)
    print(f"seed {seed} ({c.arm_mm:.2f} mm): " + "  ".join(f"{m} max {max(v):.3f} mean {np.mean(v):.3f}"
                                                          for m, v in e.items()) + " mm")
