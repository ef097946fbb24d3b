"""A second, physically different tightening generator: thread-forming screws into plastic.

Written from the published signatures of thread-forming (self-tapping) screws in thermoplastics,
not from ``process_model.py`` (VDI 2230 hard joint): the thread-forming torque grows with the
engaged depth while the screw cuts its own thread (EJOT Delta PT / DVS 2241 style curves: forming
torque, head-contact "snug" torque, strip-out torque, with the tightening torque set between the
forming and the strip-out torque); after head contact the plastic boss is a *soft*, progressive
joint (torque ~ rise^p, p 1.5-2.3, over 60-150 deg) rather than a linear hard joint; prevailing
torque varies screw to screw; the controller is a two-stage program (fast rundown to a snug
torque, then slow to target) whose motor slows as torque builds (torque-speed line), and the
curve is sampled in *time* (0.5-2 ms), not by encoder angle. The station signs the direction:
the export has negative angle and torque (counter-clockwise convention) and no step column,
so phases must be found from the curve alone.

Classes match ``process_model.CLASSES``:
- ``ok``: forming, head contact, soft rise to target;
- ``cross_thread`` (screw started at an angle): irregular forming torque climbing steeply, the
  target is met before the head seats;
- ``free_spin`` (pilot hole oversize / no screw): only drag until the angle limit;
- ``rehit`` (screw already driven): target within a few degrees;
- ``stripped`` (boss strips below target): torque peaks, collapses to a rubbing level, the run
  ends at the final-stage angle limit.
"""
from __future__ import annotations

import math

import numpy as np

from models.screw_sizes import screw_size

from .curve import Curve

CLASSES = ("ok", "cross_thread", "free_spin", "rehit", "stripped")


def _joint(cls: str, a: float, p: dict) -> float:
    """Torque (Nm, positive) at turned angle a (deg) for one screw's drawn parameters."""
    tgt = p["target"]
    if cls == "free_spin":
        return p["drag"] * tgt * (1.0 + 0.2 * math.sin(math.radians(a) * 2.0))
    if cls == "cross_thread":
        g = p["prevail"] + tgt * p["cross_rate"] * (a / 360.0) ** 1.3
        return g * (1.0 + 0.3 * abs(math.sin(math.radians(a) * p["cross_freq"] + p["phase"])))
    depth = min(a, p["contact"]) / max(p["contact"], 1e-9)
    # forming torque rises with engaged depth, saturating as the flanks stop cutting
    form = p["prevail"] + p["form"] * tgt * (1.0 - math.exp(-3.0 * depth)) / (1.0 - math.exp(-3.0))
    if cls == "rehit":
        return p["form"] * tgt * 1.3 + tgt * (a / p["rehit_deg"]) ** 1.2
    rise = a - p["contact"]
    if rise <= 0:
        return form
    M = form + (tgt - form) * (rise / p["soft_deg"]) ** p["soft_p"]
    if cls == "stripped":
        strip = p["strip"] * tgt
        if M >= strip or p.get("_stripped"):
            if not p.get("_stripped"):
                p["_stripped"] = rise
            f = min(1.0, (rise - p["_stripped"]) / p["shear_deg"])
            rub = form * 0.8
            return (1.0 - f) * strip + f * rub
    return M


def draw_params(cls: str, size: str, rng: np.random.Generator) -> dict:
    tgt = screw_size(size).target_torque_Nm
    return {"target": tgt, "prevail": tgt * rng.uniform(0.02, 0.10), "form": rng.uniform(0.22, 0.40),
            "contact": 360.0 * rng.uniform(4.0, 8.0), "soft_deg": rng.uniform(60.0, 150.0),
            "soft_p": rng.uniform(1.5, 2.3), "drag": rng.uniform(0.01, 0.03), "cross_rate": rng.uniform(0.35, 0.6),
            "cross_freq": rng.uniform(1.5, 3.0), "phase": rng.uniform(0, 2 * math.pi), "rehit_deg": rng.uniform(6, 14),
            "strip": rng.uniform(0.60, 0.85), "shear_deg": rng.uniform(20, 60),
            "rpm1": rng.uniform(200, 400), "rpm2": rng.uniform(20, 60), "snug": rng.uniform(0.5, 0.7),
            "stall": tgt * rng.uniform(2.5, 4.0), "dt": rng.uniform(0.0005, 0.002), "noise": rng.uniform(0.005, 0.02),
            "angle_limit": 360.0 * 10.0, "final_limit": rng.uniform(240, 360)}


def simulate_forming(cls: str, size: str, rng: np.random.Generator, sign: int = -1) -> Curve:
    """One run of a two-stage program, time-sampled; exported with the station's sign."""
    c = run_program(cls, draw_params(cls, size, rng), rng, sign)
    c.source, c.meta["size"] = f"forming:{size}:{cls}", size
    return c


def run_program(cls: str, p: dict, rng: np.random.Generator, sign: int) -> Curve:
    """The two-stage program on given parameters (``late_faults`` runs it on a softened boss):
    fast rundown to the snug torque, then slow to target, the motor on its torque-speed line."""
    tgt = p["target"]
    a, stage, switch = 0.0, 1, None
    A, T = [0.0], [0.0]
    for _ in range(400000):
        M = _joint(cls, a, p)
        rpm = (p["rpm1"] if stage == 1 else p["rpm2"]) * max(0.05, 1.0 - M / p["stall"])
        a += rpm * 6.0 * p["dt"]
        M = _joint(cls, a, p)
        m = M + rng.normal(0.0, p["noise"] * tgt)
        m = round(m / (0.002 * tgt)) * 0.002 * tgt           # ADC resolution
        A.append(a)
        T.append(m)
        if stage == 1 and M >= p["snug"] * tgt:
            stage, switch = 2, a
        if M >= tgt:
            break
        if stage == 1 and a > p["angle_limit"]:
            break
        if stage == 2 and a - switch > p["final_limit"]:
            break
    A, T = np.array(A), np.array(T)
    # the tool holds for a few samples at shut-off (release), as exports show
    A = np.concatenate([A, np.full(5, A[-1])])
    T = np.concatenate([T, T[-1] * np.linspace(0.8, 0.1, 5)])
    tm = np.arange(A.size) * p["dt"]
    return Curve(sign * A, sign * T, tm, label=cls, source="", meta={})


def forming_curves(size: str, per_class: int, rng: np.random.Generator, sign: int = -1) -> list[Curve]:
    return [simulate_forming(cls, size, rng, sign) for cls in CLASSES for _ in range(per_class)]
