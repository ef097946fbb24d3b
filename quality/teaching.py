"""The industrial "teaching" baseline: torque and angle windows learned from good runs.

A controller is taught by running good screws and opening a window around what it saw: the
peak (shut-off) torque, and the angle turned from a threshold torque to shut-off. A run is OK
when both land inside their windows. The paper argues this misses shape faults; we keep it to
report side by side and as an optional guard behind the templates (a curve the templates call
ok but that leaves a window is not ok).
"""
from __future__ import annotations

import numpy as np

from .curve import Curve

THRESHOLD_FRAC = 0.5   # threshold torque = this x the screw type's typical peak torque
WINDOW_MARGIN = 0.10   # windows widened by this fraction of the taught spread on each side
# Guard window on the shut-off (peak) torque. Asymmetric because the process is: a controller
# shuts off once the target is reached, so good runs sit tightly just above the target and
# scatter upwards (overshoot). Lower edge: taught minimum - GUARD_LOW_SPREADS x the lower spread
# (median - 10th percentile); upper edge: median peak x (1 + GUARD_OVERSHOOT), independent of
# the taught maximum (unless a taught run lies above) so one high good run cannot open the
# window for an overshooting bad one.
# Both constants were chosen on the CS351 development runs (docs/quality.md).
GUARD_LOW_SPREADS = 3.0
GUARD_OVERSHOOT = 0.12


def window_features(curve: Curve, threshold_Nm: float) -> tuple[float, float]:
    """(peak torque, angle from first threshold crossing to the peak); angle = -1 if never reached."""
    t = curve.torque_Nm
    k = int(np.argmax(t))
    above = np.nonzero(t[: k + 1] >= threshold_Nm)[0]
    ang = float(curve.angle_deg[k] - curve.angle_deg[above[0]]) if above.size else -1.0
    return float(t[k]), ang


def fit_teaching(ok_curves: list[Curve], normaliser) -> dict | None:
    if not ok_curves:
        return None
    thr = THRESHOLD_FRAC * normaliser.torque_scale_Nm
    f = np.array([window_features(c, thr) for c in ok_curves])
    out = {"threshold_Nm": thr}
    for j, name in enumerate(("torque_window_Nm", "angle_window_deg")):
        lo, hi = float(f[:, j].min()), float(f[:, j].max())
        m = WINDOW_MARGIN * (hi - lo) + 0.01 * abs(hi)
        out[name] = [lo - m, hi + m]
    pk = f[:, 0]
    med = float(np.median(pk))
    low_spread = max(med - float(np.percentile(pk, 10)), 0.005 * med)
    out["guard_torque_window_Nm"] = [float(pk.min()) - GUARD_LOW_SPREADS * low_spread,
                                     max(float(pk.max()), (1.0 + GUARD_OVERSHOOT) * med)]
    return out


def guard_ok(curve: Curve, teaching: dict) -> bool:
    """The guard behind the templates: shut-off torque inside the asymmetric guard window
    (falls back to the teaching torque window for template files written before it existed)."""
    w = teaching.get("guard_torque_window_Nm", teaching["torque_window_Nm"])
    return bool(w[0] <= float(np.max(curve.torque_Nm)) <= w[1])


def teaching_ok(curve: Curve, teaching: dict) -> bool:
    torque, angle = window_features(curve, teaching["threshold_Nm"])
    tw, aw = teaching["torque_window_Nm"], teaching["angle_window_deg"]
    return bool(tw[0] <= torque <= tw[1] and angle >= 0 and aw[0] <= angle <= aw[1])
