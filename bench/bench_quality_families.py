"""Leave-one-family-out judgement bench: four independent families of tightening curves, the
new verdict beside three baselines, every constant chosen on the other families.

Families
- ``cs351-json``: the 1,000 CS351 development runs as exported (with controller steps);
  West & Deuse, HICSS 2024 (pyscrew s01, doi:10.5281/zenodo.14729547, CC-BY-4.0);
- ``cs351-csv``: the same runs written as plain ``angle_deg,torque_Nm`` CSV and read back (no
  step column: phases from the curve alone);
- ``vdi2230``: ``quality/process_model.py`` (hard joint, encoder-sampled, positive signs);
- ``forming``: ``quality/alt_process.py`` (thread-forming into plastic, soft joint, two-stage
  program, time-sampled, negative signs, no step column).

Protocols: *labelled* = 50 runs (40 OK / 10 NOK, stratified) on CS351, 8 per class on synthetic;
*good-only* = 40 good runs. Tested on every other CS351 run, on fresh synthetic runs.
Methods: ``1-NN`` (raw curve resampled by arc length to 200 points, Fréchet, no normalisation;
good-only: reject beyond the largest leave-one-out NN distance), ``windows`` (teaching torque +
angle windows), ``previous`` (radius verdict as the old CLI default, no guard), ``previous+guard``,
``new`` (``classify_curve`` defaults: conformal acceptance).
Constants chosen leave-one-family-out: ``conformal.COMBINE`` (one test of the largest scaled
component, one test per component with Bonferroni, or one joint test of -log min p_j) and ``conformal.SMALL_N_TAIL`` (how far
beyond the largest taught deviation, towards the fitted exponential tail, the limits reach when
there are too few good runs for alpha) and ``conformal.SIDES`` (one radius per window, or each edge
calibrated on the good runs on its side, ``quality/edges.py``), with the labelled variant of
failure-placed edges, from a grid, minimising 10 x false accepts + false
rejects on the *other* three families. The distances to the templates are computed once per test
curve and shared by every variant (same verdicts, a fraction of the time).
Outputs go to ``out/bench_quality/`` (a JSON record and the markdown table).
"""
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # small least-squares fits: threads only contend
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import argparse  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from models import tightening_data_dir  # noqa: E402
from quality import conformal  # noqa: E402
from quality.alt_process import forming_curves  # noqa: E402
from quality.curve import Curve  # noqa: E402
from quality.frechet import frechet_distance  # noqa: E402
from quality.normalise import _resample  # noqa: E402
from quality.process_model import synthetic_curves  # noqa: E402
from quality.readers import read_cs351_json, read_curve, write_csv_curve  # noqa: E402
from quality.templates import fit_templates  # noqa: E402
from quality.verdict import UNKNOWN, classify_curve, classify_radius, teaching_label  # noqa: E402


# A variant: (angle threshold / median shut-off, combine, tail weights (shape, shut-off torque,
# angle), taught-failure bounds, nearest runs or templates, sides, failure-placed edges).
# sides: "pooled" (one radius per component, before this pass) or "mondrian" (each side of a window
# on its own good runs, quality/edges.py); failure edges (labelled teaching only): None, "cap", "any".
# Earlier passes' grids (tail 0 / 0.25 / 0.5 / 1, max, joint weights, threshold 1.0 / 0.5) chose
# the pooled rows kept here; the full grid is in docs/quality.md. Ties go to the first in order.
# Must contain the default (conformal.ANGLE_THRESHOLD_FRAC, COMBINE, SMALL_N_TAIL, SIDES).
T100, T110, T111, T000 = (1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
# one tail weight per side of the angle window (below, above the taught median): late side only,
# its mirror (early side only), and late side with no tail on the shut-off torque's low side
T11L, T11E, T1HL = (1.0, 1.0, (0.0, 1.0)), (1.0, 1.0, (1.0, 0.0)), (1.0, (0.0, 1.0), (0.0, 1.0))
# tails on the shut-off torque only (the default since bench_quality_late.py: the shape's and the
# angle's tails let late-angle faults in), and with the late side of the angle window
T010, T01L = (0.0, 1.0, 0.0), (0.0, 1.0, (0.0, 1.0))
VARIANTS = [(0.85, "bonferroni", T010, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T01L, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T11L, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T11E, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T1HL, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T11L, True, "runs", "mondrian", "cap"),
            (0.85, "bonferroni", T110, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T100, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T111, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T000, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T110, True, "runs", "mondrian", "cap"),
            (0.85, "bonferroni", T111, True, "runs", "mondrian", "cap"),
            (0.85, "bonferroni", T111, True, "runs", "mondrian", "any"),
            (0.7, "bonferroni", T110, True, "runs", "mondrian", None),
            (0.85, "bonferroni", T110, True, "templates", "mondrian", None),
            (0.85, "bonferroni", T100, True, "runs", "pooled", None),
            (0.85, "bonferroni", T110, True, "runs", "pooled", None),
            (0.85, "bonferroni", T111, True, "runs", "pooled", None),
            (0.85, "bonferroni", T110, True, "runs", "pooled", "cap"),
            (0.7, "bonferroni", T110, True, "runs", "pooled", None),
            (0.85, "max", 1.0, True, "runs", "pooled", None),
            (0.85, "joint", T110, True, "runs", "pooled", None),
            (0.85, "joint", T100, True, "runs", "pooled", None)]
FRACS = sorted({v[0] for v in VARIANTS}, reverse=True)
METHODS = ("1-NN", "windows", "previous", "previous+guard", "new")
OUT = ROOT / "out" / "bench_quality"


def bare(c: Curve, steps: bool) -> Curve:
    """What a verdict may see: angle, torque and (if the export has them) the controller steps."""
    return Curve(c.angle_deg, c.torque_Nm, step=c.step if steps else None, source=c.source)


# ------------------------------------------------------------------------------ families

def cs351_family(as_csv: bool, limit: int | None):
    d = tightening_data_dir()
    if d is None:
        return None
    files = sorted(d.glob("*.json"))[:limit]
    C = [read_cs351_json(f) for f in files]
    if as_csv:  # the same runs as a plain two-column export, through the reader
        out = OUT / "cs351-csv"
        out.mkdir(parents=True, exist_ok=True)
        back = []
        for f, c in zip(files, C):
            p = out / (f.stem + ".csv")
            if not p.exists():
                write_csv_curve(p, Curve(c.angle_deg, c.torque_Nm))
            r = read_curve(p)
            r.label = c.label
            back.append(r)
        C = back
    return C


def split_cs351(C, rep, good_only):
    y = np.array([c.label for c in C])
    rng = np.random.default_rng([50, rep, 7])
    ok, nok = np.nonzero(y == "ok")[0], np.nonzero(y == "nok")[0]
    tr = rng.choice(ok, 40, replace=False)
    if not good_only:
        tr = np.concatenate([tr, rng.choice(nok, 10, replace=False)])
    te = np.setdiff1d(np.arange(len(C)), tr)
    return [C[i] for i in tr], [C[i] for i in te]


def synthetic_split(gen, size, rep, good_only, n_test):
    k = int(round(10 * float(size[1:])))          # stable seed per size (str hash is salted)
    tr = gen(size, 8, np.random.default_rng([100, rep, k]))
    if good_only:
        tr = [c for c in gen(size, 40, np.random.default_rng([101, rep, k])) if c.label == "ok"]
    te = gen(size, n_test, np.random.default_rng([200, rep, k]))
    return tr, te


# ------------------------------------------------------------------------------ 1-NN baseline

def raw_points(c: Curve, n: int = 200) -> np.ndarray:
    return _resample(np.column_stack([c.angle_deg, c.torque_Nm]), n)


def nn_predict(train, test, good_only):
    R = [raw_points(c) for c in train]
    labs = [c.label for c in train]
    if good_only:
        loo = [min(frechet_distance(R[i], R[j]) for j in range(len(R)) if j != i) for i in range(len(R))]
        lim = max(loo)
    out = []
    for c in test:
        q = raw_points(c)
        d = [frechet_distance(q, r) for r in R]
        k = int(np.argmin(d))
        out.append(("ok" if d[k] <= lim else UNKNOWN) if good_only else labs[k])
    return out


# ------------------------------------------------------------------------------ scoring

def score(truth, pred, multiclass):
    truth, pred = np.array(truth), np.array(pred)
    good, bad = truth == "ok", truth != "ok"
    acc_ok = pred == "ok"
    r = {"n": int(truth.size), "binary": float(np.mean(acc_ok == good)),
         "false_accept": float(np.mean(acc_ok[bad])) if bad.any() else 0.0,
         "false_reject": float(np.mean(~acc_ok[good])) if good.any() else 0.0}
    if multiclass:
        r["multiclass"] = float(np.mean(pred == truth))
    return r


def _w(m) -> str:
    """Tail weights as text: 1/1/0 (per component), a pair per side as (below|above): 1/1/0|1."""
    if isinstance(m, (list, tuple)):
        return "/".join("|".join(f"{y:g}" for y in x) if isinstance(x, (list, tuple)) else f"{x:g}" for x in m)
    return f"{m:g}"


def vkey(v) -> str:
    return (f"new@thr{v[0]:g}@{v[1]}@{_w(v[2])}" + ("@bounds" if v[3] else "") + f"@{v[4]}"
            + ("" if v[5] == "pooled" else f"@{v[5]}") + (f"@edges-{v[6]}" if v[6] else ""))


def vname(v) -> str:
    return (f"nearest {v[4]}, angle to {v[0]:g} x shut-off, {v[1]}, tail {_w(v[2])}" + (", bounds" if v[3] else "")
            + f", {v[5]}" + (f", edges {v[6]}" if v[6] else ""))


def recalibrations(ts, tr):
    """The template set's acceptance recalibrated for every angle threshold of FRACS: same
    leave-one-out shape distances, level features measured to the other threshold (and the clamp
    angle from ``conformal.CLAMP_SNUG_FRAC``, read at call time: the benches set it to compare)."""
    from quality.conformal import orient
    acc0 = ts.acceptance
    cur = [orient(c)[0] for c in tr]
    ok = [c for c in cur if c.label == ts.ok_label]
    bad = [c for c in cur if c.label != ts.ok_label]
    d_loo = np.array(conformal.finite_or_inf(acc0["d_loo"]))
    d_f = conformal.finite_or_inf(acc0.get("failure_distances", []))
    out = {}
    for f in FRACS:
        thr = conformal.angle_threshold([c.torque_Nm.max() for c in ok], f)
        snug = conformal.snug_torque([c.torque_Nm.max() for c in ok]) if thr is not None else None
        F = np.array([conformal.features(c, thr, snug) for c in ok])
        fails = (d_f, [conformal.features(c, thr, snug) for c in bad]) if bad else None
        out[f] = conformal.calibrate(d_loo, F, acc0["alpha"], failures=fails, threshold_Nm=thr, snug_Nm=snug)
    return out


def memoise_distances(ts) -> None:
    """The verdict variants differ only after the distances: compute those once per curve."""
    for name in ("phases_and_distances", "exemplar_distances"):
        f, memo = getattr(ts, name), {}

        def cached(curve, f=f, memo=memo):
            k = hash((curve.angle_deg.tobytes(), curve.torque_Nm.tobytes(),
                      None if curve.step is None else curve.step.tobytes()))
            if k not in memo:
                memo[k] = f(curve)
            return memo[k]
        setattr(ts, name, cached)


def run_case(train, test, steps, good_only, multiclass):
    tr = [bare(c, steps) for c in train]
    for a, c in zip(tr, train):
        a.label = c.label
    te = [bare(c, steps) for c in test]
    truth = [c.label for c in test]
    ts = fit_templates(tr)
    memoise_distances(ts)
    res = {"1-NN": score(truth, nn_predict(tr, te, good_only), multiclass and not good_only),
           "windows": score(truth, [teaching_label(c, ts) for c in te], False),
           "previous": score(truth, [classify_radius(c, ts, guard=False).label for c in te], multiclass and not good_only),
           "previous+guard": score(truth, [classify_radius(c, ts, guard=True).label for c in te],
                                   multiclass and not good_only)}
    accs = recalibrations(ts, tr)
    from quality import verdict
    keep = verdict.NEAREST
    for v in VARIANTS:
        ts.acceptance = dict(accs[v[0]])
        ts.acceptance["combine"], ts.acceptance["margin"], ts.acceptance["failure_bounds"] = v[1:4]
        ts.acceptance["sides"] = v[5]
        if v[6]:
            ts.acceptance["failure_edges"] = v[6]
        verdict.NEAREST = v[4]
        res[vkey(v)] = score(truth, [classify_curve(c, ts).label for c in te], multiclass and not good_only)
    verdict.NEAREST = keep
    return res


def mean_rows(rows):
    keys = rows[0].keys()
    return {k: {q: float(np.mean([r[k][q] for r in rows])) for q in rows[0][k]} for k in keys}


from quality.verdict import NEAREST  # noqa: E402
DEFAULT = {False: (conformal.ANGLE_THRESHOLD_FRAC, conformal.COMBINE, conformal.SMALL_N_TAIL_LABELLED, True, NEAREST,
                   conformal.SIDES, None),
           True: (conformal.ANGLE_THRESHOLD_FRAC, conformal.COMBINE, conformal.SMALL_N_TAIL, True, NEAREST,
                  conformal.SIDES, None)}
# the previous pass's default (per-side edges, tail 1/1/(0|1) in both protocols), beside the new one
PREVIOUS_DEFAULT = {False: (0.85, "bonferroni", T11L, True, "runs", "mondrian", None),
                    True: (0.85, "bonferroni", T11L, True, "runs", "mondrian", None)}


def variant_table(results) -> str:
    """Every variant on every family (one row per variant): what the choice saw."""
    keys = list(results)
    lines = ["| variant | " + " | ".join(f"{f} {'good-only' if g else 'labelled'}" for f, g in keys) + " |",
             "|---|" + "---|" * len(keys)]
    for v in VARIANTS:
        lines.append(f"| {vname(v)} | " + " | ".join(
            f"{100 * results[k][vkey(v)]['binary']:.1f} ({100 * results[k][vkey(v)]['false_accept']:.1f}, "
            f"{100 * results[k][vkey(v)]['false_reject']:.1f})" for k in keys) + " |")
    return "\n".join(lines)


def render(results, chosen) -> str:
    """README table: the default configuration (``conformal.COMBINE``, ``conformal.SMALL_N_TAIL``)
    and, beside it, the variant chosen on the other three families."""
    cols = list(METHODS[:-1]) + ["last pass (tail 1/1/0|1)", "new (default)", "new, variant chosen on the other families"]
    lines = ["| family | teaching | n test | " + " | ".join(cols) + " |", "|---|---|---|" + "---|" * len(cols)]

    def cell(x):
        s = f"{100 * x['binary']:.1f}"
        if "multiclass" in x:
            s += f" / {100 * x['multiclass']:.1f}"
        return s + f" (FA {100 * x['false_accept']:.1f}, FR {100 * x['false_reject']:.1f})"
    for (fam, good_only), r in results.items():
        ch = tuple(chosen[f"{fam}|{'good-only' if good_only else 'labelled'}"])
        row = [r[m] for m in METHODS[:-1]] + [r[vkey(PREVIOUS_DEFAULT[good_only])], r[vkey(DEFAULT[good_only])], r[vkey(ch)]]
        lines.append(f"| {fam} | {'good-only 40' if good_only else 'labelled'} | {int(r['1-NN']['n'])} | "
                     + " | ".join(cell(x) for x in row[:-1]) + f" | {cell(row[-1])} ({vname(ch)}) |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description="Leave-one-family-out bench of the tightening verdict.")
    ap.add_argument("--quick", action="store_true", help="Fewer repeats, sizes and test curves (a few minutes).")
    ap.add_argument("--repeats", type=int, default=3, help="Training draws per family and protocol.")
    ap.add_argument("--render", action="store_true", help="Only re-print the table of the last run's JSON record.")
    a = ap.parse_args(argv)
    if a.render:
        rec = json.loads((OUT / "families.json").read_text())
        res = {(k.split("|")[0], k.split("|")[1] == "good-only"): v for k, v in rec["results"].items()}
        print(render(res, rec["chosen_margin"]))
        print()
        print(variant_table(res))
        return
    reps = 1 if a.quick else a.repeats
    n_test = 20 if a.quick else 60
    limit = None
    sizes = ("M3",) if a.quick else ("M2", "M3", "M5")
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    families = {}
    js = cs351_family(False, limit)
    if js is not None:
        families["cs351-json"] = ("real", lambda rep, g: split_cs351(js, rep, g), True)
        csv_ = cs351_family(True, limit)
        families["cs351-csv"] = ("real", lambda rep, g: split_cs351(csv_, rep, g), False)
    else:
        print("CS351 data not found: real families skipped")
    for name, gen, steps in (("vdi2230", synthetic_curves, True), ("forming", forming_curves, False)):
        families[name] = ("synthetic", (lambda gen: lambda rep, g: [
            x for s in sizes for x in [synthetic_split(gen, s, rep, g, n_test)]])(gen), steps)
    results = {}
    for fam, (kind, split, steps) in families.items():
        for good_only in (False, True):
            rows = []
            for rep in range(reps):
                sp = split(rep, good_only)
                parts = [sp] if kind == "real" else sp
                for tr, te in parts:
                    rows.append(run_case(tr, te, steps, good_only, kind == "synthetic"))
                    print(f"  {fam:11s} {'good-only' if good_only else 'labelled':9s} rep {rep}: "
                          f"{len(tr)} train, {len(te)} test, {time.perf_counter() - t0:5.0f} s", flush=True)
            results[(fam, good_only)] = mean_rows(rows)
    # leave-one-family-out choice of the variant, per protocol (taught failures exist or not)
    fams = list(families)
    chosen = {}
    for held in fams:
        others = [f for f in fams if f != held]
        for g in (False, True):
            def cost(v):
                return np.mean([10 * results[(f, g)][vkey(v)]["false_accept"] + results[(f, g)][vkey(v)]["false_reject"]
                                for f in others])
            chosen[f"{held}|{'good-only' if g else 'labelled'}"] = list(min(VARIANTS, key=cost))
    table = render(results, chosen)
    print("\nvariant (combine, tail) chosen on the other families:", chosen)
    print(f"binary accuracy [/ multi-class] % (false accepts, false rejects %); default angle to "
          f"{conformal.ANGLE_THRESHOLD_FRAC:g} x shut-off, {conformal.COMBINE}, tail "
          f"weight {_w(conformal.SMALL_N_TAIL)} good-only, {_w(conformal.SMALL_N_TAIL_LABELLED)} labelled with "
          f"taught-failure bounds:\n")
    print(table)
    print("\nevery variant, binary % (FA, FR):\n")
    print(variant_table(results))
    rec = {"chosen_margin": chosen, "results": {f"{f}|{'good-only' if g else 'labelled'}": v for (f, g), v in results.items()},
           "quick": a.quick, "repeats": reps, "seconds": time.perf_counter() - t0}
    stem = "families"
    (OUT / f"{stem}.json").write_text(json.dumps(rec, indent=1))
    (OUT / f"{stem}.md").write_text(table + "\n\n" + variant_table(results) + "\n")
    print(f"\n-> {OUT / (stem + '.json')}, {OUT / (stem + '.md')} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
