"""Cached cases of the leave-one-family-out judgement bench, for quick iteration on the verdict.

``bench_quality_families.py`` fits templates and computes every test curve's distances again on
each run (minutes on a loaded machine). This keeps, per (family, protocol, draw, size), the fitted
template set, the training and test curves, the baselines' scores and every test curve's
distances (the expensive part) in ``out/bench_quality/cases/``; a decision rule that reads only
distances and level features is then re-scored on all of them in seconds::

    python bench/bench_quality_cases.py --build --repeats 2     # once (the families bench's runs)
    python bench/bench_quality_cases.py                          # the default verdict on every case
    python bench/bench_quality_cases.py --family cs351-csv        # one family
    python bench/bench_quality_cases.py --baselines               # and the baselines beside it

The cache is keyed by the code of quality/ (a changed fit or normalisation rebuilds it).
"""
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import argparse  # noqa: E402
import hashlib  # noqa: E402
import pickle  # noqa: E402
import time  # noqa: E402

import bench_quality_families as bf  # noqa: E402
from quality.templates import fit_templates  # noqa: E402
from quality.verdict import classify_curve, classify_radius, teaching_label  # noqa: E402

CASES = bf.OUT / "cases"
FIT_MODULES = ("normalise.py", "frechet.py", "templates.py", "curve.py", "readers.py", "process_model.py",
               "alt_process.py", "teaching.py", "polyfit.py")


def code_key() -> str:
    """Hash of the modules a case's fit and distances depend on (not the decision rule)."""
    h = hashlib.sha256()
    for m in FIT_MODULES:
        h.update((ROOT / "quality" / m).read_bytes())
    return h.hexdigest()[:12]


def family_splits(names, reps, n_test=60, sizes=("M2", "M3", "M5")):
    """(family, good_only, rep, part, train, test, steps, multiclass) as the families bench draws them."""
    fams = {}
    if any(n.startswith("cs351") for n in names):
        if "cs351-json" in names:
            js = bf.cs351_family(False, None)
            if js is not None:
                fams["cs351-json"] = ("real", lambda rep, g, js=js: [bf.split_cs351(js, rep, g)], True)
        if "cs351-csv" in names:
            cs = bf.cs351_family(True, None)
            if cs is not None:
                fams["cs351-csv"] = ("real", lambda rep, g, cs=cs: [bf.split_cs351(cs, rep, g)], False)
    for name, gen, steps in (("vdi2230", bf.synthetic_curves, True), ("forming", bf.forming_curves, False)):
        if name in names:
            fams[name] = ("synthetic", (lambda gen: lambda rep, g: [
                bf.synthetic_split(gen, s, rep, g, n_test) for s in sizes])(gen), steps)
    for fam in names:
        if fam not in fams:
            continue
        kind, split, steps = fams[fam]
        for good_only in (False, True):
            for rep in range(reps):
                for part, (tr, te) in enumerate(split(rep, good_only)):
                    yield fam, good_only, rep, part, tr, te, steps, kind == "synthetic"


def case_path(fam, good_only, rep, part) -> Path:
    """Where a case is cached (``$SCREWCELL_CASES_KEY`` reads the cases of another code key, e.g.
    after a change that cannot alter distances; the acceptance is recalibrated when judged)."""
    key = os.environ.get("SCREWCELL_CASES_KEY") or code_key()
    return CASES / key / f"{fam}-{'good' if good_only else 'lab'}-{rep}-{part}.pkl"


def build(names, reps):
    t0 = time.perf_counter()
    for fam, g, rep, part, train, test, steps, multi in family_splits(names, reps):
        p = case_path(fam, g, rep, part)
        if p.exists():
            continue
        tr = [bf.bare(c, steps) for c in train]
        for a, c in zip(tr, train):
            a.label = c.label
        te = [bf.bare(c, steps) for c in test]
        truth = [c.label for c in test]
        ts = fit_templates(tr)
        memo = {"phases_and_distances": {}, "exemplar_distances": {}}
        for c in te:
            k = curve_key(c)
            memo["phases_and_distances"][k] = ts.phases_and_distances(c)
            memo["exemplar_distances"][k] = ts.exemplar_distances(c)
        install(ts, memo)
        mc = multi and not g
        base = {"1-NN": bf.score(truth, bf.nn_predict(tr, te, g), mc),
                "windows": bf.score(truth, [teaching_label(c, ts) for c in te], False),
                "previous": bf.score(truth, [classify_radius(c, ts, guard=False).label for c in te], mc),
                "previous+guard": bf.score(truth, [classify_radius(c, ts, guard=True).label for c in te], mc)}
        for name in memo:
            delattr(ts, name)
        p.parent.mkdir(parents=True, exist_ok=True)
        with open(p.with_suffix(".tmp"), "wb") as fh:
            pickle.dump({"fam": fam, "good_only": g, "rep": rep, "part": part, "train": tr, "test": te,
                         "truth": truth, "ts": ts, "memo": memo, "baselines": base, "multiclass": mc}, fh)
        os.replace(p.with_suffix(".tmp"), p)
        print(f"  {fam:11s} {'good-only' if g else 'labelled':9s} rep {rep} part {part}: {len(tr)} train, "
              f"{len(te)} test, {time.perf_counter() - t0:5.0f} s", flush=True)


def curve_key(c):
    return hash((c.angle_deg.tobytes(), c.torque_Nm.tobytes(), None if c.step is None else c.step.tobytes()))


def install(ts, memo):
    for name, m in memo.items():
        f = getattr(type(ts), name)

        def cached(curve, f=f, m=m, ts=ts):
            k = curve_key(curve)
            if k not in m:
                m[k] = f(ts, curve)
            return m[k]
        setattr(ts, name, cached)


def load(names, reps):
    out = []
    for fam, g, rep, part, *_ in family_splits_index(names, reps):
        p = case_path(fam, g, rep, part)
        if p.exists():
            with open(p, "rb") as fh:
                c = pickle.load(fh)
            install(c["ts"], c["memo"])
            # the accept region with the current decision code (the cache key covers only the fit)
            c["ts"].acceptance = bf.recalibrations(c["ts"], c["train"])[bf.conformal.ANGLE_THRESHOLD_FRAC]
            out.append(c)
    return out


def family_splits_index(names, reps):
    parts = {"cs351-json": 1, "cs351-csv": 1, "vdi2230": 3, "forming": 3}
    for fam in names:
        for g in (False, True):
            for rep in range(reps):
                for part in range(parts[fam]):
                    yield fam, g, rep, part


def judge(case, classify=classify_curve, **kw):
    """Score of ``classify`` (default: the current verdict) on one cached case."""
    pred = [classify(c, case["ts"], **kw).label for c in case["test"]]
    return bf.score(case["truth"], pred, case["multiclass"]), pred


def _mean(rs):
    return {q: sum(r[q] for r in rs) / len(rs) for q in rs[0]}


def _cell(m):
    return (f"{100 * m['binary']:.1f}" + (f" / {100 * m['multiclass']:.1f}" if "multiclass" in m else "")
            + f" ({100 * m['false_accept']:.1f}, {100 * m['false_reject']:.1f})")


def table(cases, classify=classify_curve, baselines=False, **kw):
    rows, base = {}, {}
    if not cases:
        sys.exit("bench_quality_cases: no cached cases in this checkout: build them first with "
                 "python bench/bench_quality_cases.py --build (or run bench/bench_quality_families.py)")
    for c in cases:
        r, _ = judge(c, classify, **kw)
        rows.setdefault((c["fam"], c["good_only"]), []).append(r)
        base.setdefault((c["fam"], c["good_only"]), []).append(c["baselines"])
    for (fam, g), rs in rows.items():
        m = _mean(rs)
        print(f"{fam:11s} {'good-only' if g else 'labelled':9s} binary {100 * m['binary']:5.1f}"
              + (f" / {100 * m['multiclass']:5.1f}" if "multiclass" in m else "        ")
              + f"  FA {100 * m['false_accept']:4.1f}  FR {100 * m['false_reject']:4.1f}  ({len(rs)} cases)")
    if baselines:   # the baselines scored when the cases were built, beside the verdict re-scored now
        names = list(next(iter(base.values()))[0])
        print("\n| family | teaching | " + " | ".join(names) + " | default verdict |\n|---|---|" + "---|" * (len(names) + 1))
        for (fam, g), rs in rows.items():
            b = base[(fam, g)]
            print(f"| {fam} | {'good-only 40' if g else 'labelled'} | "
                  + " | ".join(_cell(_mean([x[n] for x in b])) for n in names) + f" | {_cell(_mean(rs))} |")
    return rows


def snug_arg(x: str):
    return None if x.lower() == "none" else float(x)


def set_clamp_snug(frac, tail=None) -> None:
    """Judge with this clamp-angle snug fraction (-1: the default) and tail weight (None: the
    default); the cached cases are recalibrated with them when loaded."""
    from quality import level_features
    cf = bf.conformal
    if frac is None or frac >= 0:
        level_features.CLAMP_SNUG_FRAC = frac
    if tail is not None:
        for name in ("SMALL_N_TAIL", "SMALL_N_TAIL_LABELLED"):
            w = list(getattr(cf, name))[:3]
            setattr(cf, name, tuple(w + [w[-1]] * (3 - len(w)) + [float(tail)]))
    print(f"clamp angle from {level_features.CLAMP_SNUG_FRAC} x median shut-off torque; tails {cf.SMALL_N_TAIL} "
          f"(good-only), {cf.SMALL_N_TAIL_LABELLED} (labelled)", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", action="store_true", help="fit and cache the cases not cached yet")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--family", action="append", help="only this family (repeatable)")
    ap.add_argument("--baselines", action="store_true", help="also a markdown table with the cached baselines")
    ap.add_argument("--clamp-snug", type=snug_arg, default=-1.0, metavar="FRAC|none",
                    help="the clamp angle's snug torque / median shut-off (default conformal.CLAMP_SNUG_FRAC)")
    ap.add_argument("--expected", action="store_true",
                    help="also the leave-one-out expected false-reject rate of each case beside the measured one")
    ap.add_argument("--clamp-tail", type=float, default=None, metavar="W",
                    help="tail weight of the clamp-angle window (default: as the angle window's)")
    a = ap.parse_args(argv)
    set_clamp_snug(a.clamp_snug, a.clamp_tail)
    names = a.family or ["cs351-json", "cs351-csv", "vdi2230", "forming"]
    if a.build:
        build(names, a.repeats)
    cases = load(names, a.repeats)
    scored = table(cases, baselines=a.baselines)
    if a.expected:
        expected_table(cases, scored)


def expected_table(cases, scored):
    """quality/expected_rejects.py's estimate at teaching time against the false rejects measured
    on each case's fresh good test runs (mean over the cases of a family and protocol); ``scored``:
    ``table``'s verdict scores, per (family, protocol) in case order."""
    from quality.expected_rejects import expected_false_reject

    rows, seen = {}, {}
    for c in cases:
        key = (c["fam"], c["good_only"])
        r = scored[key][seen.setdefault(key, 0)]
        seen[key] += 1
        fr, k, n = expected_false_reject(c["ts"].acceptance)
        rows.setdefault(key, []).append((fr, r["false_reject"], c["ts"].acceptance["n"]))
    print("\n| family | teaching | good runs taught | expected false rejects (leave-one-out) | measured on fresh good runs |"
          "\n|---|---|---|---|---|")
    for (fam, g), v in rows.items():
        e = sum(x[0] for x in v) / len(v)
        m = sum(x[1] for x in v) / len(v)
        print(f"| {fam} | {'good-only' if g else 'labelled'} | {v[0][2]} | {100 * e:.1f} % | {100 * m:.1f} % |")


if __name__ == "__main__":
    main()
