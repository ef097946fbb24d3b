"""The verdict: nearest template with a reject option, optionally guarded by a shut-off window.

Only templates that stopped after as many controller steps as the curve compete. A curve farther
from its nearest template than that template's reject radius is ``unknown``; ``unknown`` is never
ok. With the guard on (or forced by ``TemplateSet.window_guard``) an ok verdict also needs the
shut-off torque inside the taught guard window; a curve the guard stops becomes the only failure
class when there is exactly one (CS351: ``nok``), else ``unknown``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .curve import Curve
from .teaching import guard_ok, teaching_ok
from .templates import TemplateSet

UNKNOWN = "unknown"


@dataclass
class Verdict:
    label: str
    distances: dict[str, float]
    nearest: str
    nearest_distance: float
    teaching_ok: bool | None = None
    reason: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def is_ok(self) -> bool:
        return self.label == "ok"


def classify_curve(curve: Curve, ts: TemplateSet, guard: bool = True) -> Verdict:
    """Nearest shape-separable template among those that stopped after as many phases as the
    curve; ``unknown`` beyond its reject radius or when no template stopped there; ok also needs
    the guard window when ``guard`` is on or the template set demands it (``ts.window_guard``)."""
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
    return Verdict(label, distances, near.label, float(dt[k]), tok, reason)


def teaching_label(curve: Curve, ts: TemplateSet) -> str:
    """The teaching baseline alone: ok inside both windows, else the failure class (binary)."""
    if teaching_ok(curve, ts.teaching):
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
