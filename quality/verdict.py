"""The verdict: nearest template (the paper's core), and ok only inside a conformal accept region.

``classify_curve`` (default): the curve is taken along its own direction; only templates that
stopped after as many phases as the curve compete; the nearest one names the class. ``ok`` needs
more: its nearest taught run must be a good one (``NEAREST``), and its conformal p-value against
the taught good runs (``quality.conformal``: the nearest-ok-template Fréchet distance, the
shut-off torque, the angle to the threshold torque and the clamp angle from the snug torque to
it, each in units of the good runs' own scatter) must exceed ``alpha``. A curve unlike every template of its group is therefore never
ok. Every verdict carries its p-value, the accept radius, the direction and a reason.

``classify_radius`` is the previous method (reject radius = 3 x the leave-one-out spread, and
an optional shut-off guard window), kept for the side-by-side bench and for template files
written before the conformal calibration existed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import conformal, edges
from .curve import Curve
from .teaching import guard_ok, teaching_ok
from .teaching_notes import RELEASE_REASON, end_fraction, released
from .templates import TemplateSet

UNKNOWN = "unknown"
# What a curve must be nearer to, to be ok: "runs" = a taught good run rather than any taught
# failure run (one to one: a failure class taught from single runs gets single-run templates,
# which sit nearer to unusual good curves than the ok class's averaged templates do);
# "templates" = an ok template rather than any failure template (the paper's rule as first
# built). Chosen leave-one-family-out in bench/bench_quality_families.py; template files without
# the teaching runs use "templates".
NEAREST = "runs"


@dataclass
class Verdict:
    label: str
    distances: dict[str, float]
    nearest: str
    nearest_distance: float
    teaching_ok: bool | None = None
    reason: str = ""
    extra: dict = field(default_factory=dict)
    p_value: float | None = None        # conformal p-value of the curve against the taught good runs
    direction: str = ""                 # how the run's own direction was taken (sign conventions)
    radius: float | None = None         # accept radius on the conformal score (alpha)
    failed: str = ""                    # which test stopped an ok: '', 'phases', 'shape', 'shut-off torque'

    def to_json(self) -> dict:
        return {"label": self.label, "nearest": self.nearest, "nearest_distance": float(self.nearest_distance),
                "distances": {k: float(v) for k, v in self.distances.items()}, "p_value": self.p_value,
                "radius": self.radius, "direction": self.direction, "failed": self.failed, "reason": self.reason,
                "teaching_ok": self.teaching_ok, **self.extra}

    @property
    def is_ok(self) -> bool:
        return self.label == "ok"


def classify_curve(curve: Curve, ts: TemplateSet, guard: bool = True, alpha: float | None = None) -> Verdict:
    """Nearest template names the class; ``ok`` only with conformal p-value > alpha (default:
    the template set's). ``guard=False`` drops the shut-off torque from the acceptance score
    (shape only; not recommended). Template files without a calibration fall back to
    ``classify_radius`` with its guard on."""
    if not ts.acceptance:
        v = classify_radius(curve, ts, guard=True)
        v.reason += " (templates file has no conformal calibration: previous method, refit to get p-values)"
        return v
    oc, _, direction = conformal.orient(curve)
    acc = dict(ts.acceptance)
    if not guard:  # shape only: the level features leave the test
        acc["component_scores"] = acc["component_scores"][:1]
    a = float(acc["alpha"] if alpha is None else alpha)
    nph, dt = ts.phases_and_distances(oc)
    distances: dict[str, float] = {}
    for t, d in zip(ts.templates, dt):
        distances[t.label] = min(distances.get(t.label, np.inf), d)
    # every template competes: a curve nearer to a known failure than to any good run is rejected
    every = list(range(len(ts.templates)))
    same = [k for k in every if ts.templates[k].n_phases == nph]
    k = min(same or every, key=lambda j: dt[j])
    near = ts.templates[k]
    ok_same = [j for j, t in enumerate(ts.templates) if t.label == ts.ok_label and t.n_phases == nph]
    d_ok = min((dt[j] for j in ok_same), default=np.inf)
    feats = conformal.acc_features(oc, acc)
    _, cs, cf = conformal.score(d_ok, feats, acc)
    comps = ([cs] + cf)[:len(acc["component_scores"])]
    inside, p, radii, worst, exact = conformal.decide(comps, acc, a)
    sds = conformal.sides(feats, acc)[:len(comps)]
    # one edge per side of each window (Mondrian), optionally placed between the taught good and
    # failure runs (quality.edges); files without the keys: one pooled radius per component
    placed = edges.edges_for(acc, a, radii, len(comps))
    bound = None
    if placed is not None:
        inside, worst = edges.inside(comps, sds, placed)
        if acc.get("sides") == "mondrian":
            p, exact = edges.side_p_value(comps, sds, acc), exact and edges.side_exact(acc, a, len(comps))
        if inside and not (acc.get("failure_edges") and acc.get("failure_scores")):
            bound = conformal.failure_bound(comps, sds, acc, [max(e) for e in placed])
    elif inside:
        bound = conformal.failure_bound(comps, sds, acc, radii)
    if bound is not None:
        inside, worst = False, bound[0]
    # a failure template that stopped after another number of phases may still be nearer than
    # every ok template (phases detected from the curve alone can split a run differently)
    k_all = min(every, key=lambda j: dt[j])
    rival = k_all if ts.templates[k_all].label != ts.ok_label and dt[k_all] < d_ok else None
    thr = acc.get("angle_threshold_Nm")
    snug = acc.get("clamp_snug_Nm")
    names = ["shape", "shut-off torque", "angle to shut-off", "clamp angle"]   # stable keys ('failed', component_scores)
    angle_what = "angle to shut-off" if thr is None else f"angle to {thr:.3g} Nm"
    clamp_what = "clamp angle" if snug is None else f"clamp angle {snug:.3g}-{thr:.3g} Nm"
    disp = names[:2] + [angle_what, clamp_what]
    units = ["", "Nm", "deg", "deg"]
    wins = [conformal.feature_window(acc, j, radii[j + 1]) if j + 1 < len(radii) else (-np.inf, np.inf)
            for j in range(len(feats))]
    if placed is not None:
        wins = [conformal.feature_window(acc, j, placed[j + 1][0])[:1] + conformal.feature_window(acc, j, placed[j + 1][1])[1:]
                if j + 1 < len(placed) else w for j, w in enumerate(wins)]
    failed = ""
    runs = NEAREST == "runs" and bool(ts.exemplars)
    if runs:
        e_ok, e_f, e_lab = ts.exemplar_distances(oc)
        shape_ok = not e_f < e_ok
    else:
        shape_ok = near.label == ts.ok_label and rival is None
    if not same:
        label, reason, failed = UNKNOWN, f"stopped after {nph} phases, no template did", "phases"
        if curve.meta.get("first_step") and oc.step is not None:
            reason += (f" (its step column starts at {curve.meta['first_step']}, not 0: steps are counted from 0, "
                       "so an export that numbers them from 1 reads as one phase more; subtract 1)")
    elif inside and shape_ok:
        label, reason = ts.ok_label, (f"nearest template {near.label!r} at {dt[k]:.3g}"
                                      + (f", nearest taught run good ({e_ok:.3g})" if runs else "") +
                                      f"; p = {p:.3g} > alpha {a:g}; "
                                      f"shut-off {feats[0]:.3g} Nm in {wins[0][0]:.3g}-{wins[0][1]:.3g} Nm, "
                                      f"{angle_what} {feats[1]:.4g} deg in {wins[1][0]:.4g}-{wins[1][1]:.4g} deg"
                                      + (f", {clamp_what} {feats[2]:.4g} deg in {wins[2][0]:.4g}-{wins[2][1]:.4g} deg"
                                         if len(feats) > 2 else ""))
    else:
        if near.label == ts.ok_label or (runs and inside):
            failed = names[worst]
            if inside and runs:     # only a taught failure run nearer than every good run stopped it
                failed = names[0]
                why = (f"shape: nearer to a taught {e_lab!r} run ({e_f:.3g}) than to any taught good run "
                       f"({e_ok:.3g})")
            elif inside:        # only the rival failure template stopped it
                failed = names[0]
                rt = ts.templates[rival]
                why = (f"shape: nearer to taught failure template {rt.label!r} ({rt.n_phases} phases) at "
                       f"{dt[rival]:.3g} than to any ok template ({d_ok:.3g})")
            elif bound is not None:
                jb, lim, q = bound
                if jb == 0:
                    edge = f"Fréchet {d_ok:.3g} to the nearest ok template, limit {lim * acc['scale_shape']:.3g}"
                else:
                    f = jb - 1
                    sc = acc["scale_high"][f] if feats[f] > acc["feature_median"][f] else -acc["scale_low"][f]
                    edge = f"{feats[f]:.4g} {units[jb]}, limit {acc['feature_median'][f] + lim * sc:.4g} {units[jb]}"
                why = (f"{disp[jb]} {edge}: nearer to taught failure run {q + 1} than to any taught good run "
                       f"(inside the conformal limits, beyond every good run there)")
            elif worst == 0:
                why = (f"shape: Fréchet {d_ok:.3g} to the nearest ok template, taught limit "
                       f"{(radii[0] if placed is None else placed[0][1]) * acc['scale_shape']:.3g}")
            else:
                j = worst - 1
                why = (f"{disp[worst]} {feats[j]:.4g} {units[worst]} outside the taught window "
                       f"{wins[j][0]:.4g}-{wins[j][1]:.4g} {units[worst]}")
            fails = [j for j in same if ts.templates[j].label != ts.ok_label] + ([rival] if rival is not None else [])
            if runs and inside:
                fails = [j for j in fails if ts.templates[j].label == e_lab] or fails
            j = min(fails, key=lambda q: dt[q]) if fails else None
            if j is not None and dt[j] <= ts.templates[j].reject_radius:
                label = ts.templates[j].label
            else:
                labs = [x for x in ts.labels if x != ts.ok_label]
                label = labs[0] if len(labs) == 1 and j is not None else UNKNOWN
            reason = f"not ok: {why}; p = {p:.3g}"
        elif dt[k] > near.reject_radius:
            label, reason = UNKNOWN, (f"nearest template {near.label!r} at {dt[k]:.3g}, beyond its reject radius "
                                      f"{near.reject_radius:.3g}; p = {p:.3g}")
        else:
            label, reason = near.label, (f"nearest template {near.label!r} at {dt[k]:.3g} (nearest ok template "
                                         f"at {d_ok:.3g}); p = {p:.3g}")
    m = conformal.n_tests(acc)
    beyond = (edges.beyond_every_run(comps, sds, acc) if acc.get("sides") == "mondrian" and placed is not None
              else p <= m / (acc["n"] + 1) + 1e-12)
    if label != ts.ok_label and beyond:
        reason += f" (the smallest p {acc['n']} good runs can give: beyond every one of them)"
    if not exact:
        reason += (f" [{acc['n']} good runs are too few for alpha {a:g}: limits from the largest taught deviations"
                   f" and their tail]")
    if not released(oc, ts.release):
        label, failed, reason = UNKNOWN, "release", _release_reason(oc, ts.release, label, reason)
    tok = teaching_ok(oc, ts.teaching) if ts.teaching else None
    shape_lim = radii[0] if placed is None else placed[0][1]
    extra = {"component_scores": dict(zip(names, map(float, comps))), "radii": [float(x) for x in radii],
             "peak_Nm": float(feats[0]), "angle_to_peak_deg": float(conformal.features(oc)[1]),
             "angle_feature": angle_what, "angle_deg": float(feats[1]), "angle_threshold_Nm": thr,
             "taught_peak_window_Nm": [float(x) for x in wins[0]], "taught_angle_window_deg": [float(x) for x in wins[1]],
             "taught_shape_limit": float(shape_lim * acc["scale_shape"]), "n_phases": int(nph), "alpha": a}
    if len(feats) > 2:
        extra.update({"clamp_angle_deg": float(feats[2]), "clamp_snug_Nm": snug,
                      "taught_clamp_window_deg": [float(x) for x in wins[2]]})
    if placed is not None:
        extra["edges"] = [[float(x) for x in e] for e in placed]
    return Verdict(label, distances, near.label, float(dt[k]), tok, reason, extra, float(p), direction,
                   float(shape_lim * acc["scale_shape"]), failed)


def _release_reason(curve: Curve, release: dict, label: str, reason: str) -> str:
    return (f"{RELEASE_REASON}: its lowest torque after the peak is {100 * end_fraction(curve):.0f} % of the peak, "
            f"every one of the {release['n']} taught good runs fell to {100 * release['largest_end_frac']:.0f} % "
            f"or less (a truncated export?); without that test: {label}, {reason}")


def classify_radius(curve: Curve, ts: TemplateSet, guard: bool = True) -> Verdict:
    """The previous method: nearest shape-separable template among those that stopped after as many phases as the
    curve; ``unknown`` beyond its reject radius or when no template stopped there; ok also needs
    the guard window when ``guard`` is on or the template set demands it (``ts.window_guard``)."""
    curve, _, direction = conformal.orient(curve)
    nph, dt = ts.phases_and_distances(curve)
    distances: dict[str, float] = {}
    for t, d in zip(ts.templates, dt):
        distances[t.label] = min(distances.get(t.label, np.inf), d)
    # like with like: only templates that stopped in the same controller step compete
    sep = [k for k, t in enumerate(ts.templates) if t.shape_separable] or list(range(len(ts.templates)))
    same = [k for k in sep if ts.templates[k].n_phases == nph]
    k = min(same or sep, key=lambda j: dt[j])
    near = ts.templates[k]
    label, reason = near.label, "nearest template"
    if not same:
        label, reason = UNKNOWN, f"stopped after {nph} phases, no template did"
    elif dt[k] > near.reject_radius:
        label, reason = UNKNOWN, f"{dt[k]:.3g} beyond reject radius {near.reject_radius:.3g} of {near.label!r}"
    tok = teaching_ok(curve, ts.teaching) if ts.teaching else None
    if (guard or ts.window_guard) and label == ts.ok_label and ts.teaching and not guard_ok(curve, ts.teaching):
        fails = [lab for lab in ts.labels if lab != ts.ok_label]
        label = fails[0] if len(fails) == 1 else UNKNOWN
        reason = "shut-off torque outside the guard window"
    if not released(curve, ts.release):
        label, reason = UNKNOWN, _release_reason(curve, ts.release, label, reason)
    return Verdict(label, distances, near.label, float(dt[k]), tok, reason, direction=direction)


def teaching_label(curve: Curve, ts: TemplateSet) -> str:
    """The teaching baseline alone: ok inside both windows, else the failure class (binary)."""
    if teaching_ok(conformal.orient(curve)[0], ts.teaching):
        return ts.ok_label
    fails = [lab for lab in ts.labels if lab != ts.ok_label]
    return fails[0] if len(fails) == 1 else "not_ok"


def evaluate(truth: list[str], pred: list[str], ok_label: str = "ok", labels=None) -> dict:
    """Confusion matrix, accuracy, macro-F1 (over the true classes) and false-accept rate
    (truly not-ok judged ok).

    ``unknown`` is never ok. When the label space is binary -- ok plus exactly one failure class
    among ``labels`` (the template set's labels) and the true labels -- an ``unknown`` verdict is a
    rejection: it scores as that failure class (a correct reject for a bad run, a false reject
    for a good one). With several failure classes ``unknown`` names none of them and is an
    error. The confusion matrix always keeps the raw ``unknown`` column; ``accuracy_strict``
    counts every ``unknown`` as an error, ``unknown_rate`` is its share."""
    n = len(truth)
    truth = [str(t) for t in truth]
    pred = [str(p) for p in pred]
    fails = (set(truth) | set(labels or ())) - {ok_label, UNKNOWN}
    binary = len(fails) == 1
    scored = [next(iter(fails)) if binary and p == UNKNOWN else p for p in pred]
    plabels = sorted(set(truth) | set(pred))
    conf = {t: {p: 0 for p in plabels} for t in sorted(set(truth))}
    for t, p in zip(truth, pred):
        conf[t][p] += 1
    acc = sum(t == p for t, p in zip(truth, scored)) / n if n else float("nan")
    strict = sum(t == p for t, p in zip(truth, pred)) / n if n else float("nan")
    f1s = []
    for c in sorted(set(truth)):
        tp = sum(t == c and p == c for t, p in zip(truth, scored))
        fp = sum(t != c and p == c for t, p in zip(truth, scored))
        fn = sum(t == c and p != c for t, p in zip(truth, scored))
        f1s.append(2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 1.0)
    bad = [i for i, t in enumerate(truth) if t != ok_label]
    far = sum(pred[i] == ok_label for i in bad) / len(bad) if bad else 0.0
    good = [i for i, t in enumerate(truth) if t == ok_label]
    frr = sum(pred[i] != ok_label for i in good) / len(good) if good else 0.0
    return {"n": n, "accuracy": acc, "macro_f1": float(np.mean(f1s)) if f1s else float("nan"),
            "false_accept_rate": far, "confusion": conf, "false_reject_rate": frr,
            "accuracy_strict": strict, "unknown_rate": sum(p == UNKNOWN for p in pred) / n if n else 0.0,
            "unknown_scored_as": next(iter(fails)) if binary else None}
