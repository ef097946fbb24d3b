"""Every field of a templates file the judgement reads, checked once, at load.

Why: the verdict reads the acceptance record's arrays with ``zip`` (a shorter array silently drops
a window: one missing entry of ``feature_median`` or one missing column of ``component_scores``
opened the shut-off torque window to +-inf and let 131 of 182 real NOK runs through), takes the
ok class by ``ok_label`` (a label no template carries made every run's nearest good template
"none", so 178 of 182 NOK runs were ok with no accept region applied), and divides by the scales
(an alpha or scale of 0 raised ZeroDivisionError). A file ``quality fit`` wrote passes; an edited
or damaged one is refused in one line naming the field (``models.errors.InputError``).

The numbers are already known finite (``json_strict.first_non_finite`` runs first).
"""
from __future__ import annotations

from numbers import Real

from models.errors import InputError

NORMALISER_MODES = ("phase", "global")


class _Check:
    def __init__(self, path: str):
        self.path = path

    def fail(self, fld: str, msg: str):
        raise InputError(self.path, fld, f"{msg}: the templates file is damaged or was edited (refit with 'quality fit')")

    def number(self, v, fld: str, low=None, high=None, low_open=False, high_open=False) -> float:
        if isinstance(v, bool) or not isinstance(v, Real):
            self.fail(fld, f"expected a number, got {v!r}")
        x = float(v)
        if low is not None and (x <= low if low_open else x < low):
            self.fail(fld, f"{x:g} is {'not above' if low_open else 'below'} {low:g}")
        if high is not None and (x >= high if high_open else x > high):
            self.fail(fld, f"{x:g} is {'not below' if high_open else 'above'} {high:g}")
        return x

    def integer(self, v, fld: str, low: int = 0) -> int:
        if isinstance(v, bool) or not isinstance(v, Real) or float(v) != int(v):
            self.fail(fld, f"expected a whole number, got {v!r}")
        if int(v) < low:
            self.fail(fld, f"{int(v)} is below {low}")
        return int(v)

    def boolean(self, v, fld: str) -> bool:
        if not isinstance(v, bool):
            self.fail(fld, f"expected true or false, got {v!r}")
        return v

    def string(self, v, fld: str) -> str:
        if not isinstance(v, str) or not v:
            self.fail(fld, f"expected a non-empty string, got {v!r}")
        return v

    def array(self, v, fld: str, length: int | None = None, what: str = "") -> list:
        if not isinstance(v, list):
            self.fail(fld, f"expected a list, got {type(v).__name__}")
        if length is not None and len(v) != length:
            self.fail(fld, f"{len(v)} entries, expected {length}{' (' + what + ')' if what else ''}")
        return v

    def dict_(self, v, fld: str, keys=()) -> dict:
        """An object holding every one of ``keys``."""
        if not isinstance(v, dict):
            self.fail(fld, f"expected an object, got {type(v).__name__}")
        for key in keys:
            if key not in v:
                self.fail(f"{fld}.{key}", "missing")
        return v

    def points(self, v, fld: str) -> None:
        """A list of [angle, torque] pairs, at least one."""
        self.array(v, fld)
        if not v:
            self.fail(fld, "no points")
        for i, p in enumerate(v):
            if not (isinstance(p, list) and len(p) == 2):
                self.fail(f"{fld}[{i}]", f"expected an [angle, torque] pair, got {p!r}")
            self.number(p[0], f"{fld}[{i}]"), self.number(p[1], f"{fld}[{i}]")


def validate_templates(doc: dict, path: str = "templates") -> None:
    """Refuse (``InputError`` naming the field) a templates file the judgement could misread."""
    c = _Check(path)
    c.dict_(doc, "file")
    ok_label = c.string(doc.get("ok_label", "ok"), "ok_label")
    c.string(doc.get("screw_type", "default"), "screw_type")
    c.number(doc.get("reject_factor", 2.0), "reject_factor", 0.0, low_open=True)
    c.boolean(doc.get("window_guard", False), "window_guard")
    if "meta" in doc and doc["meta"] is not None:
        c.dict_(doc["meta"], "meta")
    _normaliser(c, doc.get("normaliser"))
    labels = _templates(c, doc.get("templates"))
    if ok_label not in labels:
        c.fail("ok_label", f"{ok_label!r} names no template (the templates are labelled {', '.join(sorted(labels))}); "
                           "without an ok template no run can be judged against the good runs")
    _exemplars(c, doc.get("exemplars"), labels)
    _teaching(c, doc.get("teaching"))
    _release(c, doc.get("release"))
    acc = doc.get("acceptance")
    if acc is not None:
        _acceptance(c, c.dict_(acc, "acceptance"), doc.get("meta") or {})


def _normaliser(c: _Check, n) -> None:
    n = c.dict_(n, "normaliser")
    if "torque_scale_Nm" not in n or "phase_angle_scale_deg" not in n:
        c.fail("normaliser", "torque_scale_Nm and phase_angle_scale_deg are required")
    c.number(n["torque_scale_Nm"], "normaliser.torque_scale_Nm", 0.0, low_open=True)
    for i, x in enumerate(c.array(n["phase_angle_scale_deg"], "normaliser.phase_angle_scale_deg")):
        c.number(x, f"normaliser.phase_angle_scale_deg[{i}]", 0.0, low_open=True)
    mode = n.get("mode", "phase")
    if mode not in NORMALISER_MODES:
        c.fail("normaliser.mode", f"{mode!r} is not one of {', '.join(NORMALISER_MODES)}")
    c.number(n.get("global_angle_scale_deg", 1.0), "normaliser.global_angle_scale_deg", 0.0, low_open=True)
    c.integer(n.get("points_per_phase", 64), "normaliser.points_per_phase", 2)
    c.boolean(n.get("trim_release", True), "normaliser.trim_release")


def _templates(c: _Check, ts) -> set[str]:
    c.array(ts, "templates")
    if not ts:
        c.fail("templates", "no templates")
    labels = set()
    for i, t in enumerate(ts):
        f = f"templates[{i}]"
        c.dict_(t, f, ("label", "n_phases", "phases", "degrees", "coeffs", "extents", "monotone", "n_train"))
        labels.add(c.string(t["label"], f"{f}.label"))
        nph = c.integer(t["n_phases"], f"{f}.n_phases", 1)
        for key in ("phases", "degrees", "coeffs", "extents", "monotone"):
            c.array(t[key], f"{f}.{key}", nph, f"one per phase: n_phases is {nph}")
        for s in range(nph):
            c.points(t["phases"][s], f"{f}.phases[{s}]")
            deg = c.integer(t["degrees"][s], f"{f}.degrees[{s}]", 0)
            co = c.array(t["coeffs"][s], f"{f}.coeffs[{s}]")
            if len(co) != deg + 1:
                c.fail(f"{f}.coeffs[{s}]", f"{len(co)} coefficients for degree {deg} (expected {deg + 1})")
            for j, x in enumerate(co):
                c.number(x, f"{f}.coeffs[{s}][{j}]")
            c.number(t["extents"][s], f"{f}.extents[{s}]", 0.0)
            c.boolean(t["monotone"][s], f"{f}.monotone[{s}]")
        c.integer(t["n_train"], f"{f}.n_train", 1)
        if "reject_radius" in t:
            c.number(t["reject_radius"], f"{f}.reject_radius", 0.0, low_open=True)
        c.boolean(t.get("shape_separable", True), f"{f}.shape_separable")
    return labels


def _exemplars(c: _Check, ex, labels: set[str]) -> None:
    if ex is None:
        return
    c.array(ex, "exemplars")
    for i, e in enumerate(ex):
        f = f"exemplars[{i}]"
        c.dict_(e, f)
        lab = c.string(e.get("label"), f"{f}.label")
        if lab not in labels:
            c.fail(f"{f}.label", f"{lab!r} is no template's label ({', '.join(sorted(labels))})")
        c.array(e.get("phases"), f"{f}.phases")
        if not e["phases"]:
            c.fail(f"{f}.phases", "no phases")
        for s, p in enumerate(e["phases"]):
            c.points(p, f"{f}.phases[{s}]")


def _window(c: _Check, w, fld: str) -> None:
    c.array(w, fld, 2, "low, high")
    lo, hi = c.number(w[0], f"{fld}[0]"), c.number(w[1], f"{fld}[1]")
    if lo > hi:
        c.fail(fld, f"inverted window {lo:g}-{hi:g}")


def _teaching(c: _Check, t) -> None:
    if t is None:
        return
    c.dict_(t, "teaching", ("threshold_Nm", "torque_window_Nm", "angle_window_deg"))
    c.number(t["threshold_Nm"], "teaching.threshold_Nm", 0.0, low_open=True)
    _window(c, t["torque_window_Nm"], "teaching.torque_window_Nm")
    _window(c, t["angle_window_deg"], "teaching.angle_window_deg")
    if "guard_torque_window_Nm" in t:
        _window(c, t["guard_torque_window_Nm"], "teaching.guard_torque_window_Nm")


def _release(c: _Check, r) -> None:
    """The taught good runs' release after their peak (``teaching_notes.release_record``)."""
    if r is None:
        return
    c.dict_(r, "release", ("largest_end_frac", "limit_frac", "n"))
    c.number(r["largest_end_frac"], "release.largest_end_frac", 0.0, 1.0)
    c.number(r["limit_frac"], "release.limit_frac", 0.0, 1.0, low_open=True, high_open=True)
    c.integer(r["n"], "release.n", 1)


def _acceptance(c: _Check, a: dict, meta: dict) -> None:
    from .conformal import COMBINES
    from .edges import FAILURE_EDGES

    c.dict_(a, "acceptance", ("alpha", "n", "scale_shape", "feature_median", "scale_low", "scale_high", "component_scores"))
    if "method" in a:
        c.string(a["method"], "acceptance.method")
    comb = a.get("combine", "bonferroni")
    if comb not in COMBINES:
        c.fail("acceptance.combine", f"{comb!r} is not one of {', '.join(COMBINES)}")
    sides = a.get("sides", "pooled")
    if sides not in ("pooled", "mondrian"):
        c.fail("acceptance.sides", f"{sides!r} is not one of pooled, mondrian")
    fe = a.get("failure_edges")
    if fe not in (None, False) and fe not in FAILURE_EDGES:
        c.fail("acceptance.failure_edges", f"{fe!r} is not one of {', '.join(FAILURE_EDGES)}")
    c.number(a["alpha"], "acceptance.alpha", 0.0, 1.0, low_open=True, high_open=True)
    n = c.integer(a["n"], "acceptance.n", 1)
    c.number(a["scale_shape"], "acceptance.scale_shape", 0.0, low_open=True)
    thr = a.get("angle_threshold_Nm")
    if thr is not None:
        c.number(thr, "acceptance.angle_threshold_Nm", 0.0, low_open=True)
    snug = a.get("clamp_snug_Nm")
    if snug is not None:
        c.number(snug, "acceptance.clamp_snug_Nm", 0.0, low_open=True)
        if thr is not None and snug >= thr:
            c.fail("acceptance.clamp_snug_Nm", f"{snug:g} Nm is not below angle_threshold_Nm {thr:g} Nm")
    # how many level features the verdict measures (``level_features.acc_features``)
    k = 3 if thr is not None and snug is not None else 2
    med = c.array(a["feature_median"], "acceptance.feature_median")
    if len(med) != k:
        why = ("clamp_snug_Nm is missing" if len(med) == 3 and thr is not None and snug is None else
               f"the verdict measures {k} level features")
        c.fail("acceptance.feature_median", f"{len(med)} entries, expected {k} ({why})")
    for j, x in enumerate(med):
        c.number(x, f"acceptance.feature_median[{j}]")
    if "features" in a:
        for j, x in enumerate(c.array(a["features"], "acceptance.features", k, "one per level feature")):
            c.string(x, f"acceptance.features[{j}]")
    lo = c.array(a["scale_low"], "acceptance.scale_low", k, "one per level feature")
    hi = c.array(a["scale_high"], "acceptance.scale_high", k, "one per level feature")
    level = [x is not None for x in lo + hi]
    if any(level) and not all(level):
        c.fail("acceptance.scale_low", "some level scales are null and others not (all null: shape only)")
    if all(level):
        for j in range(k):
            # a deviation's scale: a window's edge lies median -/+ radius x scale, so a scale <= 0
            # inverts the window (or divides by zero)
            c.number(lo[j], f"acceptance.scale_low[{j}]", 0.0, low_open=True)
            c.number(hi[j], f"acceptance.scale_high[{j}]", 0.0, low_open=True)
    m = k + 1
    if "components" in a:
        c.array(a["components"], "acceptance.components", m, "the shape and one per level feature")
    cols = c.array(a["component_scores"], "acceptance.component_scores", m, "the shape and one per level feature")
    if isinstance(cols[0], list) and len(cols[0]) != n:
        c.fail("acceptance.n", f"{n} calibration runs, but the record holds {len(cols[0])} calibration scores")
    for j, col in enumerate(cols):
        _scores(c, col, f"acceptance.component_scores[{j}]", n)
    if "component_sides" in a and a["component_sides"] is not None:
        sd = c.array(a["component_sides"], "acceptance.component_sides", m, "the shape and one per level feature")
        for j, col in enumerate(sd):
            _sides(c, col, f"acceptance.component_sides[{j}]", n)
    margin = a.get("margin")
    if margin is not None:
        _margin(c, margin, "acceptance.margin", m)
    fs = a.get("failure_scores")
    if fs is not None:
        c.array(fs, "acceptance.failure_scores")
        for q, row in enumerate(fs):
            _scores(c, row, f"acceptance.failure_scores[{q}]", m)
        fsd = c.array(a.get("failure_sides"), "acceptance.failure_sides", len(fs), "one per taught failure run")
        for q, row in enumerate(fsd):
            _sides(c, row, f"acceptance.failure_sides[{q}]", m)
        if a.get("failure_distances") is not None:
            _scores(c, a["failure_distances"], "acceptance.failure_distances", len(fs))
    c.boolean(a.get("failure_bounds", True), "acceptance.failure_bounds")
    if a.get("d_loo") is not None:
        _scores(c, a["d_loo"], "acceptance.d_loo", n)
    if a.get("feature_loo") is not None:
        F = c.array(a["feature_loo"], "acceptance.feature_loo", n, "one per calibration run: acceptance.n")
        for i, row in enumerate(F):
            c.array(row, f"acceptance.feature_loo[{i}]", k, "one per level feature")
            for j, x in enumerate(row):
                c.number(x, f"acceptance.feature_loo[{i}][{j}]")
    # leave-one-out on the teaching runs: no more calibration runs than the file was taught with
    nt = meta.get("n_train") if isinstance(meta, dict) else None
    if str(a.get("method", "")).startswith("leave-one-out") and isinstance(nt, int) and not isinstance(nt, bool) \
            and n > nt:
        c.fail("acceptance.n", f"{n} calibration runs, but the file was taught with {nt} runs (meta.n_train)")


def _scores(c: _Check, col, fld: str, length: int) -> None:
    """Non-negative scores (null = infinite), ``length`` of them."""
    c.array(col, fld, length)
    for i, x in enumerate(col):
        if x is not None:
            c.number(x, f"{fld}[{i}]", 0.0)


def _sides(c: _Check, col, fld: str, length: int) -> None:
    c.array(col, fld, length)
    for i, x in enumerate(col):
        if isinstance(x, bool) or x not in (-1, 1):
            c.fail(f"{fld}[{i}]", f"a side is -1 or 1, got {x!r}")


def _margin(c: _Check, margin, fld: str, m: int) -> None:
    """Tail weights: 0 = the largest taught deviation, 1 = the fitted tail's alpha quantile."""
    def w(x, f):
        if isinstance(x, list):
            if not 1 <= len(x) <= 2:
                c.fail(f, f"a per-side tail weight is a pair (below, above), got {len(x)} entries")
            for i, y in enumerate(x):
                c.number(y, f"{f}[{i}]", 0.0, 1.0)
        else:
            c.number(x, f, 0.0, 1.0)
    if isinstance(margin, list):
        if not margin or len(margin) > m:
            c.fail(fld, f"{len(margin)} tail weights for {m} components")
        for j, x in enumerate(margin):
            w(x, f"{fld}[{j}]")
    else:
        w(margin, fld)
