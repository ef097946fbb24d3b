"""One cycle-time model for the planner and the simulated cell.

The cell controller runs at a fixed period: every action (move, photo, laser reading, slide,
tightening, computation) starts on a controller tick and ends on the first tick at which it is
done. The model therefore runs the program's per-hole action sequence on a clock with the same
rules (``Clock``): ruckig rest-to-rest move times on the arm's joint limits
(``planning.moves.move_duration``), the fixed waits of the process, the camera's frame rate,
the slide's cushioned stroke, the expected tightening angle over the spindle speed, and the
latency model's compute times, each rounded up to ticks. The expected number of precise
corrections comes from the servo's tolerance against the arm's repeatability and the
detection noise.

The process constants are defined here (``PAPER``, ``FAST``) and the program's steps import
them from here, so the cell and its prediction cannot drift apart. What only the cell knows
(the controller period, the slide, the spindle, the calibration steps' own action sequences)
it hands in as a ``CellTiming`` (``cell.cycle_inputs``).

Phases and kinds are the simulated timeline's (``cell.controller.Phase``): per phase a dict
kind -> seconds, kinds move, settle, photo, laser, slide, wait, tighten, compute.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from models.arm import UR5E_LIMITS
from models.end_effector import WORKING_DISTANCE, tool_frame_offsets

from .moves import move_duration


# ---------------------------------------------------------------------------- the processes
@dataclass(frozen=True)
class Process:
    """The fixed waits and overlaps of one screw procedure (what ``process:`` selects).

    ``servo_settle_s`` None: the scenario's ``servo.settle_s``. ``in_position_rad`` 0: the
    controller's default window; a move ends when the encoders are inside it and still.
    ``slide_lead_m``: with ``slide_overlap`` the slide starts extending during the offset move
    so that this much stroke is left when the move ends (the bit never reaches the plate while
    the tool turns). ``retract_clear_m``: the next move starts once the bit has risen this far
    (None: the slide retracts fully first)."""
    name: str
    servo_settle_s: float | None
    photo_settle_s: float
    offset_settle_s: float
    seat_wait_s: float
    press_settle_s: float
    in_position_rad: float = 0.0
    slide_overlap: bool = False
    slide_lead_m: float = 0.0
    retract_clear_m: float | None = None
    offset_still: bool = True          # the offset move waits for the arm to be still (else in position)
    photo_still: bool = True           # the sub-area photo waits for the arm to be still
    photos_on_holes: bool = False      # plan: each photo centred on one of its holes (no travel to the first)
    skip_verify: bool = False          # skip the verifying photo when the measured residuals allow


PAPER = Process("paper", servo_settle_s=None, photo_settle_s=0.1, offset_settle_s=0.1, seat_wait_s=0.1,
                press_settle_s=0.1)
# settling from the encoders (in position and still) instead of fixed waits; the sub-area
# photo only needs the arm in position (its holes are looked for within millimetres). The
# offset move waits for the arm to be still: ending it at "in position" (0.2 mrad) let the
# thread start 0.04-0.06 mm off (fast, 3 holes). The bit clears a seated screw head after 4 mm. The verifying
# photo after a correction is skipped once the residuals the run has measured after its own
# corrections say the error is within what the servo accepts (``ProgramBase.skip_verification``)
FAST = Process("fast", servo_settle_s=0.0, photo_settle_s=0.0, offset_settle_s=0.0, seat_wait_s=0.0,
               press_settle_s=0.1, in_position_rad=0.0, slide_overlap=True, slide_lead_m=0.002,
               retract_clear_m=0.004, offset_still=True, photo_still=False, photos_on_holes=True, skip_verify=True)
PROCESSES = {"paper": PAPER, "fast": FAST}


def process(name: str) -> Process:
    return PROCESSES[name]


# ---------------------------------------------------------------------------- geometry
def flip_j6(q) -> np.ndarray:
    """The offset move: joint 6 half a turn, in the direction that keeps it nearer zero."""
    q = np.array(q, float)
    up, down = q[5] + math.pi, q[5] - math.pi
    q[5] = up if (abs(up) < abs(down) and up <= UR5E_LIMITS.upper[5]) or down < UR5E_LIMITS.lower[5] else down
    return q


def camera_target_for(frame, p_F_mm, height_m):
    """The camera stop (point in {F} mm, height m) that puts another tool frame with the
    camera's orientation over p at height (camera and that frame are rigid on the tool)."""
    off = tool_frame_offsets()
    d = off["camera_optical"][:3, 3] - off[frame][:3, 3]
    return tuple(np.asarray(p_F_mm, float) + np.array([d[0], -d[1]]) * 1e3), height_m - d[2]


def camera_stop(solver, p_F_mm, orient, q_seed=None):
    """Camera over p in orientation ``orient`` (+1 calibrated, -1 half a turn of J6 away), as
    the program solves it (``ProgramBase.camera_q``)."""
    if orient > 0:
        return np.asarray(solver.solve("camera_optical", tuple(p_F_mm), WORKING_DISTANCE, q_seed).q, float)
    seed = None if q_seed is None else flip_j6(q_seed)
    q = solver.solve("camera_optical", *camera_target_for("driver_axis", p_F_mm, 0.0), seed).q
    return flip_j6(q)


# ---------------------------------------------------------------------------- the cell's inputs
@dataclass
class CellTiming:
    """What the cell hands the model: controller period, camera, latency, slide, spindle,
    servo and the calibration phases' predicted timelines (from their own action sequences)."""
    tick_s: float
    camera_fps: float
    image_pixels: int
    detect_s: object                 # callable (pixels, n detections) -> s
    register_s: float
    ik_s: float
    slide_stroke_m: float
    slide_speed_m_s: float
    slide_accel_m_s2: float
    slide_window_m: float
    tighten_s: dict                  # size -> expected spindle time to the done flag
    verdict_ticks: int = 1           # the observer's verdict after the done flag
    servo_settle_s: float = 0.15
    servo_tolerance_mm: float = 0.02
    servo_accept_mm: float = 0.03
    servo_target_iterations: int = 2
    repeatability_mm: float = 0.02   # 3-sigma scatter radius of repeated approaches
    mm_per_px: float = 0.0175
    subpixel_px: float = 0.1         # 1-sigma of a rim-centre detection
    holes_per_photo_view: float = 1.0   # detections in a precise frame (neighbours included)
    holes_per_subarea_view: float = 3.0  # ... in a sub-area photo
    verify_warmup: int = 0           # skip_verification: holes verified first (0: never skip) ...
    verify_audit_every: int = 0      # ... and every n-th hole verified anyway
    verify_quantile: float = 0.95    # ... when this quantile of the residual is within accept_mm
    still_s: tuple = ()              # ((move s, s to in position and still after it), ...), interpolated
    approx_error_mm: float = 0.35    # mean approximate-stage error: the first precise correction's length
    fixed_phases: dict = field(default_factory=dict)   # phase -> kind -> s (framing, calibration, plan)
    process: Process = PAPER

    def settle(self, kind):
        p = self.process
        return {"servo": self.servo_settle_s if p.servo_settle_s is None else p.servo_settle_s,
                "photo": p.photo_settle_s, "offset": p.offset_settle_s}[kind]

    def slide_s(self, d_m):
        """The cushioned stroke from rest to rest (constant speed, finite acceleration) over d."""
        v, a = self.slide_speed_m_s, self.slide_accel_m_s2
        d = max(0.0, d_m)
        return d / v + v / a if d >= v * v / a else 2.0 * math.sqrt(d / a)

    def slide_from_rest_s(self, d_m):
        """Time for the slide to pass d from rest towards a far end (accelerating, then at speed)."""
        v, a = self.slide_speed_m_s, self.slide_accel_m_s2
        d = max(0.0, d_m)
        return math.sqrt(2 * d / a) if d <= v * v / (2 * a) else v / a + (d - v * v / (2 * a)) / v

    def slide_to_rest_s(self, d_m):
        """Time the slide needs for its last d before it stops on its end (the cushion)."""
        v, a = self.slide_speed_m_s, self.slide_accel_m_s2
        d = max(0.0, d_m)
        return math.sqrt(2 * d / a) if d <= v * v / (2 * a) else v / (2 * a) + (d - v * v / (2 * a)) / v

    def slide_full_s(self):
        """A whole stroke, done when the slide is within the controller's window of its end."""
        return self.slide_s(self.slide_stroke_m) - self.slide_to_rest_s(self.slide_window_m)

    def still_after(self, move_s):
        """Time after a move's trajectory ends until the encoders say in position and still."""
        if not self.still_s:
            return 0.0
        T, S = np.array(self.still_s, float).T
        return float(np.interp(move_s, T, S))

    def slide_lead_s(self, move_s):
        """When to start extending the slide during a move of ``move_s`` so that
        ``process.slide_lead_m`` of the stroke is left as the move ends (0: at once)."""
        S = self.slide_s(self.slide_stroke_m)
        return max(0.0, move_s - S + self.slide_to_rest_s(self.process.slide_lead_m))

    def residual_sigma_mm(self):
        """1-sigma per axis of the error one correction leaves: repeatability and detection."""
        return math.hypot(self.repeatability_mm / 3.0, self.subpixel_px * self.mm_per_px)

    def skips(self, n):
        """Whether the n-th hole (1-based) screws without a verifying photo (process fast):
        after the warm-up, except the audited ones, if the residual's 95 % bound is accepted."""
        if not (self.process.skip_verify and self.verify_warmup) or n <= self.verify_warmup:
            return False
        if n % self.verify_audit_every == 0:
            return False
        return self.residual_sigma_mm() * math.sqrt(-2.0 * math.log(1.0 - self.verify_quantile)) <= self.servo_accept_mm

    def corrections(self):
        """P(k precise corrections), k = 1, 2: the first precise photo finds the approximate
        error (tenths of a mm, always above the tolerance); after a correction the error is
        the repeatability scatter plus detection noise (Rayleigh), accepted below the
        tolerance, and after ``servo_target_iterations`` below ``accept``."""
        sigma = self.residual_sigma_mm()
        p_over = math.exp(-self.servo_tolerance_mm ** 2 / (2 * sigma ** 2))
        return {1: 1.0 - p_over, 2: p_over}


# ---------------------------------------------------------------------------- the clock
class Clock:
    """Runs actions with the controller's rules: each action starts on a tick and ends on the
    first tick at which it is done; books its time per phase and kind."""

    def __init__(self, cell: CellTiming, phases=None):
        self.c = cell
        self.t = 0.0
        self.last_exposure = -1e9
        self.phases = phases if phases is not None else {}
        self.phase = "start"

    def _ticks(self, d):
        tick = self.c.tick_s
        return 0.0 if d <= 1e-12 else math.ceil(d / tick - 1e-9) * tick

    def _book(self, kind, d):
        if d > 0:
            b = self.phases.setdefault(self.phase, {})
            b[kind] = b.get(kind, 0.0) + d
        self.t += d

    def move(self, q0, q1, settle_s=0.0, still=True):
        """Returns the move's whole duration (trajectory and settling, in ticks): the fixed wait,
        and at least until the arm is in position and still (``still`` False: in position)."""
        T = float(move_duration(q0, q1))
        if T <= 0.0:            # nothing to move: the fixed wait only
            d = self._ticks(settle_s)
            self._book("settle", d)
            return d
        extra = max(settle_s, self.c.still_after(T) if still else 0.0)
        total = self._ticks(T + extra)
        self._book("move", T)
        self._book("settle", total - T)
        return total

    def photo(self):
        ready = self.last_exposure + 1.0 / self.c.camera_fps
        self.last_exposure = max(self.t, ready)
        self._book("photo", max(self.c.tick_s, self._ticks(ready - self.t)))

    def compute(self, s):
        self._book("compute", self._ticks(s))

    def slide_rest(self, s):
        """The slide action: until the slide is where the program waits for (``s`` from now)."""
        self._book("slide", self._ticks(s))

    def wait(self, s):
        self._book("wait", self._ticks(s))

    def tighten(self, size):
        self._book("tighten", self._ticks(self.c.tighten_s[size]) + self.c.verdict_ticks * self.c.tick_s)


# ---------------------------------------------------------------------------- per hole
def feed_trip(clock: Clock, q_from, q_feeder, q_back=None):
    """Presenter feeding: to the feeder (the driver over it), pick (slide down, up), and back
    to ``q_back`` (the paper's order: after the precise positioning) or on to the next hole
    (``q_back`` None: fast, the pick on the way). Returns the pose it ends in."""
    c = clock.c
    p = c.process
    clock.phase = "feed"
    clock.compute(c.ik_s)
    if p.slide_overlap:
        T = float(move_duration(q_from, q_feeder))
        slide_end = clock._ticks(c.slide_lead_s(T)) + c.slide_full_s()
        done = clock.move(q_from, q_feeder)
        clock.slide_rest(slide_end - done)
    else:
        clock.move(q_from, q_feeder)
        clock.slide_rest(c.slide_full_s())
    clock.slide_rest(c.slide_full_s() if p.retract_clear_m is None else c.slide_from_rest_s(p.retract_clear_m))
    if q_back is None:
        return q_feeder
    clock.move(q_feeder, q_back, c.settle("servo"))
    return q_back


def precise_and_screw(clock: Clock, q_from, q_cam, size, corrections: int, q_corr=None, skip=False, q_feeder=None):
    """From ``q_from`` to the camera over the hole, ``corrections`` precise corrections (with
    ``skip`` the one correction goes straight into the offset move, no verifying photo), the
    offset move (J6 half turn), slide, tightening, slide up. Returns the driver pose.

    The first stop is where the approximate stage measured the hole (``q_corr``, a typical
    approximate error away from the drawn stop ``q_cam``); the correction brings the camera
    onto the hole."""
    c = clock.c
    p = c.process
    look = c.detect_s(c.image_pixels, c.holes_per_photo_view) + c.register_s
    clock.phase = "precise"
    q_first = np.asarray(q_cam if q_corr is None else q_corr, float)
    q_on = np.asarray(q_cam, float)
    q_now = q_first
    for k in range(1 if skip else corrections + 1):
        clock.compute(c.ik_s)
        clock.move(q_from if k == 0 else q_now, q_first if k == 0 else q_on, c.settle("servo"))
        q_now = q_first if k == 0 else q_on
        clock.photo()
        clock.compute(look)
    if skip:
        clock.compute(c.ik_s)        # the corrected stop, not visited
    q = q_on if corrections else q_first
    if q_feeder is not None:         # the paper's order: the feeder trip from the hole and back
        q_now = feed_trip(clock, q_now, q_feeder, q_now)
    clock.phase = "screw"
    q_d = flip_j6(q)
    clock.compute(c.ik_s)              # the offset correction (shift_q)
    if p.slide_overlap:
        T = float(move_duration(q_now, q_d))
        slide_end = clock._ticks(c.slide_lead_s(T)) + c.slide_full_s()
        done = clock.move(q_now, q_d, c.settle("offset"), still=p.offset_still)
        clock.slide_rest(slide_end - done)
    else:
        clock.move(q_now, q_d, c.settle("offset"))
        clock.slide_rest(c.slide_full_s())
    clock.wait(p.seat_wait_s)
    clock.tighten(size)
    if p.retract_clear_m is None:
        clock.slide_rest(c.slide_full_s())
    else:
        clock.slide_rest(c.slide_from_rest_s(p.retract_clear_m))
    return q_d


@dataclass
class Prediction:
    phases: dict                     # phase -> kind -> s
    total_s: float
    holes: int
    per_hole_s: float                # mean, photos included (as summary.mean_hole_cycle_s)

    def phase_totals(self):
        return {p: float(sum(k.values())) for p, k in self.phases.items()}

    def to_json(self):
        return {"total_s": self.total_s, "holes": self.holes, "per_hole_s": self.per_hole_s,
                "phases": {p: {k: round(v, 4) for k, v in ks.items()} for p, ks in self.phases.items()},
                "phase_totals_s": {p: round(v, 4) for p, v in self.phase_totals().items()}}


@dataclass
class HoleStops:
    """Every stop of the screwing part, per camera orientation o (+1, -1): ``photo[o][k]``
    camera over photo k; ``first[o][i]`` where the approximate stage sends the camera for hole
    i (a typical approximate error off the drawing); ``cam[o][i]`` camera over hole i;
    ``feeder[o][size]`` the driver over that size's presenter feeder (empty: blow feed)."""
    photo: dict
    first: dict
    cam: dict
    sizes: list
    feeder: dict = field(default_factory=dict)


def hole_stops(solver, xy, sizes, photo_centres, q_seed, correction_mm=0.0, feeders_mm=None) -> HoleStops:
    """Every stop of the screwing part in both orientations, seeded along ``xy``'s order;
    ``first`` is the camera stop moved by a typical first precise correction."""
    cam = {o: np.empty((len(xy), 6)) for o in (1, -1)}
    first = {o: np.empty((len(xy), 6)) for o in (1, -1)}
    photo = {o: np.empty((len(photo_centres), 6)) for o in (1, -1)}
    feeder = {}
    d = np.array([1.0, 1.0]) * correction_mm / math.sqrt(2.0)
    for o in (1, -1):
        q = q_seed
        for i, p in enumerate(xy):
            q = camera_stop(solver, p, o, q)
            cam[o][i] = q
            first[o][i] = camera_stop(solver, np.asarray(p, float) + d, o, q) if correction_mm else q
        q = q_seed
        for k, c in enumerate(photo_centres):
            q = camera_stop(solver, c, o, q)
            photo[o][k] = q
        if feeders_mm:
            feeder[o] = {s: flip_j6(camera_stop(solver, p, o, q_seed)) for s, p in feeders_mm.items()}
    return HoleStops(photo, first, cam, list(sizes), feeder)


# ---------------------------------------------------------------------------- the order
def travel_costs(cell: CellTiming, stops: HoleStops, photo_of, q_start):
    """The order-dependent part of the predicted cycle as lookup tables, per orientation o of
    the hole arrived at: ``hop[o][i, j]`` from the driver over i (camera orientation -o) to
    the first stop of j; ``via[o][i, j]`` the same through j's sub-area photo (taken on the
    way); feeding on the way (fast, presenter) goes through j's feeder. ``start_hop``,
    ``start_via``: from ``q_start`` (orientation +1). Each move in ticks with the arm's
    settling, as the clock runs it."""
    n = len(stops.sizes)
    tick = cell.tick_s
    look = cell.detect_s(cell.image_pixels, cell.holes_per_subarea_view) + cell.register_s
    shot = math.ceil(cell.ik_s / tick - 1e-9) * tick + tick + math.ceil(look / tick - 1e-9) * tick   # ik, photo, detection
    table = np.array(cell.still_s, float).T if cell.still_s else None

    def moves(Q0, Q1, settle, still=True):
        T = move_duration(np.asarray(Q0)[:, None, :], np.asarray(Q1)[None, :, :])
        extra = np.maximum(settle, np.interp(T, *table)) if (still and table is not None) else np.full_like(T, settle)
        return np.where(T > 0, np.ceil((T + extra) / tick - 1e-9) * tick, np.ceil(settle / tick - 1e-9) * tick)

    photo_k = np.asarray([photo_of[i] for i in range(n)])
    feed = bool(stops.feeder) and cell.process.slide_overlap

    def costs(src, o):
        dest = stops.first[o]
        if feed:
            F = np.array([stops.feeder[o][s] for s in stops.sizes])
            h = moves(src, F, 0.0) + np.diag(moves(F, dest, cell.settle("servo")))[None, :]
        else:
            h = moves(src, dest, cell.settle("servo"))
        P = stops.photo[o][photo_k]
        v = moves(src, P, cell.settle("photo"), cell.process.photo_still) + shot + \
            np.diag(moves(P, dest, cell.settle("servo")))[None, :]
        return h, v

    hop, via = {}, {}
    for o in (1, -1):
        drv = np.array([flip_j6(q) for q in stops.cam[-o]])     # the driver after the screw before
        hop[o], via[o] = costs(drv, o)
    sh, sv = costs(np.asarray(q_start, float)[None, :], 1)
    return hop, via, sh[0], sv[0]


def order_cost(hop, via, photo_of, order, start_hop, start_via):
    """Order-dependent seconds of ``order`` (photos on first need, orientation alternating)."""
    seen, t, o, prev = set(), 0.0, 1, None
    for j in order:
        new = photo_of[j] not in seen
        seen.add(photo_of[j])
        if prev is None:
            t += (start_via if new else start_hop)[j]
        else:
            t += (via if new else hop)[o][prev, j]
        prev, o = j, -o
    return float(t)


def optimise_order(hop, via, photo_of, order, start_hop, start_via, iterations=3000, seed=0):
    """Local search on the predicted cycle's order-dependent part (segment reversals, moves
    of one hole, swaps) on a fixed iteration budget: deterministic for a seed."""
    rng = np.random.default_rng(seed)
    best = list(order)
    cost = order_cost(hop, via, photo_of, best, start_hop, start_via)
    n = len(best)
    if n < 3:
        return best, cost
    for _ in range(iterations):
        i, j = sorted(rng.choice(n, 2, replace=False))
        cand = list(best)
        r = rng.random()
        if r < 0.4:
            cand[i:j + 1] = cand[i:j + 1][::-1]
        elif r < 0.8:
            cand.insert(j, cand.pop(i))
        else:
            cand[i], cand[j] = cand[j], cand[i]
        c = order_cost(hop, via, photo_of, cand, start_hop, start_via)
        if c < cost - 1e-9:
            best, cost = cand, c
    return best, cost


def predict_holes(cell: CellTiming, q_start, stops: HoleStops, order, photo_of, phases=None):
    """Predicted timeline of the screwing part for holes in ``order`` (indices); each hole's
    sub-area photo (``photo_of[i]``) is taken before its first hole. Orientation alternates
    after every screw, as the cell's offset move leaves it; feeding (presenter) is the trip
    after the precise positioning (paper) or on the way to the hole (fast). The expected
    number of corrections weights the per-hole timelines. Returns (phases, holes)."""
    probs = cell.corrections()
    clock = Clock(cell, phases)
    q, o, n = np.asarray(q_start, float), 1, 0
    look = cell.detect_s(cell.image_pixels, cell.holes_per_subarea_view) + cell.register_s
    taken = set()
    on_the_way = cell.process.slide_overlap
    for i in order:
        k = photo_of[i]
        if k not in taken:
            taken.add(k)
            clock.phase = "photo"
            qp = stops.photo[o][k]
            clock.compute(cell.ik_s)
            clock.move(q, qp, cell.settle("photo"), still=cell.process.photo_still)
            clock.photo()
            clock.compute(look)
            q = qp
        qf = stops.feeder[o][stops.sizes[i]] if stops.feeder else None
        if qf is not None and on_the_way:
            q = feed_trip(clock, q, qf)
            qf = None
        # expectation over the number of corrections: run each and weight the books
        t0, exp0 = clock.t, clock.last_exposure
        base = {p: dict(v) for p, v in clock.phases.items()}
        books, ts, exps = [], [], []
        skip = cell.skips(n + 1)
        for m, pm in ({1: 1.0} if skip else probs).items():
            clock.t, clock.last_exposure = t0, exp0
            clock.phases = {p: dict(v) for p, v in base.items()}
            qd = precise_and_screw(clock, q, stops.cam[o][i], stops.sizes[i], m, stops.first[o][i], skip, qf)
            books.append((pm, clock.phases))
            ts.append((pm, clock.t))
            exps.append((pm, clock.last_exposure))
        clock.phases = _weighted(books)
        clock.t = sum(pm * t for pm, t in ts)
        clock.last_exposure = max(e for _, e in exps)
        q, o, n = qd, -o, n + 1
    if phases is not None:
        phases.clear()
        phases.update(clock.phases)
    return clock.phases, n


def _weighted(books):
    out = {}
    for pm, ph in books:
        for p, ks in ph.items():
            d = out.setdefault(p, {})
            for k, v in ks.items():
                d[k] = d.get(k, 0.0) + pm * v
    return out


def predict_run(cell: CellTiming, q_start, stops: HoleStops, order, photo_of) -> Prediction:
    """The whole run: the cell's fixed phases (framing, calibration, plan) and the holes."""
    phases = {p: dict(k) for p, k in cell.fixed_phases.items()}
    hole_phases, n = predict_holes(cell, q_start, stops, order, photo_of)
    for p, ks in hole_phases.items():
        d = phases.setdefault(p, {})
        for k, v in ks.items():
            d[k] = d.get(k, 0.0) + v
    total = float(sum(sum(k.values()) for k in phases.values()))
    screwing = float(sum(sum(hole_phases[p].values()) for p in hole_phases))
    return Prediction(phases, total, n, screwing / n if n else 0.0)
