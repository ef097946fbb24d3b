"""A tightening process model (VDI 2230) that produces angle-torque curves for every outcome.

Torque-tension relation (VDI 2230): M = F * (0.16 P + 0.58 d2 muG + muK Dkm / 2), with F the
clamp force. A hard joint: after head contact F rises linearly with the turned angle,
F = k * P * (angle - angle_contact) / 360, where k is chosen so the target torque is reached
``joint_rise_deg`` after contact. Before contact only the prevailing (thread) torque acts.

The screw-locking device runs like a two-step controller: rundown at ``rundown_rpm`` until the
torque passes ``switch_frac`` x target, then the final step at ``final_rpm`` until the target
torque (shut-off) or an angle limit (free-spin / strip detection). Samples are taken every
``period_s`` by encoder angle (quantised to ``encoder_res_deg``) with Gaussian torque-sensor noise.

Outcomes follow the physical state:
- ``cross_thread``: lateral misalignment between bit axis and hole centre above
  ``cross_thread_limit_mm(size)`` (or forced): high, fluctuating torque from the first turn, the
  target is reached early with little clamp force (false tightening);
- ``free_spin`` (missing screw): only spindle drag; stops at the rundown angle limit;
- ``rehit`` (already tightened hole): the head is seated, torque reaches target within degrees;
- ``stripped`` (worn thread): normal rundown and contact, torque peaks below target, falls over
  ``strip_shear_deg`` to a rubbing level, and the run stops at the angle limit after contact.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from models.screw_sizes import screw_size

from .curve import Curve

CLASSES = ("ok", "cross_thread", "free_spin", "rehit", "stripped")
FAULT_TO_CLASS = {None: "ok", "missing_screw": "free_spin", "cross_thread": "cross_thread",
                  "already_filled": "rehit", "worn_thread": "stripped"}
PHASES = ("idle", "rundown", "final", "done", "reversing")


@dataclass(frozen=True)
class ScrewCase:
    """What the simulator knows about the screw at a hole (truth, never seen by the verdict)."""
    size: str = "M3"
    fault: str | None = None   # None, 'missing_screw', 'cross_thread', 'already_filled', 'worn_thread'
    hole_id: str = ""


@dataclass
class ProcessParams:
    rundown_rpm: float = 450.0          # typical small-screw spindle speed, 300-600 rpm
    final_rpm: float = 60.0
    switch_frac: float = 0.30           # rundown -> final when torque > switch_frac x target
    engaged_turns: float = 5.0          # rundown length before head contact (thread engagement / P)
    engaged_turns_spread: float = 0.25  # relative spread between screws
    joint_rise_deg: float = 30.0        # hard joint: contact -> target torque angle
    mu_thread: float = 0.12             # muG
    mu_head: float = 0.12               # muK
    prevailing_frac: float = 0.05       # prevailing torque / target during rundown
    drag_frac: float = 0.01             # spindle drag with no screw / target
    noise_frac: float = 0.01            # torque-sensor noise sigma / target
    encoder_res_deg: float = 0.25
    free_spin_limit_deg: float = 3600.0  # controller rundown angle limit (no head contact by then)
    strip_limit_deg: float = 360.0      # final-step angle limit after the switch
    strip_peak_frac: float = 0.55       # worn thread: peak torque / target before it strips
    strip_shear_deg: float = 30.0       # angle over which the worn flanks shear off
    cross_frac: float = 0.35            # cross-thread friction torque / target at engagement
    cross_growth_per_turn: float = 0.25
    reverse_rpm: float = 200.0
    target_torque_Nm: float | None = None  # default: models.screw_sizes target


def cross_thread_limit_mm(size: str) -> float:
    """Largest bit-axis-to-hole offset the thread start still self-centres from.

    The first thread of the screw tip seats in the hole's thread groove as long as the offset is
    below half a pitch (the flank it slides on); beyond that it lands on the neighbouring flank
    and the thread crosses. Half the pitch: M2 0.20, M3 0.25, M4 0.35, M5 0.40 mm."""
    return 0.5 * screw_size(size).pitch_mm


def vdi2230_torque_Nm(F_N: float, size: str, mu_thread: float = 0.12, mu_head: float = 0.12) -> float:
    """M = F (0.16 P + 0.58 d2 muG + muK Dkm / 2), lengths in mm, result in N m."""
    s = screw_size(size)
    return F_N * (0.16 * s.pitch_mm + 0.58 * s.d2_mm * mu_thread + mu_head * s.dkm_mm / 2.0) / 1000.0


@dataclass
class TighteningState:
    """Mutable state of one screw; a new hole_id starts a new one."""
    case: ScrewCase
    outcome: str
    target: float
    contact_deg: float
    angle: float = 0.0
    torque: float = 0.0
    phase: str = "idle"
    finished: bool = False
    switch_deg: float | None = None
    peak: float = 0.0
    stripped: bool = False
    strip_deg: float = 0.0
    samples_a: list = field(default_factory=list)
    samples_t: list = field(default_factory=list)
    samples_s: list = field(default_factory=list)


class TighteningProcess:
    """Step-by-step process: ``advance(dt, command)`` returns (torque, angle) samples."""

    def __init__(self, case: ScrewCase, lateral_error_mm: float, rng: np.random.Generator,
                 params: ProcessParams | None = None):
        self.p = params or ProcessParams()
        self.rng = rng
        s = screw_size(case.size)
        outcome = FAULT_TO_CLASS.get(case.fault)
        if outcome is None:
            raise ValueError(f"unknown fault {case.fault!r}")
        if outcome == "ok" and abs(lateral_error_mm) > cross_thread_limit_mm(case.size):
            outcome = "cross_thread"
        target = self.p.target_torque_Nm or s.target_torque_Nm
        turns = self.p.engaged_turns * (1.0 + self.p.engaged_turns_spread * rng.uniform(-1, 1))
        contact = 0.0 if outcome == "rehit" else 360.0 * turns
        self.st = TighteningState(case, outcome, target, contact)
        # clamp-force stiffness so the target is reached joint_rise_deg after contact
        F_target = target / vdi2230_torque_Nm(1.0, case.size, self.p.mu_thread, self.p.mu_head)
        self.k_F_per_deg = F_target / self.p.joint_rise_deg
        self.cross_phase = rng.uniform(0, 2 * math.pi)
        self.prevailing = self.p.prevailing_frac * target * rng.uniform(0.7, 1.3)

    # --------------------------------------------------------------- physics
    def _joint_torque(self, a: float) -> float:
        p, st = self.p, self.st
        tgt = st.target
        if st.outcome == "free_spin":
            return p.drag_frac * tgt
        if st.outcome == "cross_thread":
            turns = a / 360.0
            base = tgt * (p.cross_frac + p.cross_growth_per_turn * turns)
            return base * (1.0 + 0.25 * math.sin(2 * math.pi * turns + self.cross_phase))
        rise = a - st.contact_deg
        if rise <= 0:
            return self.prevailing
        if st.outcome == "rehit":
            # seated head: the joint is already preloaded, only the last elastic degrees remain
            F = self.k_F_per_deg * (0.9 * p.joint_rise_deg + rise)
            return self.prevailing + vdi2230_torque_Nm(F, st.case.size, p.mu_thread, p.mu_head)
        M = self.prevailing + vdi2230_torque_Nm(self.k_F_per_deg * rise, st.case.size, p.mu_thread, p.mu_head)
        if st.outcome == "stripped":
            strip = p.strip_peak_frac * tgt
            if st.stripped or M >= strip:
                if not st.stripped:
                    st.stripped = True
                    st.strip_deg = rise
                # the thread flanks shear off over strip_shear_deg: torque falls from the peak to
                # a rubbing level (a sudden drop would hide between two samples at high speed)
                rub = self.prevailing + 0.15 * tgt * (1.0 + 0.3 * math.sin(math.radians(rise) * 3))
                f = min(1.0, (rise - st.strip_deg) / p.strip_shear_deg)
                return (1.0 - f) * strip + f * rub
        return M

    def advance(self, dt: float, command: float) -> tuple[float, float]:
        p, st = self.p, self.st
        if st.finished and command > 0:
            command = 0.0
        if command > 0 and st.phase in ("idle", "rundown", "final"):
            if st.phase == "idle":
                st.phase = "rundown"
            rpm = p.rundown_rpm if st.phase == "rundown" else p.final_rpm
            st.angle += rpm * 6.0 * dt
            M = self._joint_torque(st.angle)
            st.torque = M + self.rng.normal(0.0, p.noise_frac * st.target)
            st.peak = max(st.peak, st.torque)
            if st.phase == "rundown" and st.torque > p.switch_frac * st.target:
                st.phase = "final"
                st.switch_deg = st.angle
            if st.torque >= st.target:
                st.finished = True
            elif st.phase == "rundown" and st.angle > p.free_spin_limit_deg:
                st.finished = True
            elif st.phase == "final" and st.switch_deg is not None and st.angle - st.switch_deg > p.strip_limit_deg:
                st.finished = True
            enc = round(st.angle / p.encoder_res_deg) * p.encoder_res_deg
            st.samples_a.append(enc)
            st.samples_t.append(st.torque)
            st.samples_s.append(0 if st.phase == "rundown" else 1)
            if st.finished:
                st.phase = "done"
            return st.torque, enc
        if command < 0:
            st.phase = "reversing"
            st.angle -= p.reverse_rpm * 6.0 * dt
            st.torque = -self.rng.normal(p.drag_frac * st.target * 3, p.noise_frac * st.target)
            return st.torque, round(st.angle / p.encoder_res_deg) * p.encoder_res_deg
        # idle: the spindle holds, the sensor sees only noise
        st.torque = self.rng.normal(0.0, p.noise_frac * st.target) if st.phase in ("idle", "reversing") else st.torque
        return st.torque, round(st.angle / p.encoder_res_deg) * p.encoder_res_deg

    def curve(self) -> Curve:
        st = self.st
        return Curve(np.array(st.samples_a), np.array(st.samples_t), step=np.array(st.samples_s, dtype=np.int64),
                     step_names=("rundown", "final"), label=st.outcome,
                     source=f"sim:{st.case.size}:{st.case.hole_id}", meta={"size": st.case.size})


def simulate_tightening(case: ScrewCase, lateral_error_mm: float, rng: np.random.Generator,
                        params: ProcessParams | None = None, period_s: float = 0.002,
                        max_time_s: float = 30.0) -> Curve:
    """Run one tightening to its end and return the recorded curve (label = true outcome)."""
    proc = TighteningProcess(case, lateral_error_mm, rng, params)
    t = 0.0
    while not proc.st.finished and t < max_time_s:
        proc.advance(period_s, 1.0)
        t += period_s
    return proc.curve()


def random_params(rng: np.random.Generator, base: ProcessParams | None = None) -> ProcessParams:
    """Varied process conditions: rundown length, spindle speed (sampling step), noise, friction."""
    b = base or ProcessParams()
    return replace(b, engaged_turns=float(rng.uniform(3.5, 6.5)), rundown_rpm=float(rng.uniform(300, 600)),
                   final_rpm=float(rng.uniform(40, 90)), noise_frac=float(rng.uniform(0.005, 0.025)),
                   mu_thread=float(rng.uniform(0.10, 0.16)), mu_head=float(rng.uniform(0.10, 0.16)),
                   joint_rise_deg=float(rng.uniform(22, 40)))


def synthetic_curves(size: str, per_class: int, rng: np.random.Generator, vary: bool = True) -> list[Curve]:
    """per_class curves of every class for one size, under varied conditions."""
    out = []
    for cls in CLASSES:
        fault = {v: k for k, v in FAULT_TO_CLASS.items()}[cls]
        for i in range(per_class):
            prm = random_params(rng) if vary else ProcessParams()
            c = simulate_tightening(ScrewCase(size, fault, f"{cls}{i}"), 0.0, rng, prm,
                                    period_s=float(rng.uniform(0.001, 0.003)) if vary else 0.002)
            out.append(c)
    return out


def good_curves(size: str, n: int, rng: np.random.Generator) -> list[Curve]:
    """n good runs of one size under the same varied conditions as ``synthetic_curves``: a
    calibration set for the accept region, separate from the template runs."""
    out = []
    for i in range(n):
        prm = random_params(rng)
        out.append(simulate_tightening(ScrewCase(size, None, f"cal{i}"), 0.0, rng, prm,
                                       period_s=float(rng.uniform(0.001, 0.003))))
    return out
