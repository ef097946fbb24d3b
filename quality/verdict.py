"""The verdict: nearest template with a reject option, optionally guarded by teaching windows.

A curve farther from its nearest template than that template's reject radius is ``unknown``;
``unknown`` is never ok. With the guard on, an ok verdict also needs the teaching windows
(torque, angle) to pass; a curve the guard stops becomes the only failure class when there is
exactly one (CS351: ``nok``), else ``unknown``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .curve import Curve
from .teaching import teaching_ok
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
    dt = ts.template_distances(curve)
    distances: dict[str, float] = {}
    for t, d in zip(ts.templates, dt):
        distances[t.label] = min(distances.get(t.label, np.inf), d)
    k = int(np.argmin(dt))
    near = ts.templates[k]
    label, reason = near.label, "nearest template"
    if dt[k] > near.reject_radius:
        label, reason = UNKNOWN, f"{dt[k]:.3g} beyond reject radius {near.reject_radius:.3g} of {near.label!r}"
    tok = teaching_ok(curve, ts.teaching) if ts.teaching else None
    if guard and label == ts.ok_label and tok is False:
        fails = [lab for lab in ts.labels if lab != ts.ok_label]
        label = fails[0] if len(fails) == 1 else UNKNOWN
        reason = "teaching window guard"
    return Verdict(label, distances, near.label, float(dt[k]), tok, reason)


def teaching_label(curve: Curve, ts: TemplateSet) -> str:
    """The teaching baseline alone: ok inside both windows, else the failure class (binary)."""
    if teaching_ok(curve, ts.teaching):
        return ts.ok_label
    fails = [lab for lab in ts.labels if lab != ts.ok_label]
    return fails[0] if len(fails) == 1 else "not_ok"


def evaluate(truth: list[str], pred: list[str], ok_label: str = "ok") -> dict:
    """Confusion matrix, accuracy, macro-F1 (over the true classes) and false-accept rate
    (truly not-ok judged ok)."""
    n = len(truth)
    labels = sorted(set(truth) | set(pred))
    conf = {t: {p: 0 for p in labels} for t in sorted(set(truth))}
    for t, p in zip(truth, pred):
        conf[t][p] += 1
    acc = sum(t == p for t, p in zip(truth, pred)) / n if n else float("nan")
    f1s = []
    for c in sorted(set(truth)):
        tp = conf[c][c]
        fp = sum(conf[t].get(c, 0) for t in conf if t != c)
        fn = sum(v for p, v in conf[c].items() if p != c)
        f1s.append(2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 1.0)
    bad = [i for i, t in enumerate(truth) if t != ok_label]
    far = sum(pred[i] == ok_label for i in bad) / len(bad) if bad else 0.0
    return {"n": n, "accuracy": acc, "macro_f1": float(np.mean(f1s)) if f1s else float("nan"),
            "false_accept_rate": far, "confusion": conf}
