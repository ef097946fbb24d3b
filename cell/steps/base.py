"""What every step of the screw program stands on: the controller's config, its knowledge of
the cell, and its *nominal* kinematics and camera geometry.

A step is a generator that yields controller actions (``cell.controller``) and receives their
results. Everything a step needs besides its own logic lives here, so that steps import only
this module and never each other. Every computation is followed by a ``Compute`` action whose
duration comes from the latency model (``cell.latency``): the arm waits for the controller as
it would on the cell, and no decision depends on the wall clock.
"""
from __future__ import annotations

import math

import numpy as np

from models.arm import UR5E_DH, fk_flange
from models.end_effector import tool_frame_offsets
from models.panel import Panel
from perception.calibration import eq10_displacement
from perception.holes import detect_holes
from perception.marker import MarkerNotFoundError, find_dot_center, find_marker_center
from perception.registration import register_constellation

from ..controller import Compute, Move, Photo
from .config import ControllerConfig, FeederConfig, Knowledge  # noqa: F401 (re-exported: one definition)


class ProgramError(RuntimeError):
    """The program cannot go on (a calibration step failed): the run stops with this reason."""


from planning.cycle_time import flip_j6  # noqa: E402,F401 (the offset move; one definition for cell and model)


class Kinematics:
    """The controller's one FK/IK toolbox: the nominal DH forward kinematics of its tool frames
    and ``planning.ik.StopIk`` (one per estimate of the plate frame) for every stop, including
    the small in-plane corrections of the offset move."""

    def __init__(self, plate_size_m):
        self.size_m = tuple(plate_size_m)
        self.offsets = tool_frame_offsets()
        self._solvers = {}

    def solver(self, X_WF):
        from planning.ik import shared_stop_ik

        key = np.round(X_WF.GetAsMatrix4(), 12).tobytes()
        if key not in self._solvers:    # one solver (and IK memo) per exact pose in the process
            self._solvers[key] = shared_stop_ik(X_WF, self.size_m)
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
        """Joint angles that move ``frame`` by d (mm, in the plate plane) with its height and
        orientation kept: a seeded stop of the one IK (a sub-millimetre correction), with joint
        6 kept on the seed's winding. The frame is either in its own stop orientation or, half a
        turn of J6 away, in the camera's (then the camera stop that puts it there is solved)."""
        from planning.ik import R_F_TOOL, STOP_ORIENTATION

        q = np.asarray(q, float)
        T_F = X_WF.inverse().GetAsMatrix4() @ self.tool_pose_W(frame, q)
        p = T_F[:2, 3] * 1e3 + np.asarray(d_F_mm, float)
        solver = self.solver(X_WF)
        if np.abs(T_F[:3, :3] - STOP_ORIENTATION.get(frame, np.zeros((3, 3)))).max() < 1e-3:
            q2 = solver.solve(frame, tuple(p), float(T_F[2, 3]), q).q
        elif np.abs(T_F[:3, :3] - R_F_TOOL).max() < 1e-3:
            q2 = solver.solve("camera_optical", *self.camera_target_for(frame, p, float(T_F[2, 3])), q).q
        else:
            raise ValueError(f"shift_q: {frame} is in neither its stop nor the camera orientation")
        q2 = np.array(q2, float)
        q2[5] = q[5] + (q2[5] - q[5] + math.pi) % (2 * math.pi) - math.pi
        return q2


VERIFY_WARMUP = 4          # corrections verified before any verifying photo is skipped
VERIFY_AUDIT_EVERY = 4     # and every 4th hole verified anyway, so the residuals stay measured
VERIFY_QUANTILE = 0.95     # the residual bound that must be within servo.accept_mm


class ProgramBase:
    """The state every step shares: config, panel, knowledge, kinematics, camera orientation."""

    def __init__(self, config: ControllerConfig, panel: Panel, X_WF_prior, log=None):
        self.cfg = config
        self.panel = panel
        self.X_WF_prior = X_WF_prior
        self.rows, self.cols = config.image_rows, config.image_cols
        self.centre = config.centre_px
        self.mm_per_px_nominal = config.mm_per_px
        self.k = Knowledge()
        self.kin = Kinematics((panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3))
        self.lat = config.latency
        self.log = log or (lambda *a: None)
        self.laser_dropouts = 0          # single readings without a return, recovered by a re-read
        self.dropped_frames = 0          # black frames, recognised and retaken
        self.last_frame = 0              # trigger number of the last frame (joins truth to records)
        self.last_origin = (0, 0)        # full-frame pixel of the last frame's top-left (ROI read-out)
        self.notes = []                  # what happened to the current hole besides the plan
        # +1: camera in its calibrated orientation; -1: half a turn of J6 away. After each screw
        # the tool stays where the offset move left it, so holes alternate (one half turn per
        # hole instead of two)
        self.orient = 1
        self.q = None                    # the last commanded photo / tool pose
        self.compute_s = 0.0             # simulated compute time so far (latency model)
        self.residuals_mm = []           # measured error after one precise correction (verifying photos)
        self.holes_started = 0
        self.tightenings = 0             # Tighten actions so far (the scorer counts spindle starts alike)

    # ------------------------------------------------------------------ servo statistics
    def note_residual(self, err_mm: float):
        """A verifying photo measured this error after one correction."""
        self.residuals_mm.append(float(err_mm))

    def skip_verification(self):
        """The predicted error after this correction, if it is small enough to screw without a
        verifying photo (process ``fast``), else None. The prediction is measured: a Rayleigh
        fit (the residual is a 2-D scatter) to the residuals this run's own verifying photos
        found after one correction; its 95 % bound must be within ``servo.accept_mm``. The
        first holes and every VERIFY_AUDIT_EVERY-th one are verified anyway."""
        if not self.cfg.proc.skip_verify or len(self.residuals_mm) < VERIFY_WARMUP:
            return None
        if self.holes_started % VERIFY_AUDIT_EVERY == 0:
            return None
        r = np.asarray(self.residuals_mm, float)
        sigma = math.sqrt(float(np.mean(r ** 2)) / 2.0)
        bound = sigma * math.sqrt(-2.0 * math.log(1.0 - VERIFY_QUANTILE))
        return bound if bound <= self.cfg.servo_accept_mm else None

    # ------------------------------------------------------------------ compute
    def compute(self, what: str, seconds: float):
        """The controller computes: the arm waits this long (simulated, from the latency model)."""
        if seconds > 0:
            self.compute_s += float(seconds)
            yield Compute(what, float(seconds))

    def ik(self, frame, p_F_mm, height_m, q_seed=None, X_WF=None):
        res = self.kin.solver(self.k.X_WF if X_WF is None else X_WF).solve(frame, tuple(p_F_mm), height_m, q_seed)
        yield from self.compute("ik", self.lat.ik_s)
        return res.q

    def shift_q(self, q, frame, d_F_mm):
        q2 = self.kin.shift_q(q, frame, d_F_mm, self.k.X_WF)
        yield from self.compute("ik", self.lat.ik_s)
        return q2

    def camera_q(self, p_F_mm, q_seed=None, orient=None, X_WF=None):
        """Camera over p (IK on the nominal model) in the given orientation. The half-turned
        camera pose is the driver-over-p pose turned back by J6."""
        from models.end_effector import WORKING_DISTANCE as WD

        o = self.orient if orient is None else orient
        if o > 0:
            return (yield from self.ik("camera_optical", p_F_mm, WD, q_seed, X_WF))
        seed = None if q_seed is None else flip_j6(q_seed)
        q = yield from self.ik("camera_optical", *self.kin.camera_target_for("driver_axis", p_F_mm, 0.0), seed, X_WF)
        return flip_j6(q)

    # ------------------------------------------------------------------ camera
    def A(self):
        """The pixel -> {F} affine for the camera's current orientation: turned half a turn,
        the image is rotated by pi, so the linear part changes sign."""
        A = np.array(self.k.affine.matrix, float)
        A[:, :2] *= self.orient
        return A

    def eq10(self, rc, A=None):
        """Eq. 10: the camera move (mm in {F}) that centres pixel rc."""
        return eq10_displacement(self.A() if A is None else A, rc[0], rc[1], (self.rows, self.cols))

    def photo(self, label="", roi=None):
        """A frame (``roi``: only that window of it); a dropped (black) one is recognised and
        retaken once, with a note."""
        frame = yield Photo(label, roi)
        img, self.last_frame, self.last_origin = frame.image, frame.number, tuple(getattr(frame, "origin", (0, 0)))
        if img.max() == 0:
            self.notes.append(f"camera frame dropped{' (' + label + ')' if label else ''}: retaken")
            self.dropped_frames += 1
            self.log("camera frame dropped: retaking")
            frame = yield Photo(label, roi)
            img, self.last_frame, self.last_origin = frame.image, frame.number, tuple(getattr(frame, "origin", (0, 0)))
        return img

    def centred_roi(self, half_mm):
        """A read-out window about the image centre, at least ``half_mm`` each way, its origin on
        a 32 px grid (the detector's pyramid levels fall on the full frame's) and symmetric, so
        its centre is the full frame's. None: the full frame."""
        if not half_mm or half_mm <= 0:
            return None
        half = half_mm / self.mm_per_px_nominal
        r0 = int(max(0.0, np.floor(((self.rows - 1) / 2.0 - half) / 32.0)) * 32)
        c0 = int(max(0.0, np.floor(((self.cols - 1) / 2.0 - half) / 32.0)) * 32)
        if r0 == 0 and c0 == 0:
            return None
        return (r0, c0, self.rows - 2 * r0, self.cols - 2 * c0)

    def find_dot(self, img, disc_mm, what, search=None):
        """Sub-pixel centre of a dark disc: the 6 mm printed marker (edge fit) or a 0.8 mm
        pressed mark (weighted centroid)."""
        try:
            if disc_mm < 2.0:
                rc = find_dot_center(img, 0.5 * disc_mm / self.mm_per_px_nominal, search)
            else:
                rc = find_marker_center(img, self.mm_per_px_nominal, disc_mm=disc_mm)
        except MarkerNotFoundError:
            raise ProgramError(f"{what}: no dark {disc_mm} mm disc found in the frame") from None
        yield from self.compute("marker", self.lat.marker(self.rows * self.cols))
        return rc

    def predicted_px(self, camera_F_mm, holes):
        """Where the drawing puts ``holes`` in a frame taken with the camera over ``camera_F_mm``
        (inverse of Eq. 10: u = u_c - A^-1 (p - c))."""
        A = self.A()[:, :2]
        P = np.array([[h.x_mm, h.y_mm] for h in holes], float).reshape(-1, 2)
        return np.asarray(self.centre)[None, :] - (np.linalg.solve(A, (P - np.asarray(camera_F_mm)[None, :]).T)).T

    def in_view(self, camera_F_mm, bound_mm):
        half = 0.5 * max(self.cfg.fov_mm) + bound_mm
        return [h for h in self.panel.holes if abs(h.x_mm - camera_F_mm[0]) < half and abs(h.y_mm - camera_F_mm[1]) < half]

    def look(self, camera_F_mm, bound_mm, correction=None, roi=None):
        """Photograph and register. ``correction`` (mm in {F}) is what an earlier photo found
        the drawing to be off by here, so ``bound_mm`` bounds only what is still unknown.
        ``roi``: read out only that window (``centred_roi``, symmetric about the image centre);
        the registration works in the window's pixels and the detections come back in
        full-frame pixels. Returns (detections, registration, holes in view)."""
        img = yield from self.photo(roi=roi)
        holes = self.in_view(camera_F_mm, bound_mm)
        dets = detect_holes(img, self.mm_per_px_nominal)
        shift = np.zeros(2) if correction is None else np.asarray(correction, float)
        pred = self.predicted_px(np.asarray(camera_F_mm) - shift, holes)
        o = np.asarray(self.last_origin, float)
        pred = pred - o[None, :]          # window pixels (the registration knows which fall in it)
        reg = register_constellation(dets, holes, pred, self.mm_per_px_nominal, img.shape[:2], max_offset_mm=bound_mm)
        if o.any():
            dets = [_shifted(d, o) for d in dets]
        yield from self.compute("detect", self.lat.detect(img.shape[0] * img.shape[1], len(dets)) + self.lat.register_s)
        return dets, reg, holes

    def position_of(self, det, camera_F_mm, orient=None):
        """A detection's {F} position by Eq. 10 (the rim centre, which has no parallax), for a
        photo taken in camera orientation ``orient`` (default: the current one)."""
        r, c = det.countersink_row_px, det.countersink_col_px
        if not (np.isfinite(r) and np.isfinite(c)):
            r, c = det.row_px, det.col_px
        A = self.A()
        if orient is not None and orient != self.orient:
            A[:, :2] *= -1
        return np.asarray(camera_F_mm) + self.eq10((r, c), A)

    def coupon_F(self, key):
        """A coupon point (drawing of the fixture, nominal {F}) in the estimated {F}."""
        from ..station import coupon_layout_F

        p_nom = np.r_[coupon_layout_F(self.panel)[key] * 1e-3, 0.0]
        p = self.k.X_WF.inverse() @ (self.X_WF_prior @ p_nom)
        # once the marker has been seen, the whole coupon is where the marker was found
        return p[:2] * 1e3 + self.k.coupon_shift_mm

    def offset_for(self, orient, p_F_mm=None):
        """The offset correction; at a point of the plate (mm, {F}), from the offset map. Zero
        with a driver pixel (``cell.steps.offset.driver_pixel_calibration``): the precise step
        put the hole on it, so the offset move is the pure J6 half turn."""
        if getattr(self.k, "driver_px", None):
            return np.zeros(2)
        if p_F_mm is not None and self.k.offset_map is not None:
            return offset_at(self.k.offset_map, 1 if orient > 0 else -1, p_F_mm[0])
        return self.k.offset_mm if orient > 0 else self.k.offset_flipped_mm


def offset_at(offset_map, orient, x_mm):
    """The offset correction at x (mm, {F}) in a camera orientation: linear in x through the
    two coupons' corrections (a straight line beyond them too: the plate lies between)."""
    (x0, x1), (c0, c1) = offset_map["x_mm"], offset_map[orient]
    t = (float(x_mm) - x0) / (x1 - x0)
    return (1.0 - t) * np.asarray(c0, float) + t * np.asarray(c1, float)


def _shifted(det, origin):
    """A detection moved from window to full-frame pixels."""
    from dataclasses import fields, replace

    dr, dc = float(origin[0]), float(origin[1])
    names = {f.name for f in fields(det)}
    kw = {k: getattr(det, k) + (dr if "row" in k else dc) for k in
          ("row_px", "col_px", "bore_row_px", "bore_col_px", "countersink_row_px", "countersink_col_px") if k in names}
    return replace(det, **kw)


def flip_shift(b: "ProgramBase") -> np.ndarray:
    """The J6 half-turn residual measured at the nine-point step (mm; zero before it)."""
    return np.asarray(getattr(b.k, "flip_shift_mm", np.zeros(2)), float)


def to_orient(b: "ProgramBase", p, src: int, dst: int) -> np.ndarray:
    """A position measured with the camera in orientation ``src``, as the camera in ``dst``
    measures it (the half-turn residual apart)."""
    p = np.asarray(p, float)
    if src == dst:
        return p
    return p + flip_shift(b) if dst < 0 else p - flip_shift(b)


# ------------------------------------------------------------------ shared by the steps
# the coupon's marks (cell.steps.offset, cell.steps.attitude)
MARK_DISC_MM = 0.8
OFFSET_FINE_SEARCH_MM = 1.5  # a corrected press's mark is looked for this close to the servo pixel
SPOT_GRID_MM = 4.0           # later presses on this grid ...
SPOT_EDGE_MM = 3.0           # ... this far inside the coupon's edges ...
MARK_CLEARANCE_MM = 4.0      # ... and this far from every mark already there (and the printed marker's edge)
PRESS_DWELL_S = 0.15         # the bit rests on the coupon
# the laser's spots on the face (cell.steps.framing, cell.steps.attitude)
LASER_CLEARANCE_MM = 2.5     # probe points keep this far from any countersink


def seated(q, in_position_rad: float = 0.0):
    """Once the slide has landed the bit (a coupon press, a screw): wait until the encoders say
    the arm is in position and still. Why: the slide's stop rings the arm about 0.03 mm at the bit
    for ~0.15 s; a thread started inside the ring starts where the ring has the bit at that instant,
    not where the arm stands (ideal cell, P103: 0.004 mm), and a mark's dwell must begin at rest for
    the mark to be where the arm stands (docs/sweep.md, "The mark": the marks' 0.012 mm bias itself
    was the truth's, fixed in ``cell.truth``)."""
    return Move(q, settle_s=0.0, label="seat", in_position_rad=in_position_rad, still=True)


def clear_mask(b: ProgramBase, P, margin_mm=LASER_CLEARANCE_MM):
    """For points P (N x 2, mm in {F}): True where every countersink is > margin away."""
    P = np.asarray(P, float).reshape(-1, 2)
    ok = np.ones(len(P), bool)
    for (hx, hy), h in zip(b.panel.xy(), b.panel.holes):
        ok &= np.hypot(P[:, 0] - hx, P[:, 1] - hy) - 0.5 * h.countersink_mm > margin_mm
    return ok


def free_spots(b: ProgramBase, marks, near):
    """Press spots on the coupon (mm, {F}), nearest ``near`` first: a SPOT_GRID_MM grid at least
    SPOT_EDGE_MM inside the coupon's edges, clear of the printed marker, and at least
    MARK_CLEARANCE_MM from every mark already pressed (``marks``, where they were measured), so
    the small search about the servo pixel never holds an old mark."""
    from ..station import coupon_layout_F

    c = b.coupon_F("centre")
    half = coupon_layout_F(b.panel)["half"] - SPOT_EDGE_MM
    marker = b.coupon_F("marker")
    r_marker = coupon_layout_F(b.panel)["marker_radius"] + MARK_CLEARANCE_MM
    g = np.arange(-half, half + 1e-9, SPOT_GRID_MM)
    P = np.array([[c[0] + x, c[1] + y] for y in g for x in g])
    ok = np.hypot(*(P - marker).T) >= r_marker
    for m in marks:
        ok &= np.hypot(*(P - np.asarray(m)).T) >= MARK_CLEARANCE_MM
    P = P[ok]
    return P[np.argsort(np.hypot(*(P - np.asarray(near)).T), kind="stable")]
