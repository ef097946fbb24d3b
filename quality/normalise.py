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


def _has_rise(t: np.ndarray) -> tuple[bool, int, float]:
    """(a final rise stands clear of the rundown, index of the peak, rundown level)."""
    n = t.size
    if n < 4:
        return False, 0, 0.0
    k = int(np.argmax(t))
    base = float(np.median(t[: max(1, k // 2)])) if k > 0 else float(t[0])
    peak = float(t[k])
    head = t[: max(1, k // 2)]
    spread = float(np.subtract(*np.percentile(head, [75, 25]))) if head.size >= 4 else 0.0
    ok = k > 0 and peak - base >= max(RISE_MIN_FRAC * max(abs(peak), 1e-12), RISE_SPREADS * spread)
    return ok, k, base


def detect_phases(torque: np.ndarray, rise_frac: float = 0.25, angle: np.ndarray | None = None) -> np.ndarray:
    """Phase index per sample for curves without controller steps: 0 = rundown, 1 = final rise.

    A curve whose peak is not clearly above its rundown level (free spin: drag and ripple only)
    is one phase: the rise must exceed RISE_MIN_FRAC of the peak and RISE_SPREADS x the
    rundown's interquartile range (rundown level = median torque of the first half of the
    samples before the peak). Head contact, with the angle: the first sample past the knee of a
    continuous two-segment linear fit of torque against angle up to the peak
    (``seating_knee_angle``), where the joint's stiffness takes over from the thread's drag
    whatever the rundown level. Without the angle (old callers): the last sample before the peak
    below rundown level + rise_frac x (peak - rundown level)."""
    t = np.asarray(torque, dtype=float)
    step = np.zeros(t.size, dtype=np.int64)
    rise, k, base = _has_rise(t)
    if not rise:
        return step
    if angle is not None:
        a = np.asarray(angle, dtype=float)
        c = _first_past(a, k, seating_knee_angle(a, t, k))
    else:
        level = base + rise_frac * (float(t[k]) - base)
        below = np.nonzero(t[:k] < level)[0]
        c = int(below[-1]) + 1 if below.size else 0
    step[c:] = 1
    return step


def _first_past(a: np.ndarray, k: int, ac: float) -> int:
    past = np.nonzero(a[1: k + 1] > ac)[0]
    return int(past[0]) + 1 if past.size else k


def seating_knee(a: np.ndarray, t: np.ndarray, k: int) -> int:
    """Index of the first sample past the seating knee (``seating_knee_angle``)."""
    return _first_past(np.asarray(a, dtype=float), k, seating_knee_angle(a, t, k))


def seating_knee_angle(a: np.ndarray, t: np.ndarray, k: int, grid: int = 64) -> float:
    """Angle of the seating knee: the break point a_c of the continuous two-segment linear fit
    t ~ b0 + b1 a + b2 max(0, a - a_c) over samples 0..k, by least squares over a_c: a coarse
    grid of samples, every sample between the best one's neighbours, then a_c between samples
    (so the knee does not jump with the sampling rate)."""
    a, t = np.asarray(a[: k + 1], dtype=float), np.asarray(t[: k + 1], dtype=float)
    n = a.size
    if n < 6:
        return float(a[max(0, n - 1)])
    S = (n, a.sum(), (a * a).sum(), t.sum(), (a * t).sum(), (t * t).sum())

    def sse(ac):
        H = np.maximum(0.0, a[None, :] - ac[:, None])
        G = np.empty((ac.size, 3, 3))
        G[:, 0, 0], G[:, 0, 1], G[:, 1, 1] = S[0], S[1], S[2]
        G[:, 1, 0] = S[1]
        G[:, 0, 2] = G[:, 2, 0] = H.sum(1)
        G[:, 1, 2] = G[:, 2, 1] = H @ a
        G[:, 2, 2] = np.einsum("ij,ij->i", H, H)
        G += np.eye(3) * 1e-12 * max(1.0, S[2])
        r = np.stack([np.full(ac.size, S[3]), np.full(ac.size, S[4]), H @ t], 1)
        beta = np.linalg.solve(G, r[..., None])[..., 0]
        return S[5] - (beta * r).sum(1)

    cands = np.unique(np.linspace(1, n - 2, min(grid, n - 2)).round().astype(int))
    j = int(np.argmin(sse(a[cands])))
    fine = np.arange(cands[max(j - 1, 0)], cands[min(j + 1, len(cands) - 1)] + 1)
    i = int(fine[int(np.argmin(sse(a[fine])))])
    lo, hi = a[max(i - 1, 0)], a[min(i + 1, n - 1)]
    ac = np.linspace(min(lo, hi), max(lo, hi), 33)
    return float(ac[int(np.argmin(sse(ac)))])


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
    if curve.step is not None:
        step = curve.step
    else:
        step = detect_phases(t, angle=a)
        if step.max() > 0:
            # the knee between samples: one interpolated point ends the rundown, starts the rise
            k = int(np.argmax(t))
            ac = seating_knee_angle(a, t, k)
            c = int(np.argmax(step > 0))
            tc = float(np.interp(ac, a[c - 1: c + 1], t[c - 1: c + 1])) if c > 0 and a[c] > a[c - 1] else float(t[c])
            a, t, step = np.insert(a, c, ac), np.insert(t, c, tc), np.insert(step, c, 0)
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
