"""The screw program the cell controller runs: the paper's process, step by step.

1. Three-point framing with the laser (section 2.2.1): three readings level the plate and fix
   its height; laser edge probes find the a-b edge and the x = 0 edge; a is their corner, b a
   point on the a-b edge, c a point of the face far from both; ``three_point_frame(a, b, c)``.
   Every point comes from the *nominal* model's flange pose, as on a real controller.
2. Nine-point calibration (2.2.2): the camera visits a 3 x 3 grid over the coupon's marker;
   marker pixels against camera positions give the pixel -> {F} affine (or a saved one).
3. Offset calibration: the camera and driver axes are opposite about joint 6, so the "offset
   move" is a half turn of J6 that leaves joints 1-5, and with them the arm's absolute error,
   untouched. The bit presses a mark on the coupon after a half turn; the camera, turned back,
   measures where the mark is: that residual (tool geometry) is the offset correction.
4. The plan (``planning.plan_job``): photos, photo order, screw order.
5. Per photo: the photo, registration of its constellation to the drawing (never "the hole
   nearest the centre", the paper's Fig. 1 failure), then per hole approximate positioning,
   precise positioning by Eq. 10 until the measured error is below tolerance, the offset
   move, slide, tightening and the observer's verdict; a failed screw is reversed out.

The program yields actions (``cell.controller``) and receives their results. It emits one
record per finished hole on ``controller.events``; truth is never read here.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from models.arm import UR5E_DH, UR5E_LIMITS, fk_flange
from models.end_effector import LASER_NOMINAL_RANGE, WORKING_DISTANCE, tool_frame_offsets
from models.panel import Panel
from perception.calibration import eq10_displacement, nine_point_affine, three_point_frame
from perception.holes import detect_holes
from perception.marker import MarkerNotFoundError, find_dot_center, find_marker_center
from perception.registration import register_constellation, target_identity_check

from .controller import Emit, LaserReading, Move, Photo, Probe, Reverse, Slide, Tighten, Wait

MARK_DISC_MM = 0.8
OFFSET_PRESSES = 4           # marks per camera orientation in the offset calibration
MARK_SPACING_MM = 8.0        # between marks on the coupon
EDGE_BRACKET_MM = 7.0        # edge probes start +- this around the drawing's edge ...
EDGE_SEARCH_MM = 21.0        # ... and widen in bracket steps up to this (arm + placement error)
EDGE_RESOLUTION_MM = 0.01
PLANE_INSET_MM = 12.0
LASER_CLEARANCE_MM = 2.5     # probe points keep this far from any countersink
FACE_BAND_M = 1.5e-3         # a laser return within this of the levelled face is "on the face" (the
                             # nominal model's height error varies by tenths of a mm over the plate)


@dataclass
class Knowledge:
    """What the controller has learnt about the cell (all from its own sensors)."""
    X_WF: object = None               # estimated workpiece frame (RigidTransform)
    framing: dict = field(default_factory=dict)
    affine: object = None             # perception.calibration.AffineCalibration
    offset_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))   # driver lands here, rel. camera axis
    offset_flipped_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))   # the same, camera half-turned
    offset_check_mm: float = float("nan")
    plan: object = None
    coupon_shift_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))   # coupon seen vs drawn
    cal_q_centre: object = None                        # camera over the marker (nine-point centre)
    cal_pixels: list = field(default_factory=list)     # the nine-point data, kept to save and refit
    cal_points: list = field(default_factory=list)


class ProgramError(RuntimeError):
    """The program cannot go on (a calibration step failed): the run stops with this reason."""


def flip_j6(q) -> np.ndarray:
    """The offset move: joint 6 half a turn, in the direction that keeps it nearer zero."""
    q = np.array(q, float)
    up, down = q[5] + math.pi, q[5] - math.pi
    q[5] = up if (abs(up) < abs(down) and up <= UR5E_LIMITS.upper[5]) or down < UR5E_LIMITS.lower[5] else down
    return q


class CellProgram:
    def __init__(self, scenario, panel: Panel, X_WF_prior, image_size, fx_px: float, templates_sizes=(),
                 skip_holes=(), saved_calibration=None, log=None):
        self.sc = scenario
        self.panel = panel
        self.X_WF_prior = X_WF_prior
        self.rows, self.cols = image_size
        self.centre = ((self.rows - 1) / 2.0, (self.cols - 1) / 2.0)
        self.mm_per_px_nominal = WORKING_DISTANCE * 1e3 / fx_px
        self.skip = set(skip_holes)
        self.saved = saved_calibration
        self.k = Knowledge()
        self.log = log or (lambda *a: None)
        self._solvers = {}
        self.offsets = tool_frame_offsets()
        self.laser_dropouts = 0          # single readings without a return, recovered by a re-read
        self.dropped_frames = 0          # black frames, recognised and retaken
        self.notes = []                  # what happened to the current hole besides the plan
        # +1: camera in its calibrated orientation; -1: half a turn of J6 away. After each screw
        # the tool stays where the offset move left it, so holes alternate (one half turn per
        # hole instead of two)
        self.orient = 1
        self.size_m = (panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3)

    # ------------------------------------------------------------------ models
    def solver(self, X_WF):
        from planning.ik import StopIk

        key = np.round(X_WF.GetAsMatrix4(), 12).tobytes()
        if key not in self._solvers:
            self._solvers[key] = StopIk(X_WF=X_WF, plate_size_m=self.size_m)
        return self._solvers[key]

    def tool_pose_W(self, frame, q) -> np.ndarray:
        """4x4 pose of a tool frame by the nominal model (what the controller believes)."""
        return fk_flange(UR5E_DH, q) @ self.offsets[frame]

    def camera_target_for(self, frame, p_F_mm, height_m):
        """The camera stop (point in {F} mm, height m) that puts another tool frame with the
        camera's orientation (tool X = X_F, tool Y = -Y_F, tool Z = -Z_F) over p at height."""
        d = self.offsets["camera_optical"][:3, 3] - self.offsets[frame][:3, 3]   # in the tool frame
        p = np.asarray(p_F_mm, float) + np.array([d[0], -d[1]]) * 1e3
        return tuple(p), height_m - d[2]

    def shift_q(self, q, frame, d_F_mm, X_WF):
        """Joint angles that move ``frame`` by d (mm, in the plate plane) with its orientation
        kept: Gauss-Newton on the nominal FK (a sub-millimetre correction)."""
        q = np.array(q, float)
        T0 = self.tool_pose_W(frame, q)
        R_WF = X_WF.rotation().matrix()
        p_goal = T0[:3, 3] + R_WF @ np.r_[np.asarray(d_F_mm, float) * 1e-3, 0.0]
        R_goal = T0[:3, :3]
        for _ in range(4):
            T = self.tool_pose_W(frame, q)
            r = _pose_error(T, p_goal, R_goal)
            if np.linalg.norm(r) < 1e-11:
                break
            J = np.empty((6, 6))
            for i in range(6):
                dq = np.zeros(6)
                dq[i] = 1e-7
                J[:, i] = (_pose_error(self.tool_pose_W(frame, q + dq), p_goal, R_goal) - r) / 1e-7
            q = q - np.linalg.solve(J, r)
        return q

    # ------------------------------------------------------------------ program
    def run(self, controller):
        t_wall0 = time.perf_counter()
        solver0 = self.solver(self.X_WF_prior)
        q_home = solver0.camera((self.panel.width_mm / 2, self.panel.height_mm / 2)).q
        yield Move(q_home, label="home")
        yield from self.three_point_framing(q_home)
        yield Emit({"type": "framing", **self.k.framing})
        yield from self.nine_point_calibration()
        yield from self.offset_calibration()
        yield Emit({"type": "calibration", "affine": self.k.affine.to_json(), "offset_mm": self.k.offset_mm.tolist(),
                    "offset_flipped_mm": self.k.offset_flipped_mm.tolist(), "offset_check_mm": self.k.offset_check_mm})
        plan = self.make_plan()
        yield Emit({"type": "plan", "photos": [{"center_mm": list(p.center_mm), "holes": list(p.hole_ids),
                                                 "ambiguity": float(p.ambiguity)} for p in plan.photos],
                    "photo_order": list(map(int, plan.photo_order)), "sequence": list(plan.sequence),
                    "cycle_time_s": plan.cycle_time_s, "baseline_cycle_time_s": plan.baseline_cycle_time_s,
                    "photos_lower_bound": plan.photos_lower_bound, "optimal": plan.optimal})
        order = {h: i for i, h in enumerate(plan.sequence)}
        chosen = [h for h in plan.sequence if not self.sc.holes or h in set(self.sc.holes)]
        limit = self.sc.max_holes or len(chosen)
        todo = [h for h in chosen[:limit] if h not in self.skip]
        for pi in plan.photo_order:
            photo = plan.photos[pi]
            members = sorted((h for h in photo.hole_ids if h in todo), key=order.get)
            if not members:
                continue
            yield from self.work_photo(pi, photo, members)
        yield Emit({"type": "done", "wall_s": time.perf_counter() - t_wall0})

    # ------------------------------------------------------------------ 1. three-point framing
    def _clear_mask(self, P, margin_mm=LASER_CLEARANCE_MM):
        """For points P (N x 2, mm in {F}): True where every countersink is > margin away."""
        P = np.asarray(P, float).reshape(-1, 2)
        ok = np.ones(len(P), bool)
        for (hx, hy), h in zip(self.panel.xy(), self.panel.holes):
            ok &= np.hypot(P[:, 0] - hx, P[:, 1] - hy) - 0.5 * h.countersink_mm > margin_mm
        return ok

    def _probe_point(self, target, search, along):
        """The point nearest ``target``, moved along axis ``along`` (0: x, 1: y) within +-30 % of
        the plate, whose neighbourhood (``search`` offsets) is hole-free."""
        extent = (self.panel.width_mm, self.panel.height_mm)[along]
        search = np.asarray(search, float).reshape(-1, 2)
        for d in sorted(np.arange(-0.3 * extent, 0.3 * extent, 2.0), key=abs):
            p = np.asarray(target, float).copy()
            p[along] += d
            if 0 < p[along] < extent and self._clear_mask(p + search).all():
                return p
        raise ProgramError(f"no hole-free laser probe point near {target}")

    def _clear_point_near(self, target, inset_mm=4.0):
        """The point of the face nearest ``target`` that is clear of every countersink."""
        W, H = self.panel.width_mm, self.panel.height_mm
        gx, gy = np.meshgrid(np.arange(inset_mm, W - inset_mm + 0.01, 0.5), np.arange(inset_mm, H - inset_mm + 0.01, 0.5))
        P = np.column_stack([gx.ravel(), gy.ravel()])
        P = P[self._clear_mask(P)]
        if not len(P):
            raise ProgramError("no hole-free point on the plate face for the laser")
        return P[int(np.argmin(np.hypot(P[:, 0] - target[0], P[:, 1] - target[1])))]

    def _laser_at(self, solver, p_F_mm, q_seed):
        """Move the laser over p (prior {F} mm), read it; returns (hit point in world or None, reading)."""
        res = solver.solve("camera_optical", *self.camera_target_for("laser_beam", p_F_mm, LASER_NOMINAL_RANGE), q_seed)
        yield Move(res.q, settle_s=0.05, label="laser")
        r = yield LaserReading()
        if r <= 0:   # no return: read again, a real sensor drops single readings
            r = yield LaserReading()
            if r <= 0:
                return None, res.q
            self.laser_dropouts += 1
        T = self.tool_pose_W("laser_beam", res.q)
        return T[:3, 3] + r * T[:3, 2], res.q

    def three_point_framing(self, q):
        from pydrake.math import RigidTransform, RotationMatrix

        W, H = self.panel.width_mm, self.panel.height_mm
        sigma = self.sc.laser.noise_sigma_mm * 1e-3
        X = self.X_WF_prior
        ins = PLANE_INSET_MM
        plane_pts = [self._clear_point_near(p) for p in ((ins + 8, ins), (W - ins - 8, ins), (W / 2, H - ins))]
        readings = []
        for it in range(4):
            solver = self.solver(X)
            P = []
            for p in plane_pts:
                hit, q = yield from self._laser_at(solver, p, q)
                if hit is None:
                    raise ProgramError(f"three-point framing: no laser return at {p} mm")
                P.append(hit)
            P = np.array(P)
            n = np.cross(P[1] - P[0], P[2] - P[0])
            n /= np.linalg.norm(n) * np.sign(n[2])
            # heights of the three points along the prior's normal: "consistent readings"
            z = [float((X.inverse() @ p)[2]) for p in P]
            readings.append(z)
            spread = max(z) - min(z)
            # level the frame on the measured plane and set its height; repeat until consistent
            R_old = X.rotation().matrix()
            axis = np.cross(R_old[:, 2], n)
            ang = math.asin(min(1.0, np.linalg.norm(axis)))
            R = R_old if ang < 1e-9 else _axis_angle(axis / np.linalg.norm(axis), ang) @ R_old
            origin = X.translation() + n * float(np.dot(P.mean(axis=0) - X.translation(), n))
            X = RigidTransform(RotationMatrix(R), origin)
            if spread <= 4 * sigma and it > 0:
                break
        solver = self.solver(X)
        # edge probes: bisection on laser return / no return across the a-b edge and the x = 0 edge.
        # The probe line must be clear of holes from EDGE_SEARCH_MM outside the edge to a few mm
        # inside it (less on panels whose holes come close to the edge).
        e_pts = []
        for target, axis in (((0.2 * W, 0.0), 1), ((0.8 * W, 0.0), 1), ((0.0, 0.5 * H), 0)):
            p0 = None
            for inner in (EDGE_BRACKET_MM, 5.0, 3.5):
                span = np.arange(-EDGE_SEARCH_MM, inner + 0.01, 0.5)
                search = [np.array([0.0, s]) if axis == 1 else np.array([s, 0.0]) for s in span]
                try:
                    p0 = self._probe_point(target, search, along=1 - axis)
                    break
                except ProgramError:
                    continue
            if p0 is None:
                raise ProgramError(f"no hole-free laser probe line across the edge near {target} mm")
            edge, q = yield from self._find_edge(solver, p0, axis, q, inner)
            e_pts.append(edge)
        e1, e2, e3 = e_pts
        d = e2 - e1
        d -= n * np.dot(d, n)
        d /= np.linalg.norm(d)
        a = e1 + np.dot(e3 - e1, d) * d
        b = e2
        c = P[2]
        X_est = three_point_frame(a, b, c)
        self.k.X_WF = X_est
        self.k.framing = {"laser_dropouts_recovered": self.laser_dropouts, "a_W": a.tolist(), "b_W": b.tolist(), "c_W": c.tolist(), "level_iterations": len(readings),
                          "height_spread_mm": [float((max(z) - min(z)) * 1e3) for z in readings],
                          "X_WF": X_est.GetAsMatrix4().tolist()}
        return q

    def _on_face(self, solver, hit):
        """A return from the working face (not the plate's side, grazed at the edge)."""
        return hit is not None and abs((solver.X_WF.inverse() @ hit)[2]) < FACE_BAND_M

    def _find_edge(self, solver, p0, axis, q, inner_mm=EDGE_BRACKET_MM):
        """Bisection across an edge (``axis`` 1: the y = 0 edge, 0: the x = 0 edge) by laser
        return from the face (on the plate) / no return or a return from below the face (off
        it, or grazing its side). Returns the last on-face hit point."""
        def probe(s):
            p = p0.copy()
            p[axis] = s
            hit, q2 = yield from self._laser_at(solver, p, q_box[0])
            q_box[0] = q2
            return hit if self._on_face(solver, hit) else None

        q_box = [q]
        # bracket the edge: inwards (as far as the probe line is clear of holes) until the face
        # answers, then outwards in bracket steps until it does not
        inside = inner_mm
        hit_in = yield from probe(inside)
        steps = []
        for s in np.arange(inner_mm + EDGE_BRACKET_MM, EDGE_SEARCH_MM + 0.01, EDGE_BRACKET_MM):
            p = p0.copy()
            p[axis] = s
            if self._clear_mask(p)[0]:
                steps.append(s)
        while hit_in is None and steps:
            inside = steps.pop(0)
            hit_in = yield from probe(inside)
        outside = -EDGE_BRACKET_MM
        hit_out = yield from probe(outside)
        while hit_out is not None and outside > -EDGE_SEARCH_MM:
            inside, hit_in = outside, hit_out
            outside -= EDGE_BRACKET_MM
            hit_out = yield from probe(outside)
        if hit_in is None or hit_out is not None:
            raise ProgramError(f"edge probe: no plate edge within +-{EDGE_SEARCH_MM} mm of {p0} mm (check the plate placement)")
        q = q_box[0]
        while inside - outside > EDGE_RESOLUTION_MM:
            mid = 0.5 * (inside + outside)
            p = p0.copy()
            p[axis] = mid
            hit, q = yield from self._laser_at(solver, p, q)
            if self._on_face(solver, hit):
                inside, hit_in = mid, hit
            else:
                outside = mid
        # the edge lies between the last return and the first no-return: step half the gap out
        X = solver.X_WF.rotation().matrix()
        step = np.zeros(3)
        step[axis] = -0.5 * (inside - outside) * 1e-3
        return hit_in + X @ step, q

    # ------------------------------------------------------------------ 2. nine-point calibration
    def coupon_F(self, key):
        """A coupon point (drawing of the fixture, nominal {F}) in the estimated {F}."""
        from .station import coupon_layout_F

        p_nom = np.r_[coupon_layout_F(self.panel)[key] * 1e-3, 0.0]
        p = self.k.X_WF.inverse() @ (self.X_WF_prior @ p_nom)
        # once the marker has been seen, the whole coupon is where the marker was found
        return p[:2] * 1e3 + self.k.coupon_shift_mm

    def nine_point_calibration(self):
        if self.saved is not None:
            self.k.affine = self.saved
            return
        solver = self.solver(self.k.X_WF)
        m = self.coupon_F("marker")
        fov = np.array([self.cols, self.rows]) * self.mm_per_px_nominal
        # first find the marker from above it: the coupon sits on the table, not on the plate,
        # so the arm's whole absolute error is between where it is drawn and where it is seen.
        # The nominal affine of the camera mounting (columns along X_F, rows along -Y_F) is
        # enough to centre the grid on it.
        s = self.mm_per_px_nominal
        A0 = np.array([[0.0, -s, 0.0], [s, 0.0, 0.0]])
        q = solver.camera(tuple(m)).q
        yield Move(q, label="nine-point")
        img = yield from self.photo("nine-point")
        rc = self.find_dot(img, 6.0, f"nine-point calibration, camera at {m.round(2)} mm")
        m_seen = m + eq10_displacement(A0, rc[0], rc[1], (self.rows, self.cols))
        self.k.coupon_shift_mm = m_seen - m
        m = m_seen
        pixels, points = [], []
        for oy in (-0.36, 0.0, 0.36):
            for ox in (-0.38, 0.0, 0.38):
                c = m + np.array([ox, oy]) * fov
                q = solver.camera(tuple(c), q).q
                yield Move(q, label="nine-point")
                img = yield from self.photo("nine-point")
                rc = self.find_dot(img, 6.0, f"nine-point calibration, camera at {c.round(2)} mm")
                pixels.append(rc)
                points.append(c)
                if ox == 0.0 and oy == 0.0:
                    self.k.cal_q_centre = np.array(q)
        self.k.affine = nine_point_affine(np.array(pixels), np.array(points))
        self.k.cal_pixels, self.k.cal_points = [list(map(float, p)) for p in pixels], [list(map(float, p)) for p in points]

    def _A(self):
        """The pixel -> {F} affine for the camera's current orientation: turned half a turn,
        the image is rotated by pi, so the linear part changes sign."""
        A = np.array(self.k.affine.matrix, float)
        A[:, :2] *= self.orient
        return A

    def camera_q(self, solver, p_F_mm, q_seed=None, orient=None):
        """Camera over p (prior-free IK on the nominal model) in the given orientation. The
        half-turned camera pose is the driver-over-p pose turned back by J6."""
        o = self.orient if orient is None else orient
        if o > 0:
            return solver.camera(tuple(p_F_mm), q_seed).q
        seed = None if q_seed is None else flip_j6(q_seed)
        return flip_j6(solver.solve("camera_optical", *self.camera_target_for("driver_axis", p_F_mm, 0.0), seed).q)

    def offset_for(self, orient):
        return self.k.offset_mm if orient > 0 else self.k.offset_flipped_mm

    def find_dot(self, img, disc_mm, what, search=None):
        """Sub-pixel centre of a dark disc: the 6 mm printed marker (edge fit) or a 0.8 mm
        pressed mark (weighted centroid)."""
        try:
            if disc_mm < 2.0:
                return find_dot_center(img, 0.5 * disc_mm / self.mm_per_px_nominal, search)
            return find_marker_center(img, self.mm_per_px_nominal, disc_mm=disc_mm)
        except MarkerNotFoundError:
            raise ProgramError(f"{what}: no dark {disc_mm} mm disc found in the frame") from None

    def measured_offset(self, img, disc_mm):
        """Eq. 10 move (mm) that would centre a dark dot seen in ``img``."""
        half = 3.0 / self.mm_per_px_nominal     # the mark lands within the tool's build tolerance
        rc = self.find_dot(img, disc_mm, "offset calibration", search=(self.centre[0], self.centre[1], half))
        return eq10_displacement(self._A(), rc[0], rc[1], (self.rows, self.cols)), rc

    # ------------------------------------------------------------------ 3. offset calibration
    def press_mark(self, solver, p_F, correction_mm):
        q_c = self.camera_q(solver, p_F)
        yield Move(q_c, label="offset")
        q_d = flip_j6(q_c)
        if np.any(correction_mm):
            q_d = self.shift_q(q_d, "driver_axis", -np.asarray(correction_mm), self.k.X_WF)
        yield Move(q_d, label="offset")
        yield Slide(True)
        yield Wait(0.15)     # dwell: the bit rests on the coupon
        yield Slide(False)
        yield Move(q_c, label="offset")
        return q_c

    def offset_calibration(self):
        """Mark-and-look, in both camera orientations (the offset move is a J6 half turn from
        either): press a mark, turn back, measure it. Every approach scatters by the arm's
        repeatability, so OFFSET_PRESSES marks are pressed per orientation, each with the
        correction learnt so far (it must land on the servo pixel; what it misses by refines the
        estimate), and the estimates are averaged. ``offset_check_mm`` is the largest miss of a
        corrected press."""
        if self.sc.calibration.offset == "nominal":
            return
        solver = self.solver(self.k.X_WF)
        p = self.coupon_F("press")
        misses = []
        for orient, row in ((1, 0.0), (-1, MARK_SPACING_MM)):
            self.orient = orient
            estimates = []
            for k in range(OFFSET_PRESSES):
                spot = p + np.array([MARK_SPACING_MM * (k - (OFFSET_PRESSES - 1) / 2), row])
                correction = np.mean(estimates, axis=0) if estimates else np.zeros(2)
                yield from self.press_mark(solver, spot, correction)
                img = yield from self.photo("offset")
                # the first mark of an orientation lands within the tool's build tolerance
                # (a few mm when the last link's twist is off); later ones on the servo pixel
                half = (0.75 * MARK_SPACING_MM if not estimates else 1.5) / self.mm_per_px_nominal
                rc = self.find_dot(img, MARK_DISC_MM, "offset calibration", search=(self.centre[0], self.centre[1], half))
                miss = eq10_displacement(self._A(), rc[0], rc[1], (self.rows, self.cols))
                if estimates:
                    misses.append(float(np.hypot(*miss)))
                estimates.append(correction + miss)
            if orient > 0:
                self.k.offset_mm = np.mean(estimates, axis=0)
            else:
                self.k.offset_flipped_mm = np.mean(estimates, axis=0)
        self.orient = 1
        self.k.offset_check_mm = max(misses) if misses else float("nan")

    def _nearest_dot(self, img):
        """Eq. 10 offset of the mark near the image centre (the first mark is 4 mm away)."""
        half = 1.5 / self.mm_per_px_nominal
        rc = self.find_dot(img, MARK_DISC_MM, "offset check", search=(self.centre[0], self.centre[1], half))
        return eq10_displacement(self._A(), rc[0], rc[1], (self.rows, self.cols))

    # ------------------------------------------------------------------ 4. plan
    def make_plan(self):
        from planning.job import plan_job
        from planning.sequence import Feeder

        fov = (self.cols * self.mm_per_px_nominal, self.rows * self.mm_per_px_nominal)
        sd = self.sc.screwdriver
        feeder = None
        if sd.feed == "presenter":
            feeder = Feeder("presenter", {f.size: tuple(f.position_mm) for f in sd.feeders})
        self.k.plan = plan_job(self.panel, X_WF=self.k.X_WF, fov_mm=fov, margin_mm=self.sc.fov_margin_mm, feeder=feeder)
        return self.k.plan

    # ------------------------------------------------------------------ 5. photos and holes
    def predicted_px(self, camera_F_mm, holes):
        """Where the drawing puts ``holes`` in a frame taken with the camera over ``camera_F_mm``
        (inverse of Eq. 10: u = u_c - A^-1 (p - c))."""
        A = self._A()[:, :2]
        P = np.array([[h.x_mm, h.y_mm] for h in holes], float).reshape(-1, 2)
        return np.asarray(self.centre)[None, :] - (np.linalg.solve(A, (P - np.asarray(camera_F_mm)[None, :]).T)).T

    def in_view(self, camera_F_mm, bound_mm):
        fov = np.array([self.cols, self.rows]) * self.mm_per_px_nominal
        half = 0.5 * fov.max() + bound_mm
        return [h for h in self.panel.holes if abs(h.x_mm - camera_F_mm[0]) < half and abs(h.y_mm - camera_F_mm[1]) < half]

    def photo(self, label=""):
        """A frame; a dropped (black) one is recognised and retaken once, with a note."""
        img = yield Photo(label)
        if img.max() == 0:
            self.notes.append(f"camera frame dropped{' (' + label + ')' if label else ''}: retaken")
            self.dropped_frames += 1
            self.log("camera frame dropped: retaking")
            img = yield Photo(label)
        return img

    def look(self, camera_F_mm, bound_mm, correction=None):
        """Photograph and register. Retakes a dropped (black) frame once. ``correction`` (mm in
        {F}) is what an earlier photo found the drawing to be off by here, so ``bound_mm`` bounds
        only what is still unknown. Returns (detections, registration, holes in view)."""
        img = yield from self.photo()
        holes = self.in_view(camera_F_mm, bound_mm)
        dets = detect_holes(img, self.mm_per_px_nominal)
        shift = np.zeros(2) if correction is None else np.asarray(correction, float)
        pred = self.predicted_px(np.asarray(camera_F_mm) - shift, holes)
        reg = register_constellation(dets, holes, pred, self.mm_per_px_nominal, (self.rows, self.cols), max_offset_mm=bound_mm)
        return dets, reg, holes

    def position_of(self, det, camera_F_mm, orient=None):
        """A detection's {F} position by Eq. 10 (the rim centre, which has no parallax), for a
        photo taken in camera orientation ``orient`` (default: the current one)."""
        r, c = det.countersink_row_px, det.countersink_col_px
        if not (np.isfinite(r) and np.isfinite(c)):
            r, c = det.row_px, det.col_px
        A = self._A()
        if orient is not None and orient != self.orient:
            A[:, :2] *= -1
        return np.asarray(camera_F_mm) + eq10_displacement(A, r, c, (self.rows, self.cols))

    def work_photo(self, pi, photo, members):
        solver = self.solver(self.k.X_WF)
        c = np.asarray(photo.center_mm, float)
        self._q = self.camera_q(solver, c, getattr(self, "_q", None))
        yield Move(self._q, label="photo")
        self.notes = []
        dets, reg, holes = yield from self.look(c, bound_mm=7.5)
        carry = [f"sub-area photo {pi}: {n}" for n in self.notes]
        if reg.refused:
            carry.append(f"sub-area photo {pi}: registration refused ({reg.reason}); holes re-centred one by one")
        yield Probe("subarea_photo", {"photo": int(pi), "camera_F_mm": c.tolist()})
        self._photo_orient = self.orient
        for hid in members:
            rec = yield from self.screw_hole(solver, pi, hid, c, dets, reg, carry)
            carry = []
            yield Emit(rec)

    def screw_hole(self, solver, pi, hid, c_photo, dets, reg, carry=()):
        hole = self.panel.hole(hid)
        self.notes = list(carry)
        rec = {"notes": self.notes, "type": "hole", "id": hid, "size": hole.size, "photo": int(pi), "iterations": [],
               "precise_iterations": 0, "result": "failed", "reason": "", "verdict": None, "distances": {},
               "final_measured_mm": None}
        # -- approximate positioning from the sub-area photo
        chk = target_identity_check(reg, hid, dets, self.centre)
        target = None
        if chk.ok:
            target = self.position_of(dets[chk.detection_index], c_photo, self._photo_orient)
            # where the hole would appear if the camera were sent to its drawing coordinates
            rec["approx_error_mm"] = float(np.hypot(*(target - [hole.x_mm, hole.y_mm])))
        else:
            # re-centred photo over where the registration (or the drawing) says the hole is
            guess = np.array([hole.x_mm, hole.y_mm])
            if not reg.refused:
                o = self.orient
                self.orient = self._photo_orient      # the sub-area photo's geometry
                px = reg.correct(self.predicted_px(c_photo, [hole]))[0]
                guess = c_photo + eq10_displacement(self._A(), px[0], px[1], (self.rows, self.cols))
                self.orient = o
            yield Move(self.camera_q(solver, guess, self._q), label="recentre")
            d2, reg2, _ = yield from self.look(guess, bound_mm=7.5)
            chk2 = target_identity_check(reg2, hid, d2, self.centre)
            if not chk2.ok:
                rec["reason"] = f"hole not found: {chk2.reason} (first photo: {chk.reason})"
                return rec
            target = self.position_of(d2[chk2.detection_index], guess)
        # -- precise positioning: photo -> pixel error -> Eq. 10 -> short move. Neighbours are
        # predicted where the drawing puts them, moved by what the target was measured off by.
        drawing_offset = target - np.array([hole.x_mm, hole.y_mm])
        q = self._q
        tol = self.sc.servo.tolerance_mm
        for it in range(self.sc.servo.max_iterations + 1):
            q = self.camera_q(solver, target, q)
            yield Move(q, settle_s=self.sc.servo.settle_s, label="precise")
            dets_p, reg_p, holes_p = yield from self.look(target, bound_mm=2.0, correction=drawing_offset)
            chk = target_identity_check(reg_p, hid, dets_p, self.centre)
            if not chk.ok:
                rec["reason"] = f"precise positioning: {chk.reason}"
                return rec
            # the countersink rim lies in the working face: unlike the bore (1.4-3 mm deeper, and
            # seen down to its floor) it has no parallax when the camera is tilted by the arm's
            # orientation error
            move = self.position_of(dets_p[chk.detection_index], target) - target
            err = float(np.hypot(*move))
            rec["iterations"].append({"measured_mm": err})
            yield Probe("precise_photo", {"hole": hid, "iteration": it})
            if err <= tol:
                break
            if it >= self.sc.servo.target_iterations and err <= self.sc.servo.accept_mm:
                break    # the paper's two corrections are done and the joint accepts this error
            if it == self.sc.servo.max_iterations:
                if err <= self.sc.servo.accept_mm:
                    break    # not below the tolerance, but inside what the joint accepts
                rec["reason"] = f"precise positioning did not converge ({err:.4f} mm after {it} corrections)"
                return rec
            target = target + move
            rec["precise_iterations"] += 1
        rec["final_measured_mm"] = rec["iterations"][-1]["measured_mm"]
        # -- screw feeding (presenter): a trip to the feeder for this size
        if self.sc.screwdriver.feed == "presenter":
            feeders = {f.size: f for f in self.sc.screwdriver.feeders}
            f = feeders.get(hole.size)
            if f is None:
                rec["reason"] = f"no presenter feeder for {hole.size}"
                return rec
            qf = flip_j6(self.camera_q(solver, f.position_mm, q))
            yield Move(qf, label="feeder")
            yield Slide(True)
            yield Slide(False)
            yield Move(q, settle_s=self.sc.servo.settle_s, label="precise")
        # -- offset move: J6 half turn, tool-geometry correction from the offset calibration
        q_d = flip_j6(q)
        off = self.offset_for(self.orient)
        if np.any(off):
            q_d = self.shift_q(q_d, "driver_axis", -off, self.k.X_WF)
        yield Move(q_d, settle_s=0.1, label="offset")
        self._q = q_d
        self.orient = -self.orient        # the camera now looks the other way round: keep it
        yield Slide(True)
        yield Wait(0.1)   # the screw sits in the countersink; let the arm settle from the slide's stop
        yield Probe("tighten", {"hole": hid})
        verdict = yield Tighten(hole.size)
        ok = verdict is not None and getattr(verdict, "label", None) == "ok"
        if not ok:
            yield Reverse()
        yield Slide(False)
        rec["verdict"] = None if verdict is None else verdict.label
        rec["distances"] = {} if verdict is None else {k: float(v) for k, v in verdict.distances.items()}
        rec["curve"] = None if verdict is None else verdict.curve
        rec["result"] = "ok" if ok else "failed"
        if not ok:
            rec["reason"] = "no verdict from the torque observer" if verdict is None else f"tightening judged {verdict.label}: reversed out"
        return rec


def _axis_angle(axis, angle):
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _pose_error(T, p_goal, R_goal):
    R_err = T[:3, :3] @ R_goal.T
    w = 0.5 * np.array([R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0], R_err[1, 0] - R_err[0, 1]])
    return np.r_[T[:3, 3] - p_goal, w]
