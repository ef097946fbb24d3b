"""Late-angle fault classes for both synthetic families: faults that still reach the target torque,
or stop at the angle limit, *later* than a good run of the same screw.

Why a module of its own: ``process_model.py`` and ``alt_process.py`` keep their classes' curves
sample for sample, so every existing class keeps its curves for every seed (the bench figures stay
comparable); these classes are drawn from their own random stream, after nothing else.

Classes (a real line sees each of them; none was in the families the judgement was chosen on):

- ``soft_joint``: a compliant element in the clamped stack (a gasket, a fibre or rubber washer, a
  split lock washer that flattens, a soft part under the head). Bolt and clamped parts are springs
  in series (VDI 2230 Part 1: the joint's resilience is the sum of the bolt's and the parts'
  resiliences, delta = delta_S + delta_P), so an added resilience delta_G multiplies the angle from
  head contact to a given clamp force by f = 1 + delta_G / (delta_S + delta_P). The factor is drawn
  from ``SOFT_FACTOR`` = 1.5-6: 1.5 is a thin extra washer on a hard joint, 6 a fibre gasket; the
  ISO 5393 test joints set the scale (hard joint: target 30 deg after snug, soft joint 720 deg, a
  factor of 24, which the final step's angle limit would stop below target).
  vdi2230: ``k_F_per_deg`` / f. forming: the boss's progressive rise ``soft_deg`` x f (``SOFT_FACTOR_FORMING``
  = 1.5-4; the plastic boss is already soft, its rise 60-150 deg), so beyond ~240-360 deg the
  program's final-stage angle limit stops it below target.
- ``long_screw`` (vdi2230 only): a screw one or two stock lengths too long in a through hole runs
  down ``LENGTH_STEP_MM`` / P more turns per length step before head contact (ISO 4762 / ISO 7045
  preferred lengths step 2 mm between 6 and 12 mm, the lengths of M2-M5 screws on a panel: M2 5
  turns, M3 4, M4 2.9, M5 2.5 per step); the joint is otherwise sound. Not for forming: a plastic boss
  is blind, a long thread-forming screw bottoms out (early torque, not late).
- ``thread_yield`` (vdi2230 only): a damaged or partially stripped internal thread that still reaches
  torque: the remaining load-bearing flanks yield at ``YIELD_FRAC`` = 0.45-0.8 of the target torque and
  the rise continues at ``PLASTIC_FRAC`` = 0.1-0.35 of the elastic rate (the knee-and-shallow-slope
  signature torque-angle monitoring uses for yield), reaching the target late with little clamp
  force. These two ranges are assumed, not from a published table: the strip class of
  ``process_model`` (peak 0.55 x target, then collapse) is its limit case.
"""
from __future__ import annotations

import numpy as np

from models.screw_sizes import screw_size

from . import alt_process
from .curve import Curve
from .process_model import ProcessParams, ScrewCase, TighteningProcess, random_params, simulate_tightening

LATE_CLASSES = ("soft_joint", "long_screw", "thread_yield")
LATE_CLASSES_FORMING = ("soft_joint",)
SOFT_FACTOR = (1.5, 6.0)
SOFT_FACTOR_FORMING = (1.5, 4.0)
LENGTH_STEP_MM = 2.0
LENGTH_STEPS = (1, 2)
YIELD_FRAC = (0.45, 0.8)
PLASTIC_FRAC = (0.1, 0.35)


class LateFaultProcess(TighteningProcess):
    """``process_model``'s good-run physics with one late-angle fault; the same random draws as a
    good run until the fault acts (same seed and params: same rundown and contact angle)."""

    def __init__(self, cls: str, case: ScrewCase, rng: np.random.Generator, severity,
                 params: ProcessParams | None = None):
        if cls not in LATE_CLASSES:
            raise ValueError(f"unknown late-angle fault {cls!r}")
        super().__init__(replace_fault(case), 0.0, rng, params)
        self.st.outcome = cls
        self.severity = severity
        if cls == "soft_joint":
            self.k_F_per_deg /= float(severity)                  # resiliences in series
        elif cls == "long_screw":
            self.st.contact_deg += 360.0 * float(severity)       # extra turns before head contact
        else:
            self.yield_Nm, self.plastic = float(severity[0]) * self.st.target, float(severity[1])

    def _joint_torque(self, a: float) -> float:
        M = super()._joint_torque(a)          # unknown outcomes take the good-run path
        if self.st.outcome == "thread_yield" and M > self.yield_Nm:
            return self.yield_Nm + self.plastic * (M - self.yield_Nm)
        return M


def replace_fault(case: ScrewCase) -> ScrewCase:
    return ScrewCase(case.size, None, case.hole_id)


def draw_severity(cls: str, size: str, rng: np.random.Generator):
    if cls == "soft_joint":
        return float(rng.uniform(*SOFT_FACTOR))
    if cls == "long_screw":
        return int(rng.choice(LENGTH_STEPS)) * LENGTH_STEP_MM / screw_size(size).pitch_mm
    return float(rng.uniform(*YIELD_FRAC)), float(rng.uniform(*PLASTIC_FRAC))


def simulate_late(cls: str, size: str, rng: np.random.Generator, severity=None,
                  params: ProcessParams | None = None, period_s: float = 0.002, hole_id: str = "",
                  max_time_s: float = 30.0) -> Curve:
    """One vdi2230 run with a late-angle fault (label = the class); ``severity`` drawn if None."""
    if severity is None:
        severity = draw_severity(cls, size, rng)
    proc = LateFaultProcess(cls, ScrewCase(size, None, hole_id or cls), rng, severity, params)
    t = 0.0
    while not proc.st.finished and t < max_time_s:
        proc.advance(period_s, 1.0)
        t += period_s
    c = proc.curve()
    c.meta["severity"] = severity
    return c


def late_curves(size: str, per_class: int, rng: np.random.Generator, classes=LATE_CLASSES) -> list[Curve]:
    """per_class runs of every late-angle class, under the varied conditions of ``synthetic_curves``."""
    out = []
    for cls in classes:
        for i in range(per_class):
            prm = random_params(rng)
            out.append(simulate_late(cls, size, rng, params=prm, period_s=float(rng.uniform(0.001, 0.003)),
                                     hole_id=f"{cls}{i}"))
    return out


def ok_twin(size: str, seed, severity_cls: str = "soft_joint", severity=None) -> tuple[Curve, Curve]:
    """A good run and a late-fault run of the same draw (same params, same process seed): the
    fault's effect alone."""
    prm = random_params(np.random.default_rng(seed))
    ok = simulate_tightening(ScrewCase(size, None, "ok"), 0.0, np.random.default_rng([seed, 1]), prm)
    bad = simulate_late(severity_cls, size, np.random.default_rng([seed, 1]),
                        severity if severity is not None else draw_severity(severity_cls, size, np.random.default_rng([seed, 2])),
                        prm)
    return ok, bad


# --------------------------------------------------------------------------------- forming

def simulate_forming_late(cls: str, size: str, rng: np.random.Generator, severity=None, sign: int = -1,
                          p: dict | None = None) -> Curve:
    """A thread-forming run (``alt_process``'s two-stage program) with a softer boss: the
    progressive rise ``soft_deg`` x severity. ``p``: the drawn parameters (for twins)."""
    if cls not in LATE_CLASSES_FORMING:
        raise ValueError(f"unknown late-angle fault for forming {cls!r}")
    p = dict(p) if p is not None else alt_process.draw_params("ok", size, rng)
    if severity is None:
        severity = float(rng.uniform(*SOFT_FACTOR_FORMING))
    p["soft_deg"] *= float(severity)
    c = alt_process.run_program("ok", p, rng, sign)
    c.label, c.source, c.meta["severity"] = cls, f"forming:{size}:{cls}", severity
    c.meta["size"] = size
    return c


def forming_late_curves(size: str, per_class: int, rng: np.random.Generator, sign: int = -1) -> list[Curve]:
    return [simulate_forming_late(cls, size, rng, sign=sign) for cls in LATE_CLASSES_FORMING for _ in range(per_class)]
