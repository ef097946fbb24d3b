"""What the cell hands the cycle-time model (``CellTiming``) and the controller's clock rules
(``Clock``): every action starts on a tick and ends on the first tick at which it is done."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .cycle_process import PAPER, Process
from .moves import move_duration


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
    holes_per_photo_view: float = 1.0   # detections in a precise frame (neighbours included, its read-out window)
    precise_pixels: int = 0          # pixels of a precise frame's read-out window (0: the whole frame)
    holes_per_hole_frame: float = 0.0   # ... in a whole frame centred on a hole (re-centred photo, re-photo; 0: as precise)
    holes_per_subarea_view: float = 3.0  # ... in a sub-area photo
    verify_warmup: int = 0           # skip_verification: holes verified first (0: never skip) ...
    verify_audit_every: int = 0      # ... and every n-th hole verified anyway
    verify_quantile: float = 0.95    # ... when this quantile of the residual is within accept_mm
    still_s: tuple = ()              # ((move s, s to in position and still after it), ...), interpolated
    in_position_s: float = 0.0       # s after a trajectory to in position only (a move that need not be still)
    approx_error_mm: float = 0.35    # mean approximate-stage error: the first precise correction's length
    approx_error_per_mm: float = 0.0  # ... per mm of the hole's distance from its photo's centre (0: the constant)
    photo_in_position_mm: float = 0.0  # the camera's tracking error at a sub-area photo taken in position, not still
    drawing_offset_mm: float = 0.0   # mean offset of a hole from its drawn place (framed {F}): the first precise
                                     # move's length when the camera already stood over the drawn hole
    seat_still_s: float = 0.0        # a driver leg whose slide lands after the arm is still: its settling from the stop
    leg_still_s: float = 0.0         # a driver leg's stillness beyond ``still_s`` (the slide moves as it ends)
    offset_shift: bool = True        # the offset move carries an in-plane correction (one IK, ``shift_q``);
                                     # False with the driver pixel or the nominal offset (a pure J6 half turn)
    # faults the scenario injects (hole index -> fate): "not_found" (one re-centred photo, no
    # screw), or a rejected tightening's spindle time (s; then reversed out and fully retracted)
    hole_fates: dict = field(default_factory=dict)
    reverse_s: float = 1.2           # the program's Reverse action
    fixed_phases: dict = field(default_factory=dict)   # phase -> kind -> s (framing, calibration, plan)
    process: Process = PAPER
    # the attitude probe (servo.attitude: probe): (orientation, hole index) -> its J6 offsets (deg)
    # in the order read, each at rest after probe_settle_s, one tick a reading; empty: no reading
    probe_deg: dict = field(default_factory=dict)
    probe_settle_s: float = 0.05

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

    def leg_slide_at_s(self, move_s):
        """A driver leg (batch): the move starts once the bit has cleared the screw head
        (``retract_clear_m``) and the slide goes on up to its end (a blow-fed screw reaches
        the nosepiece there); it extends again from rest at the top, no earlier than the
        offset move's lead rule allows, so the bit never reaches the plate before the move ends."""
        p = self.process
        clear = 0.0 if p.retract_clear_m is None else self.slide_from_rest_s(p.retract_clear_m)
        to_top = self.slide_s(self.slide_stroke_m) - clear
        return max(to_top, self.slide_lead_s(move_s))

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

    def corrections(self, over=False, approx_mm=None):
        """P(k precise corrections), k = 1, 2: the first precise photo finds the approximate
        error (tenths of a mm, always above the tolerance); after a correction the error is
        the repeatability scatter plus detection noise (Rayleigh), accepted below the
        tolerance, and after ``servo_target_iterations`` below ``accept``. ``over``: the camera
        already stood over the hole for the photo that found it (no move since), so the first
        precise photo sees that same scatter and needs no correction with P(k = 0).
        ``approx_mm``: this hole's mean approximate error (default ``approx_error_mm``). A
        sub-area photo taken in position but not still (``process.photo_still`` False) saw the
        hole off by the arm's tracking error then, a near-constant length
        (``photo_in_position_mm``) in any direction: the first error is that offset plus the
        Gaussian scatter (Rice), not a Rayleigh."""
        sigma = self.residual_sigma_mm()
        tol = self.servo_tolerance_mm
        p_over = math.exp(-tol ** 2 / (2 * sigma ** 2))
        # the first photo's error: the residual, and unless the camera stood over the hole the
        # approximate stage's error (Rayleigh with mean approx_mm)
        a = self.approx_error_mm if approx_mm is None else approx_mm
        s_first = sigma if over else math.hypot(sigma, a / math.sqrt(math.pi / 2.0))
        nu = 0.0 if self.process.photo_still else self.photo_in_position_mm
        p0 = p_within(tol, nu, s_first)
        return {0: p0, 1: (1.0 - p0) * (1.0 - p_over), 2: (1.0 - p0) * p_over}


def p_within(r_mm, nu_mm, sigma_mm, n=400) -> float:
    """P(|v + e| <= r): v a fixed offset of length ``nu_mm`` (any direction), e 2-D Gaussian with
    ``sigma_mm`` per axis: the Rice CDF (the Rayleigh's 1 - exp(-r^2 / 2 sigma^2) at nu 0),
    integrated on ``n`` (even) intervals by Simpson's rule with the scaled Bessel function (no overflow)."""
    if nu_mm <= 0.0:
        return 1.0 - math.exp(-r_mm ** 2 / (2 * sigma_mm ** 2))
    x = np.linspace(0.0, r_mm, n + 1)
    s2 = sigma_mm ** 2
    f = x / s2 * np.exp(-(x - nu_mm) ** 2 / (2 * s2)) * _i0e(x * nu_mm / s2)
    w = np.ones(n + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0                  # Simpson's rule (n even)
    return float(min(1.0, (x[1] - x[0]) / 3.0 * np.dot(w, f)))


def _i0e(x):
    """exp(-x) I0(x): numpy's I0 below 500, the asymptotic series above (no overflow)."""
    x = np.asarray(x, float)
    small = np.minimum(x, 500.0)
    big = np.maximum(x, 500.0)
    asym = (1.0 + 1.0 / (8.0 * big) + 9.0 / (128.0 * big ** 2)) / np.sqrt(2.0 * np.pi * big)
    return np.where(x < 500.0, np.i0(small) * np.exp(-small), asym)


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

    def move(self, q0, q1, settle_s=0.0, still=True, still_extra_s=0.0):
        """Returns the move's whole duration (trajectory and settling, in ticks): the fixed wait,
        and at least until the arm is in position and still (``still`` False: in position;
        ``still_extra_s`` more when the slide moves at the move's end, a batch's driver leg)."""
        T = float(move_duration(q0, q1))
        if T <= 0.0:            # nothing to move: the fixed wait only
            d = self._ticks(settle_s)
            self._book("settle", d)
            return d
        extra = max(settle_s, self.c.still_after(T) + still_extra_s if still else self.c.in_position_s)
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

    def tighten(self, size, spindle_s=None):
        s = self.c.tighten_s[size] if spindle_s is None else spindle_s
        self._book("tighten", self._ticks(s) + self.c.verdict_ticks * self.c.tick_s)
