"""One-class acceptance with distribution-free p-values (leave-one-out conformal).

Why: a reject radius of "k x the spread seen in training" depends on k, which was tuned on one
data set. A conformal p-value needs no such constant: the nonconformity score of a good run
never seen before is, under exchangeability, as likely to rank anywhere among the scores of the
taught good runs, so p = (1 + #{taught scores >= score}) / (n + 1) is uniform-or-larger and a
curve with p <= alpha is rejected with probability <= alpha when it is in fact good.

Score of a curve (oriented along its own direction, see ``orient``):
    s = max(d / D, (f_j - median_j) / W_j  for each level feature j)
with d the phase-aligned Fréchet distance to the nearest ok template (the paper's verdict), the
level features the shut-off torque and the angle turned to a threshold torque
(``ANGLE_THRESHOLD_FRAC`` x the taught median shut-off; what a controller's windows watch), D the largest leave-one-out d among the taught good runs and W_j the largest deviation
they showed on that side of the median. So s = 1 is the edge of what the good runs did, and the
taught windows are part of the same test (no separate guard constant). Calibration scores are
leave-one-out: each good run against the ok templates refitted without it (its cluster refitted
at the same degrees; a singleton cluster is dropped), with D, W and the medians of the others.

Accept region (``COMBINE = "bonferroni"
COMBINES = ("bonferroni", "max", "joint")``, the default): every component j is tested on its own
at alpha / m, radius r_j = the k-th smallest of its calibration scores with
k = ceil((1 - alpha / m)(n + 1)); p = min(1, m x min p_j). With fewer than m/alpha - 1 good runs
k > n: the radius is then the largest score plus a step to a fitted exponential tail
(``radius``), and the distribution-free guarantee is 1/(n + 1) per component instead of alpha
(the verdict says so). ``"max"`` (one conformal test of the combined score s) costs only
1/(n + 1) with few good runs instead of up to m/(n + 1), but one radius then widens every window
as far as the most spread component needs: measured leave-one-family-out it let 43 % of CS351
NOK runs through as plain CSV from 40 good runs (Bonferroni: 11.5 %), so it is a variant only.

``"joint"``: ONE conformal test of T = -log(min_j p_j), p_j each component's p-value against its
calibration scores, continuous beyond the largest by the fitted exponential tail (``component_p``).
The calibration runs' T are leave-one-out (each run's p_j against the other runs' scores), so the
floor is 1/(n + 1) once, the tail applies to T alone, and the radius on T is turned back into one
radius per component (``p_j >= exp(-R)``). The radius never lets a component's p_j fall below alpha
(one outlying good run must not open every window). Measured leave-one-family-out: see
docs/quality.md.

The calibration runs may be the teaching runs themselves (leave-one-out, ``quality fit``) or a
separate set of good runs (split conformal, ``templates.calibrate_acceptance``): the synthetic
templates of the simulated cell keep 8 runs per class for their shapes, as the paper, and
calibrate on hundreds of fresh good process-model runs so that alpha is attainable.
"""
from __future__ import annotations

import math

import numpy as np

from .curve import Curve

DEFAULT_ALPHA = 0.01
# Weight of the exponential-tail step beyond the largest calibration score when alpha is below
# 1/(n + 1) (too few good runs for the distribution-free guarantee), per component (shape,
# shut-off torque, angle): 0 = the largest taught deviation, 1 = the fitted tail's alpha quantile; a
# pair = (below the taught median, above it), each edge of that window on its own (``edges.py``).
# The last pass chose, leave-one-family-out in bench/bench_quality_families.py (both protocols; with
# CS351 JSON, vdi2230 or forming held out), (1, 1, (0, 1)): a tail on the shape, on both sides of the shut-off torque and on the
# *late* side of the angle window only. Why not the early side: CS351's thread-forming aborts reach
# the threshold torque a few degrees before the good runs' earliest (as plain CSV, where phases do
# not reject them), so any step beyond the good runs there lets them in (FA 3.6-4.9 %); on the late
# side no family has a failure near the good runs, and the good runs' own spread there was a third of
# the false rejects (CS351: 9 of 35, ratios 1.01-1.34 of the edge). The mirror (tail early, not late)
# is in the grid too.
# This pass (late-angle faults, quality/late_faults.py, bench/bench_quality_late.py): the tails on
# the shape and on the angle window's late side let unseen late-angle faults in -- long screws into
# the late tail (vdi2230 good-only false accepts 10 -> 25 %), soft joints and yielding threads past
# the shape's tail (forming soft boss 22 -> 52 %) -- so only the shut-off torque keeps its tail (no
# late-angle fault moves it). Chosen on vdi2230 and forming with their late classes (each held out
# picks the same), reported on CS351: good-only false rejects 1.7 -> 2.3 % (JSON), 1.9 -> 2.5 % (CSV).
# Before this pass: (1, 1, (0, 1)); before that (1, 1, 0); before that (pooled sides) (1, 0, 0).
SMALL_N_TAIL = (0.0, 1.0, 0.0)
# How each window's two edges are calibrated: "mondrian" = each side of the taught median on the
# good runs that lay on that side (Mondrian conformal, the category being the side; a fresh good
# run on that side exceeds the edge with probability <= alpha / m given its side), "pooled" = one
# radius for both sides (before: the more spread side set both edges, so the tight side of a
# window -- CS351's earliest angle to the threshold torque, where its aborts lie -- was as wide as
# the loose one). Files without the key are pooled, as they were written. quality/edges.py.
SIDES = "mondrian"
# How the components are joined into one test: "bonferroni" (one test per component at
# alpha / m), "max" (one conformal test of the largest scaled component) or "joint" (one
# conformal test of -log min p_j, ``decide_joint``). Chosen leave-one-family-out in
# bench/bench_quality_families.py: Bonferroni (joint 1/0/0 where it was chosen is within 0.1 point
# of it; joint with a tail on the angle raises CS351 CSV false accepts, see docs/quality.md).
COMBINE = "bonferroni"
COMBINES = ("bonferroni", "max", "joint")
# Labelled teaching: taught failure runs bound the accept region (``failure_bound``), so the
# limits may reach further beyond the largest taught deviation. Same grid and cost (10 x false
# accepts + false rejects): as good-only (the late side of the angle window with a tail, the early
# side without), with CS351 JSON, vdi2230 or forming held out (1 for all with CS351 CSV held out).
# This pass: as good-only, (0, 1, 0), for the same late-angle faults (they are not taught).
# Before this pass: (1, 1, (0, 1)); before that (1, 1, 0).
SMALL_N_TAIL_LABELLED = (0.0, 1.0, 0.0)
# Fewest exceedances the exponential tail's scale is estimated from (the top quarter of the
# scores when there are more): its relative standard error is 1 / sqrt(k), and the step to the
# alpha quantile multiplies it by log(k / (n alpha)) (about 6 with 8 good runs), so two
# exceedances (the old minimum) let one spread-out pair of good runs open the limits several
# fold (measured on the forming family: shape limit 5.7 x the largest taught distance).
TAIL_MIN_EXCESSES = 4
PEAK_FLOOR_FRAC = 0.005      # window floor: 0.5 % of the median feature (torque sensor class)
SHAPE_FLOOR = 1e-3           # normalised-distance floor


def orient(curve: Curve) -> tuple[Curve, tuple[int, int], str]:
    """The curve along its own direction: torque sign = sign of its integral, angle sign = the
    way the spindle turned up to the peak torque. Returns (oriented copy, (angle sign, torque
    sign), a sentence for the verdict)."""
    a, t = curve.angle_deg, curve.torque_Nm
    st = -1 if float(np.sum(t)) < 0 else 1
    k = int(np.argmax(st * t))
    da = float(a[k] - a[0]) if k > 0 else 0.0
    if da == 0.0:
        da = float(a[-1] - a[0])
    sa = -1 if da < 0 else 1
    if sa == 1 and st == 1:
        return curve, (1, 1), "as recorded (angle and torque positive)"
    c = curve.copy()
    c.angle_deg = sa * c.angle_deg
    c.torque_Nm = st * c.torque_Nm
    what = {(-1, -1): "angle and torque negative (left-hand thread or signed controller)",
            (-1, 1): "angle negative", (1, -1): "torque negative"}[(sa, st)]
    return c, (sa, st), f"judged along the run's own direction: {what}, both taken as positive"


def p_value(score: float, scores) -> float:
    s = np.asarray(scores, dtype=float)
    return float((1 + np.count_nonzero(s >= score)) / (s.size + 1))


def decide(comps: list[float], acc: dict, alpha: float, margin: float | None = None):
    """The conformal test of a curve's component scores against the calibration scores
    (``acc["combine"]``: "max" = one test of the largest component; "bonferroni" (the default) =
    component j passes within r_j at alpha / m, p = m x min p_j; files without the key are
    Bonferroni, as they were written). Returns (ok, p-value, radii per component, index of the
    worst component, alpha attainable)."""
    cols = [finite_or_inf(c) for c in acc["component_scores"]]
    mg = acc.get("margin", SMALL_N_TAIL) if margin is None else margin
    mgs = tail_weights(mg, len(comps))
    if acc.get("combine", "bonferroni") == "joint":
        return decide_joint(comps, cols, alpha, mgs)
    if acc.get("combine", "bonferroni") == "max":
        used = [j for j, col in enumerate(cols) if col]
        if not used:
            return True, 1.0, [math.inf] * len(comps), 0, False
        cal = np.max(np.array([cols[j] for j in used], dtype=float), axis=0)
        c = max(comps[j] for j in used)
        fin = cal[np.isfinite(cal)]
        r, exact = radius(fin if fin.size else [-math.inf], alpha, max(mgs))
        radii = [r if col else math.inf for col in cols]
        worst = max(used, key=lambda j: comps[j])
        return bool(c <= r), p_value(c, cal), radii, int(worst), exact
    m = sum(1 for c, col in zip(comps, cols) if col)
    radii, ps, exact = [], [], True
    for c, col, w in zip(comps, cols, mgs):
        fin = [x for x in col if np.isfinite(x)]
        if not col:
            radii.append(math.inf); ps.append(1.0)
            continue
        r, ex = radius(fin or [-math.inf], alpha / max(m, 1), w)
        exact &= ex
        radii.append(r)
        ps.append(p_value(c, col))
    p = min(1.0, max(m, 1) * min(ps))
    over = [c / r if r > 0 else (math.inf if c > 0 else 0.0) for c, r in zip(comps, radii)]
    worst = int(np.argmax(over))
    ok = all(c <= r for c, r in zip(comps, radii))
    return ok, p, radii, worst, exact


def tail_weights(margin, m: int) -> list[float]:
    """The tail weight of every component: one number for all, or one per component (shape,
    shut-off torque, angle). A component given one weight per side gets the smaller here: one
    pooled radius serves both its edges, and it must not open the side taught without a tail."""
    return [min(w) for w in side_tail_weights(margin, m)]


def side_tail_weights(margin, m: int) -> list[tuple[float, float]]:
    """(below the taught median, above it) tail weight of every component's two edges."""
    def pair(x):
        if isinstance(x, (list, tuple)):
            v = [float(y) for y in x] or [0.0]
            return (v[0], v[-1])
        return (float(x), float(x))
    if isinstance(margin, (list, tuple)):
        w = [pair(x) for x in margin][:m]
        return w + [w[-1] if w else (0.0, 0.0)] * (m - len(w))
    return [pair(margin)] * m


def _margin_json(m):
    if isinstance(m, (list, tuple)):
        return [_margin_json(x) for x in m]
    return float(m)


def n_tests(acc: dict) -> int:
    """How many conformal tests the p-value combines (its floor is n_tests / (n + 1))."""
    if acc.get("combine", "bonferroni") in ("max", "joint"):
        return 1
    return sum(1 for col in acc["component_scores"] if col)


def sides(feats, acc: dict) -> list[int]:
    """Side of every component: +1 for the shape (a distance), the sign of the deviation from the
    taught median for each level feature."""
    return [1] + [1 if f - m > 0 else -1 for f, m in zip(feats, acc["feature_median"])]


def failure_bound(comps: list[float], sds: list[int], acc: dict, radii: list[float]):
    """A taught failure run inside the accept region, beyond every taught good run on one
    component (on its side), moves that edge to halfway between the failure and the most extreme
    good run: a curve nearer to the failure than to any good run there is not ok. Returns
    (component, its limit, failure index) for the first bound the curve crosses, else None.
    Why: with few good runs the limits extend past them; labelled teaching shows where
    failures sit in that gap. A failure among the good runs bounds nothing (no taught good run
    is ever excluded)."""
    fs = acc.get("failure_scores")
    if not fs or not acc.get("failure_bounds", True):
        return None
    cols = [finite_or_inf(c) for c in acc["component_scores"]]
    csd = acc.get("component_sides") or [[1] * len(c) for c in cols]
    m = len(cols)
    for q, (fc, fsd) in enumerate(zip(fs, acc["failure_sides"])):
        fc = finite_or_inf(fc)[:m]
        if not all(c <= r for c, r in zip(fc, radii)):
            continue            # already outside: nothing to bound
        best = None
        for j in range(m):
            good = [c for c, sd in zip(cols[j], csd[j]) if sd == fsd[j] and np.isfinite(c)]
            g = max(good, default=0.0)
            if fc[j] > g and (best is None or fc[j] / max(radii[j], 1e-12) > best[2]):
                best = (j, 0.5 * (fc[j] + g), fc[j] / max(radii[j], 1e-12))
        if best is None:
            continue
        j, lim, _ = best
        if sds[j] == fsd[j] and comps[j] >= lim:
            return j, lim, q
    return None


def radius(scores, alpha: float, tail: float = SMALL_N_TAIL) -> tuple[float, bool]:
    """(accept radius on the score, True if alpha is attainable with this many scores).

    Attainable (n >= 1/alpha - 1): the conformal quantile, distribution-free. Otherwise the
    largest score plus ``tail`` x the step to an exponential tail fitted to the top quarter of
    the scores (peaks over threshold: P(S > u + x) = k/n exp(-x/g)) at level alpha: the step
    grows when the good runs are few or their top scores spread, and vanishes with many runs
    (the exceedances: the top quarter, at least ``TAIL_MIN_EXCESSES``)."""
    s = np.sort(np.asarray(scores, dtype=float))
    n = s.size
    if n == 0:
        return -math.inf, False
    k = math.ceil((1.0 - alpha) * (n + 1))
    if k <= n:
        return float(s[k - 1]), True
    top = s[-1]
    if n >= 3 and tail > 0:
        kt = max(TAIL_MIN_EXCESSES, math.ceil(n / 4))
        kt = min(kt, n - 1)
        u = s[n - kt - 1]
        g = float(np.mean(s[n - kt:] - u))
        r_tail = u + g * math.log(kt / (n * alpha))
        top = top + tail * max(0.0, r_tail - top)
    return float(top), False


# the level features (shut-off torque, angle to the threshold, clamp angle) live in
# quality/level_features.py; their names stay importable from here
from .level_features import (ANGLE_THRESHOLD_FRAC, CLAMP_SNUG_FRAC, FEATURES, acc_features, angle_threshold,  # noqa: E402,F401
                             clamp_angle, crossing, features, snug_torque, threshold_angle)


def score(d_shape: float, feats, acc: dict) -> tuple[float, float, list[float]]:
    """(score, shape component, level components): each component in units of the largest
    deviation the taught good runs showed on that side (so 1 = the edge of what was seen)."""
    cs = d_shape / acc["scale_shape"]
    comps = []
    for f, m, lo, hi in zip(feats, acc["feature_median"], acc["scale_low"], acc["scale_high"]):
        dev = f - m
        sc = hi if dev > 0 else lo
        comps.append(0.0 if sc is None else abs(dev) / sc)
    return max([cs] + comps), cs, comps


def _scales(d: np.ndarray, F: np.ndarray, med: np.ndarray, floors: np.ndarray):
    """Largest shape distance and largest deviation below / above the median per feature."""
    fin = d[np.isfinite(d)]
    sh = max(float(fin.max()) if fin.size else SHAPE_FLOOR, SHAPE_FLOOR)
    dev = F - med
    lo = np.maximum(np.max(np.where(dev < 0, -dev, 0.0), axis=0, initial=0.0), floors)
    hi = np.maximum(np.max(np.where(dev > 0, dev, 0.0), axis=0, initial=0.0), floors)
    return sh, lo, hi


def calibrate(d_loo: np.ndarray, feats: np.ndarray, alpha: float = DEFAULT_ALPHA, use_level: bool = True,
              combine: str = COMBINE, method: str = "leave-one-out conformal", failures=None,
              threshold_Nm: float | None = None, snug_Nm: float | None = None) -> dict:
    """Acceptance record from the leave-one-out shape distances and the level features of the
    taught good runs. Run i's calibration score uses scales and medians of the *other* runs, so
    it is scored exactly as a fresh run would be against all of them."""
    d_loo = np.asarray(d_loo, dtype=float)
    F = np.asarray(feats, dtype=float).reshape(len(d_loo), -1)
    n = F.shape[0]
    med = np.median(F, axis=0)
    floors = np.maximum(PEAK_FLOOR_FRAC * np.abs(med), 1e-9)
    sh, lo, hi = _scales(d_loo, F, med, floors)
    none = [None] * F.shape[1]
    if combine not in COMBINES:
        raise ValueError(f"combine must be one of {', '.join(COMBINES)}, got {combine!r}")
    acc = {"method": method, "combine": combine, "alpha": float(alpha), "n": int(n), "scale_shape": sh,
           "features": list(FEATURES) if threshold_Nm is None else
           ["peak_Nm", "angle_to_threshold_deg"] + (["clamp_angle_deg"] if F.shape[1] > 2 else []),
           "angle_threshold_Nm": threshold_Nm, "feature_median": [float(x) for x in med],
           "scale_low": [float(x) for x in lo] if use_level else none,
           "scale_high": [float(x) for x in hi] if use_level else none, "margin": _margin_json(SMALL_N_TAIL),
           "sides": SIDES}
    cal = []
    for i in range(n):
        keep = np.arange(n) != i
        if n > 1:
            m_i = np.median(F[keep], axis=0)
            sh_i, lo_i, hi_i = _scales(d_loo[keep], F[keep], m_i, floors)
        else:
            m_i, sh_i, lo_i, hi_i = med, sh, lo, hi
        a_i = {"scale_shape": sh_i, "feature_median": m_i, "scale_low": lo_i if use_level else none,
               "scale_high": hi_i if use_level else none}
        _, cs_i, cf_i = score(d_loo[i], F[i], a_i)
        cal.append([cs_i] + cf_i)
    acc["component_scores"] = [_json_safe(col) for col in np.array(cal, dtype=float).reshape(n, -1).T]
    acc["component_sides"] = [[1] * n] + [[1 if x > 0 else -1 for x in col] for col in (F - med).T]
    if failures is not None and len(failures[0]):
        # taught failure runs (labelled teaching): scored as a fresh curve would be
        fsc, fsd = [], []
        for d_f, f_f in zip(*failures):
            _, cs_f, cf_f = score(d_f, f_f, acc)
            fsc.append(_json_safe([cs_f] + cf_f))
            fsd.append(sides(f_f, acc))
        acc["failure_scores"], acc["failure_sides"] = fsc, fsd
        acc["failure_distances"] = _json_safe(failures[0])
        acc["margin"] = _margin_json(SMALL_N_TAIL_LABELLED)
        acc["failure_bounds"] = True
    acc["components"] = ["shape"] + list(FEATURES) + (["clamp_angle_deg"] if F.shape[1] > 2 else [])
    if F.shape[1] > 2:
        acc["clamp_snug_Nm"] = snug_Nm
    acc["d_loo"] = _json_safe(d_loo)
    acc["feature_loo"] = F.tolist()
    return acc


def feature_window(acc: dict, j: int, r: float) -> tuple[float, float]:
    """The taught window of level feature j implied by the accept radius (Nm or deg)."""
    m, lo, hi = acc["feature_median"][j], acc["scale_low"][j], acc["scale_high"][j]
    if lo is None:
        return -math.inf, math.inf
    return m - r * lo, m + r * hi


def _json_safe(v) -> list:
    """inf (a good run with no other template of its phase count) is stored as null."""
    return [float(x) if np.isfinite(x) else None for x in v]


def finite_or_inf(v) -> list[float]:
    return [math.inf if x is None else float(x) for x in v]


# the joint test (``combine = "joint"``) lives in quality/joint.py; its names stay importable from here
from .joint import _component_radius, _joint_scores, _tail_scale, component_p, decide_joint, joint_scores  # noqa: E402,F401
