"""Curve templates: least-squares polynomial fits (paper Eqs. 11-12) per class and per phase.

One template per (label, number of phases reached): a class whose runs stop in different phases
(an aborted run never has a final rise) gets one template per stopping phase, because a single
polynomial through both would describe neither. Within a template, each phase is a polynomial
torque(angle) fitted to the pooled points of its reference curves. The degree is chosen per
phase by leave-curves-out validation (held-out sum of squared residuals, Eq. 12), never fixed.
Rising phases can be fitted with a shape constraint (torque non-decreasing in angle), solved as a
QP with OSQP.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from models.errors import InputError

from .conformal import COMBINE, DEFAULT_ALPHA, angle_threshold, calibrate, features, orient, snug_torque
from .curve import Curve
from .json_strict import first_non_finite, read_strict_json
from .normalise import Normaliser, _resample, fit_normaliser, phase_frechet
from .template_check import validate_templates
from .polyfit import MAX_DEGREE, _fit, _fit_free, _fit_monotone, _vander, choose_degree  # noqa: F401

FORMAT = "screwcell.quality.templates/1"
# Good process-model runs the synthetic templates are calibrated on (split conformal): enough
# that alpha = 0.01 is attainable with either combination (>= 3 / alpha - 1 for Bonferroni) on
# each side of every window (``conformal.SIDES``: half of them lie on each side of the median).
SYNTHETIC_CALIBRATION_RUNS = 600



@dataclass
class Template:
    label: str
    n_phases: int
    phases: list[np.ndarray]            # normalised, resampled points per phase
    degrees: list[int]
    coeffs: list[list[float]]           # Legendre coefficients per phase, in u = x / extent
    extents: list[float]                # normalised angle extent per phase
    monotone: list[bool]
    n_train: int
    reject_radius: float = np.inf       # beyond this distance the curve is not this class
    # False for a failure template that lies inside the ok acceptance region of an ok template
    # with the same phases: its curves differ from good ones in level, not shape, so only the
    # window guard can tell them apart and the template does not compete for the nearest.
    shape_separable: bool = True

    def to_json(self) -> dict:
        return {"label": self.label, "n_phases": self.n_phases, "degrees": self.degrees,
                "coeffs": self.coeffs, "extents": self.extents, "monotone": self.monotone,
                "n_train": self.n_train, "reject_radius": self.reject_radius,
                "shape_separable": self.shape_separable,
                "phases": [p.round(9).tolist() for p in self.phases]}

    @staticmethod
    def from_json(d: dict) -> "Template":
        return Template(str(d["label"]), int(d["n_phases"]), [np.asarray(p, dtype=float).reshape(-1, 2) for p in d["phases"]],
                        [int(x) for x in d["degrees"]], [list(map(float, c)) for c in d["coeffs"]],
                        [float(x) for x in d["extents"]], [bool(x) for x in d["monotone"]], int(d["n_train"]),
                        float(d.get("reject_radius", np.inf)), bool(d.get("shape_separable", True)))


def fit_template(label: str, curves_phases: list[list[np.ndarray]], degree="auto", shape: str = "monotone",
                 points: int = 64, fixed_degrees: list[int] | None = None) -> Template:
    """Polynomial template from normalised reference curves that all reached the same phases
    (``fixed_degrees``: one degree per phase, as when refitting without one curve)."""
    nph = len(curves_phases[0])
    phases, degrees, coeffs, extents, mono = [], [], [], [], []
    for s in range(nph):
        groups, ext = [], []
        for P in curves_phases:
            X = P[s]
            e = float(X[-1, 0] - X[0, 0])
            ext.append(e)
        extent = float(np.median(ext))
        for P, e in zip(curves_phases, ext):
            X = P[s]
            # each reference curve is stretched onto u in [0, 1] over its own phase extent, so the
            # phase ends line up; the template then spans the median extent
            u = (X[:, 0] - X[0, 0]) / (e if e > 1e-9 else 1.0)
            groups.append((u, X[:, 1]))
        rise = np.median([g[1][-1] - g[1][0] for g in groups]) > 0.25
        monotone = bool(shape == "monotone" and rise)
        if extent <= 1e-9 or sum(g[0].size for g in groups) < 3:
            y0 = float(np.median(np.concatenate([g[1] for g in groups])))
            phases.append(np.array([[0.0, y0]]))
            degrees.append(0); coeffs.append([y0]); extents.append(0.0); mono.append(False)
            continue
        if fixed_degrees is not None and s < len(fixed_degrees) and fixed_degrees[s] > 0:
            deg = int(fixed_degrees[s])
        else:
            deg = choose_degree(groups, monotone) if degree == "auto" else int(degree)
        u = np.concatenate([g[0] for g in groups])
        y = np.concatenate([g[1] for g in groups])
        deg = min(deg, max(0, u.size - 1))
        c = _fit(u, y, deg, monotone)
        uu = np.linspace(0.0, 1.0, 8 * points)
        X = np.column_stack([uu * extent, _vander(uu, deg) @ c])
        phases.append(_resample(X, points))
        degrees.append(int(deg)); coeffs.append([float(v) for v in c]); extents.append(extent); mono.append(monotone)
    return Template(label, nph, phases, degrees, coeffs, extents, mono, len(curves_phases))


@dataclass
class TemplateSet:
    """Everything needed to judge one screw type: normalisation, templates, teaching windows."""
    normaliser: Normaliser
    templates: list[Template]
    screw_type: str = "default"
    ok_label: str = "ok"
    reject_factor: float = 2.0
    teaching: dict | None = None
    meta: dict = field(default_factory=dict)
    window_guard: bool = False          # set when a failure class is shape-inseparable from ok
    acceptance: dict | None = None      # conformal calibration of the ok class (quality.conformal)
    # the teaching runs themselves, normalised (label, points per phase): a curve nearer to a taught
    # failure run than to every taught good run is not ok (``verdict.NEAREST = "runs"``)
    exemplars: list | None = None
    # how far the taught good runs fall after their peak (``teaching_notes.release_record``);
    # None (files written before it): no release test
    release: dict | None = None

    @property
    def labels(self) -> list[str]:
        return sorted({t.label for t in self.templates})

    def to_json(self) -> dict:
        return {"format": FORMAT, "screw_type": self.screw_type, "ok_label": self.ok_label,
                "reject_factor": self.reject_factor, "normaliser": self.normaliser.to_json(),
                "templates": [t.to_json() for t in self.templates], "teaching": self.teaching, "meta": self.meta,
                "window_guard": self.window_guard, "acceptance": self.acceptance,
                "exemplars": None if self.exemplars is None else
                [{"label": lab, "phases": [p.round(6).tolist() for p in P]} for lab, P in self.exemplars],
                **({} if self.release is None else {"release": self.release})}

    @staticmethod
    def from_json(d: dict, source: str = "templates") -> "TemplateSet":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise InputError(source, "format", f"not a screwcell templates file (expected format {FORMAT!r})")
        bad = first_non_finite(d)
        if bad is not None:
            raise InputError(source, bad, "not a finite number (NaN or infinite): the templates file is damaged")
        validate_templates(d, source)
        try:
            return TemplateSet(Normaliser.from_json(d["normaliser"]), [Template.from_json(t) for t in d["templates"]],
                               str(d.get("screw_type", "default")), str(d.get("ok_label", "ok")),
                               float(d.get("reject_factor", 2.0)), d.get("teaching"), dict(d.get("meta", {})),
                               bool(d.get("window_guard", False)), d.get("acceptance"),
                               None if d.get("exemplars") is None else
                               [(str(e["label"]), [np.asarray(p, dtype=float).reshape(-1, 2) for p in e["phases"]])
                                for e in d["exemplars"]], d.get("release"))
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(source, "templates", f"malformed templates file ({e})") from None

    def save(self, path) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + f".tmp{os.getpid()}")
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(self.to_json(), fh, indent=1)
        os.replace(tmp, path)

    @staticmethod
    def load(path) -> "TemplateSet":
        path = Path(path)
        d = read_strict_json(path, "a templates file is written by 'quality fit'", "in a templates file")
        return TemplateSet.from_json(d, str(path))

    def distances(self, curve: Curve) -> dict[str, float]:
        """Distance to each label = the nearest of that label's templates."""
        X = self.normaliser.transform(orient(curve)[0])
        out: dict[str, float] = {}
        for t in self.templates:
            d = phase_frechet(X, t.phases)
            if d < out.get(t.label, np.inf):
                out[t.label] = d
        return out

    def exemplar_distances(self, curve: Curve) -> tuple[float, float, str]:
        """(nearest taught good run, nearest taught failure run, that failure's label); inf
        without exemplars. Runs compete one to one, so a failure class taught from single
        runs is not favoured over the ok class's averaged templates."""
        if not self.exemplars:
            return np.inf, np.inf, ""
        X = self.normaliser.transform(orient(curve)[0])
        d_ok, d_f, lab_f = np.inf, np.inf, ""
        for lab, P in self.exemplars:
            if lab == self.ok_label:
                d_ok = min(d_ok, phase_frechet(X, P, d_ok))
            else:
                d = phase_frechet(X, P, d_f)
                if d < d_f:
                    d_f, lab_f = d, lab
        return float(d_ok), float(d_f), lab_f

    def template_distances(self, curve: Curve) -> list[float]:
        return self.phases_and_distances(curve)[1]

    def phases_and_distances(self, curve: Curve) -> tuple[int, list[float]]:
        """(number of phases the curve reached, distance to every template); the curve is taken
        along its own direction (``conformal.orient``)."""
        X = self.normaliser.transform(orient(curve)[0])
        return len(X), [phase_frechet(X, t.phases) for t in self.templates]


def cluster_references(X: list[list[np.ndarray]], k: int) -> list[list[int]]:
    """Split one class's reference curves into at most k groups (greedy k-centre on the
    phase-aligned Fréchet distance, then nearest-centre assignment). Groups of spread-out
    curves (prevailing torque, head-contact angle) each get their own template."""
    n = len(X)
    if n <= 1 or k <= 1:
        return [list(range(n))]
    D = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            D[i, j] = D[j, i] = phase_frechet(X[i], X[j])
    centres = [int(np.argmin(D.sum(axis=1)))]
    while len(centres) < min(k, n):
        far = D[:, centres].min(axis=1)
        centres.append(int(np.argmax(far)))
    assign = np.argmin(D[:, centres], axis=1)
    return [list(np.nonzero(assign == c)[0]) for c in range(len(centres)) if np.any(assign == c)]


def fit_templates(curves: list[Curve], degree="auto", shape: str = "monotone", mode: str = "phase",
                  points_per_phase: int = 64, reject_factor: float = 3.0, ok_label: str = "ok",
                  screw_type: str = "default", max_per_class: int = 8, alpha: float = DEFAULT_ALPHA,
                  use_peak: bool = True) -> TemplateSet:
    """Templates for one screw type from reference curves (needs an ``ok`` class; good runs
    alone are enough): every curve is taken along its own direction; the ok class gets a
    leave-one-out conformal acceptance (``quality.conformal``) at significance ``alpha``."""
    from .teaching import fit_teaching
    from .teaching_notes import release_record

    if not curves:
        raise InputError("fit", "input", "no reference curves")
    if not 0.0 < float(alpha) < 1.0:
        raise InputError("fit", "alpha", f"significance must lie between 0 and 1, got {alpha!r}")
    curves = [orient(c)[0] for c in curves]
    labels = sorted({c.label for c in curves if c.label})
    if ok_label not in labels:
        raise InputError("fit", "label", f"no {ok_label!r} reference curves among labels {labels}")
    if degree != "auto":
        try:
            degree = int(degree)
        except (TypeError, ValueError):
            raise InputError("fit", "degree", f"expected 'auto' or an integer, got {degree!r}") from None
        if not 0 <= degree <= 20:
            raise InputError("fit", "degree", "degree must be between 0 and 20")
    norm = fit_normaliser(curves, mode=mode, points_per_phase=points_per_phase, ok_label=ok_label)
    X = [norm.transform(c) for c in curves]
    by_stop: dict[tuple[str, int], list[int]] = {}
    for i, c in enumerate(curves):
        by_stop.setdefault((c.label, len(X[i])), []).append(i)
    templates, members = [], []
    for (label, nph), idx in sorted(by_stop.items()):
        for cl in cluster_references([X[i] for i in idx], max_per_class):
            members.append([idx[j] for j in cl])
            templates.append(fit_template(label, [X[idx[j]] for j in cl], degree, shape, points_per_phase))
    ts = TemplateSet(norm, templates, screw_type, ok_label, reject_factor)
    # reject radius per label: reject_factor x the largest leave-one-out nearest-neighbour
    # distance among that label's reference curves -- how far a new curve of the class may
    # plausibly lie from what was seen (its own template is fitted to it, so it cannot tell)
    for label in labels:
        idx = [i for i, c in enumerate(curves) if c.label == label]
        loo = []
        for i in idx:
            others = [phase_frechet(X[i], X[j]) for j in idx if j != i]
            own = min(phase_frechet(X[i], t.phases) for t in templates if t.label == label)
            loo.append(max(min(others), own) if others else own)
        r = float(reject_factor * max(max(loo), 0.05))
        for t in templates:
            if t.label == label:
                t.reject_radius = r
    # failure templates as close to an ok template (same phases) as good runs are to each other
    # (the ok class's leave-one-out spacing, radius / reject_factor) differ from good
    # runs only in level (CS351: shut-off torque outside the window); the window guard judges those
    # (or that claims an ok reference curve: nearer to it than that curve's own ok template)
    oks = [t for t in templates if t.label == ok_label]
    ok_refs = [i for i, c in enumerate(curves) if c.label == ok_label]
    own = {i: min((phase_frechet(X[i], o.phases) for o in oks if o.n_phases == len(X[i])), default=np.inf)
           for i in ok_refs}
    for t in templates:
        if t.label != ok_label:
            inside = any(o.n_phases == t.n_phases and phase_frechet(t.phases, o.phases) <= o.reject_radius / reject_factor
                         for o in oks)
            claims = any(len(X[i]) == t.n_phases and phase_frechet(X[i], t.phases) < own[i] for i in ok_refs)
            t.shape_separable = not (inside or claims)
    ts.window_guard = any(not t.shape_separable for t in templates)
    ts.exemplars = [(c.label, X[i]) for i, c in enumerate(curves)]
    ts.teaching = fit_teaching([c for c in curves if c.label == ok_label], norm)
    ts.release = release_record([c for c in curves if c.label == ok_label])
    ts.acceptance = _ok_acceptance(curves, X, templates, members, ok_label, degree, shape, points_per_phase,
                                   alpha, use_peak)
    ts.meta = {"n_train": len(curves), "labels": {lab: sum(c.label == lab for c in curves) for lab in labels},
               "degree": degree, "shape": shape, "max_per_class": max_per_class}
    return ts


def _ok_acceptance(curves, X, templates, members, ok_label, degree, shape, points, alpha, use_peak) -> dict:
    """Leave-one-out nearest-ok-template distance of every good reference curve: its own
    template refitted without it (same degrees), a singleton template dropped."""
    ok_t = [k for k, t in enumerate(templates) if t.label == ok_label]
    ok_idx = [i for i, c in enumerate(curves) if c.label == ok_label]
    d_loo = []
    for i in ok_idx:
        best = np.inf
        for k in ok_t:
            t = templates[k]
            if t.n_phases != len(X[i]):
                continue
            if i in members[k]:
                rest = [j for j in members[k] if j != i]
                if not rest:
                    continue
                t = fit_template(ok_label, [X[j] for j in rest], degree, shape, points, fixed_degrees=t.degrees)
            best = min(best, phase_frechet(X[i], t.phases, best))
        d_loo.append(best)
    # taught failures that stopped like a good run: their nearest-ok-template distance and levels
    fail = [i for i, c in enumerate(curves) if c.label != ok_label]
    d_f = [min((phase_frechet(X[i], templates[k].phases) for k in ok_t if templates[k].n_phases == len(X[i])),
               default=np.inf) for i in fail]
    peaks = [curves[i].torque_Nm.max() for i in ok_idx]
    thr, snug = angle_threshold(peaks), snug_torque(peaks)
    F_f = [features(curves[i], thr, snug) for i in fail]
    return calibrate(np.array(d_loo), np.array([features(curves[i], thr, snug) for i in ok_idx]), alpha, use_peak,
                     failures=(d_f, F_f), threshold_Nm=thr, snug_Nm=snug)


def calibrate_acceptance(ts: TemplateSet, good: list[Curve], alpha: float | None = None,
                         combine: str = COMBINE, failures: list[Curve] | None = None) -> TemplateSet:
    """Re-calibrate the ok accept region of ``ts`` on separate good runs (split conformal): each
    run's distance to its nearest ok template (none of them saw it) and its level features;
    ``failures`` (the taught failure runs) bound it as in ``fit_templates``.
    Why: templates from a handful of runs (8, as the paper) leave alpha unattainable by
    leave-one-out; a larger set of good runs, not used for the shapes, makes it exact."""
    if not good:
        raise InputError("calibrate", "input", "no good runs to calibrate on")
    for c in good:
        if c.label and c.label != ts.ok_label:
            raise InputError(c.source or "calibrate", "label", f"calibration runs must be good ({ts.ok_label!r}), "
                                                               f"this one is labelled {c.label!r}")
    a = float(ts.acceptance["alpha"] if alpha is None and ts.acceptance else (alpha or DEFAULT_ALPHA))
    oks = [t for t in ts.templates if t.label == ts.ok_label]
    peaks = [orient(c)[0].torque_Nm.max() for c in good]
    thr, snug = angle_threshold(peaks), snug_torque(peaks)

    def d_and_f(curves):
        d, F = [], []
        for c in curves:
            oc = orient(c)[0]
            X = ts.normaliser.transform(oc)
            best = np.inf
            for t in oks:
                if t.n_phases == len(X):
                    best = min(best, phase_frechet(X, t.phases, best))
            d.append(best)
            F.append(features(oc, thr, snug))
        return d, F
    d, F = d_and_f(good)
    fails = [c for c in (failures or []) if c.label != ts.ok_label]
    use_level = not ts.acceptance or ts.acceptance.get("scale_low", [0])[0] is not None
    ts.acceptance = calibrate(np.array(d), np.array(F), a, use_level, combine,
                              method=f"split conformal on {len(good)} separate good runs",
                              failures=d_and_f(fails) if fails else None, threshold_Nm=thr, snug_Nm=snug)
    return ts


# the simulated cell's synthetic templates live in quality/synthetic_templates.py; importable from here
from .synthetic_templates import _cache_dir, default_synthetic_templates, synthetic_cache_key  # noqa: E402,F401
