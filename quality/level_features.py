"""The level features of a tightening run: what a controller's torque and angle windows watch.

Why a module of its own: the conformal test (``quality.conformal``) scores any level features in
units of the good runs' scatter; which features, and where each is measured on the curve, is a
process engineer's choice: the shut-off torque, the angle turned to a threshold torque (the
rundown and seating), and the clamp angle from a snug torque to that threshold (the joint's
stiffness). The fractions are module constants read at call time (the benches compare others).
"""
from __future__ import annotations

import numpy as np

from .curve import Curve

FEATURES = ("peak_Nm", "angle_to_peak_deg")
# The angle a controller's angle window watches is measured up to a threshold torque, this share
# of the taught good runs' median shut-off torque (1.0: up to the peak itself, as before). Why:
# the angle from the threshold to the peak is the final step's own play (a two-stage program's
# pause, the overshoot), which widens the window without telling good from bad; where the joint
# reaches its clamp torque does. Grid 1.0, 0.85, 0.7, 0.5 in bench/bench_quality_families.py,
# chosen leave-one-family-out (see docs/quality.md).
ANGLE_THRESHOLD_FRAC = 0.85
# The clamp angle (``clamp_angle``): from this share of the taught median shut-off torque (the
# snug torque) to the threshold torque above. Why: the angle to the threshold is dominated by the
# rundown, whose spread (a turn or more) hides a joint that clamps softly -- a gasket, a soft
# boss, a yielding thread -- which stretches only the rise (quality/late_faults.py: false accepts
# 5-43 % without it). None: no clamp window (files without the key are judged without it).
# Grid None, 0.3, 0.5, 0.65 in bench/bench_quality_families.py and bench_quality_late.py.
CLAMP_SNUG_FRAC: float | None = 0.5


def threshold_angle(curve: Curve, threshold_Nm: float) -> float:
    """Angle turned from the first sample to the last upward crossing of ``threshold_Nm`` before
    the peak (``crossing``); the angle to the peak when the run never reached the threshold (its
    shut-off torque is then outside the window anyway), 0 when it started above it."""
    t = curve.torque_Nm
    k = int(np.argmax(t))
    c = crossing(curve, threshold_Nm, k)
    if c is not None:
        return c[0]
    return float(curve.angle_deg[k] - curve.angle_deg[0]) if t[k] < threshold_Nm else 0.0


def crossing(curve: Curve, level_Nm: float, last: int) -> tuple[float, int] | None:
    """(angle from the first sample, index of the sample before it) of the last upward crossing
    of ``level_Nm`` at or before sample ``last``, interpolated; None if the curve is not above
    the level there."""
    a, t = curve.angle_deg, curve.torque_Nm
    below = np.nonzero(t[: last + 1] < level_Nm)[0]
    if t[last] < level_Nm or below.size == 0:
        return None
    i = int(below[-1])
    f = (level_Nm - t[i]) / (t[i + 1] - t[i])
    return float(a[i] + f * (a[i + 1] - a[i]) - a[0]), i


def clamp_angle(curve: Curve, snug_Nm: float, threshold_Nm: float) -> float:
    """The angle of the clamping rise: from the snug torque to the threshold torque (their last
    upward crossings before the peak). A resilience in series (a gasket, a soft boss) stretches
    it, and a yielding thread's shallow rise, while a long rundown leaves it alone. To the peak if
    the run never reached the threshold (its shut-off torque is then outside its window anyway);
    0 if it never reached the snug torque."""
    t = curve.torque_Nm
    k = int(np.argmax(t))
    end = crossing(curve, threshold_Nm, k)
    end_angle, last = (float(curve.angle_deg[k] - curve.angle_deg[0]), k) if end is None else end
    start = crossing(curve, snug_Nm, last)
    return 0.0 if start is None else max(0.0, end_angle - start[0])


def features(curve: Curve, threshold_Nm: float | None = None, snug_Nm: float | None = None) -> np.ndarray:
    """Level features of an oriented curve: the shut-off (peak) torque and the angle turned from
    the first sample to the threshold torque (to the peak without one) -- what a controller's
    torque and angle windows watch -- and, with a snug torque, the clamping rise's angle from it
    to the threshold (``clamp_angle``: a controller's angle window from a threshold torque)."""
    t = curve.torque_Nm
    k = int(np.argmax(t))
    ang = float(curve.angle_deg[k] - curve.angle_deg[0]) if threshold_Nm is None else threshold_angle(curve, threshold_Nm)
    if snug_Nm is None or threshold_Nm is None:
        return np.array([float(t[k]), ang])
    return np.array([float(t[k]), ang, clamp_angle(curve, snug_Nm, threshold_Nm)])


def angle_threshold(peaks, frac: float | None = None) -> float | None:
    """The threshold torque of the angle feature from the taught good runs' shut-off torques
    (None = up to the peak)."""
    f = ANGLE_THRESHOLD_FRAC if frac is None else float(frac)
    return None if f >= 1.0 else float(f * np.median(np.asarray(peaks, dtype=float)))


def snug_torque(peaks, frac: float | None = -1.0) -> float | None:
    """The snug torque the clamp angle starts at, from the taught good runs' shut-off torques
    (None: no clamp-angle window). ``frac`` -1: ``CLAMP_SNUG_FRAC``."""
    f = CLAMP_SNUG_FRAC if frac is not None and frac < 0 else frac
    return None if f is None else float(f * np.median(np.asarray(peaks, dtype=float)))


def acc_features(curve: Curve, acc: dict) -> np.ndarray:
    """The level features a calibration record was taught with (files written before the
    threshold existed measure the angle to the peak)."""
    return features(curve, acc.get("angle_threshold_Nm"), acc.get("clamp_snug_Nm"))
