"""How a curve is put into the space where Fréchet distances are compared.

Decision (measured on the CS351 data, see docs/quality.md and bench/bench_quality_real.py):
- **Phases**: the curve is split at its step boundaries (controller steps when the file has them,
  else rundown / final rise detected from the torque). Distances are taken phase by phase and
  combined with max, i.e. a Fréchet coupling that must pair phase boundaries with each other.
  A phase missing on one side is compared with the other curve's last point, so an aborted run
  is as far from a complete template as the part it never did.
- **Axis scaling**: torque divided by the screw type's typical peak torque; angle inside phase s
  divided by the typical angle extent of phase s (median over the reference curves), so a
  15-degree final rise and a 1400-degree rundown weigh the same.
- **Alignment**: each phase starts at angle 0 (its own start); the release after the peak
  torque (the tool letting go, not the joint) is dropped.
- **Resampling**: each phase is resampled to a fixed number of points uniformly along its arc
  length in the normalised plane, so the discrete Fréchet distance approximates the continuous
  one and does not depend on sampling rate or spindle speed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .curve import Curve
from .frechet import frechet_distance


# A final rise lifts the torque well clear of the rundown: by at least this share of the peak
# and this many rundown interquartile ranges. Set by looking at the synthetic families' free-spin
# and thread-forming rundowns (drag with ripple; forming torque ramps), checked on CS351 CSV.
RISE_MIN_FRAC = 0.4
RISE_SPREADS = 3.0


def detect_phases(torque: np.ndarray, rise_frac: float = 0.25) -> np.ndarray:
    """Phase index per sample for curves without controller steps: 0 = rundown, 1 = final rise.

    Head contact = the last sample before the peak whose torque is below
    rundown level + rise_frac * (peak - rundown level); rundown level = median torque of the
    first half of the samples before the peak. A curve whose peak is not clearly above its
    rundown level (free spin: drag and ripple only) is one phase: the rise must exceed
    RISE_MIN_FRAC of the peak and RISE_SPREADS x the rundown's interquartile range."""
    t = np.asarray(torque, dtype=float)
    n = t.size
    step = np.zeros(n, dtype=np.int64)
    if n < 4:
        return step
    k = int(np.argmax(t))
    base = float(np.median(t[: max(1, k // 2)])) if k > 0 else float(t[0])
    peak = float(t[k])
    head = t[: max(1, k // 2)]
    spread = float(np.subtract(*np.percentile(head, [75, 25]))) if head.size >= 4 else 0.0
    if k == 0 or peak - base < max(RISE_MIN_FRAC * max(abs(peak), 1e-12), RISE_SPREADS * spread):
        return step
    level = base + rise_frac * (peak - base)
    below = np.nonzero(t[:k] < level)[0]
    c = int(below[-1]) + 1 if below.size else 0
    step[c:] = 1
    return step


def _resample(X: np.ndarray, n: int) -> np.ndarray:
    if X.shape[0] <= 1 or n <= 1:
        return X[:1].copy() if n <= 1 else np.repeat(X[:1], 1, axis=0)
    seg = np.hypot(*np.diff(X, axis=0).T)
    L = np.concatenate([[0.0], np.cumsum(seg)])
    if L[-1] <= 0:
        return X[:1].copy()
    u = np.linspace(0.0, L[-1], n)
    return np.column_stack([np.interp(u, L, X[:, 0]), np.interp(u, L, X[:, 1])])


RELEASE_TOL_DEG = 1.0


def release_end(a: np.ndarray, t: np.ndarray) -> int:
    """Index one past the last sample worth keeping: samples after the peak torque during which
    the spindle no longer turns (angle within RELEASE_TOL_DEG of the peak's) are the tool
    letting go, not the joint; a tail that keeps turning (stripping) is kept."""
    k = int(np.argmax(t))
    turning = np.nonzero(a[k + 1:] > a[k] + RELEASE_TOL_DEG)[0]
    return k + 1 + (int(turning[-1]) + 1 if turning.size else 0)


def curve_phases(curve: Curve, trim_release: bool = True) -> list[tuple[np.ndarray, np.ndarray]]:
    """Raw (angle, torque) per phase; angle relative to the phase start."""
    a, t = curve.angle_deg, curve.torque_Nm
    step = curve.step if curve.step is not None else detect_phases(t)
    if trim_release:
        e = release_end(a, t)
        a, t, step = a[:e], t[:e], step[:e]
    out = []
    for s in range(int(step.max()) + 1):
        idx = np.nonzero(step == s)[0]
        if idx.size == 0:
            out.append(None)
            continue
        # a phase starts where the previous one ended (shared boundary point)
        i0 = idx[0] - 1 if idx[0] > 0 else idx[0]
        sl = slice(i0, idx[-1] + 1)
        aa, tt = a[sl], t[sl]
        out.append((aa - aa[0], tt.copy()))
    while out and out[-1] is None:
        out.pop()
    return [p if p is not None else (np.zeros(1), np.zeros(1)) for p in out]


@dataclass
class Normaliser:
    torque_scale_Nm: float
    phase_angle_scale_deg: list[float]
    mode: str = "phase"            # "phase" (phase-aligned) or "global" (one curve, start-aligned)
    global_angle_scale_deg: float = 1.0
    points_per_phase: int = 64
    trim_release: bool = True
    extra: dict = field(default_factory=dict)

    def angle_scale(self, s: int) -> float:
        if not self.phase_angle_scale_deg:
            return self.global_angle_scale_deg
        return self.phase_angle_scale_deg[min(s, len(self.phase_angle_scale_deg) - 1)]

    def transform(self, curve: Curve) -> list[np.ndarray]:
        """Normalised, resampled point arrays, one per phase (one array in global mode)."""
        if self.mode == "global":
            a, t = curve.angle_deg, curve.torque_Nm
            if self.trim_release:
                e = release_end(a, t)
                a, t = a[:e], t[:e]
            X = np.column_stack([(a - a[0]) / self.global_angle_scale_deg, t / self.torque_scale_Nm])
            return [_resample(X, self.points_per_phase * max(1, len(self.phase_angle_scale_deg)))]
        out = []
        for s, (a, t) in enumerate(curve_phases(curve, self.trim_release)):
            X = np.column_stack([a / self.angle_scale(s), t / self.torque_scale_Nm])
            out.append(_resample(X, self.points_per_phase))
        return out

    def to_json(self) -> dict:
        return {"torque_scale_Nm": self.torque_scale_Nm, "phase_angle_scale_deg": list(self.phase_angle_scale_deg),
                "mode": self.mode, "global_angle_scale_deg": self.global_angle_scale_deg,
                "points_per_phase": self.points_per_phase, "trim_release": self.trim_release}

    @staticmethod
    def from_json(d: dict) -> "Normaliser":
        return Normaliser(float(d["torque_scale_Nm"]), [float(x) for x in d["phase_angle_scale_deg"]],
                          str(d.get("mode", "phase")), float(d.get("global_angle_scale_deg", 1.0)),
                          int(d.get("points_per_phase", 64)), bool(d.get("trim_release", True)))


# Percentile of the ok curves' phase extents used as that phase's angle scale. 90, not the
# median: a phase whose length varies a lot between good runs (CS351 pre-tightening: 4-440 deg)
# must not dominate the distance; measured on CS351 (docs/quality.md) 90 rejects fewer good runs.
ANGLE_SCALE_QUANTILE = 90.0


def fit_normaliser(curves: list[Curve], mode: str = "phase", points_per_phase: int = 64,
                   ok_label: str = "ok", angle_quantile: float | None = None) -> Normaliser:
    """Scales from the reference (ok) curves: typical peak torque and per-phase angle extents
    (the ``angle_quantile`` percentile of the ok curves' extents of that phase)."""
    q = ANGLE_SCALE_QUANTILE if angle_quantile is None else float(angle_quantile)
    ref = [c for c in curves if c.label == ok_label] or list(curves)
    torque = float(np.median([c.torque_Nm.max() for c in ref]))
    if not torque > 0:
        torque = 1.0
    ph = [curve_phases(c) for c in ref]
    nph = max(len(p) for p in ph)
    scales = []
    for s in range(nph):
        ext = [p[s][0][-1] - p[s][0][0] for p in ph if len(p) > s and p[s][0].size > 1]
        v = float(np.percentile(ext, q)) if ext else (scales[-1] if scales else 1.0)
        scales.append(v if v > 1e-6 else 1.0)
    glob = float(np.median([c.angle_deg[int(np.argmax(c.torque_Nm))] - c.angle_deg[0] for c in ref]))
    return Normaliser(torque, scales, mode, glob if glob > 1e-6 else 1.0, points_per_phase)


def _stopped(X: list[np.ndarray]) -> np.ndarray:
    """A phase that never ran: one point at its start (angle 0) holding the last torque."""
    return np.array([[0.0, float(X[-1][-1, 1]) if X else 0.0]])


def phase_frechet(A: list[np.ndarray], B: list[np.ndarray], ub: float = np.inf) -> float:
    """Phase-aligned discrete Fréchet distance: max over phases; a phase present on one side
    only is compared with the other side's final point. Stops early once above ub."""
    best = 0.0
    n = max(len(A), len(B))
    for s in range(n):
        if s < len(A) and s < len(B):
            d = frechet_distance(A[s], B[s])
        elif s < len(A):
            d = frechet_distance(A[s], _stopped(B))
        else:
            d = frechet_distance(_stopped(A), B[s])
        if d > best:
            best = d
            if best > ub:
                return best
    return best
