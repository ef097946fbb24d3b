"""Late-angle faults (``quality/late_faults.py``) judged by the template sets of the leave-one-family-
out bench: false accepts of each unseen late-angle class under the default tails (``conformal.SMALL_N_TAIL``,
0/1/0 since this bench), the last pass's default (a tail on the late side of the angle window) and
the one before (1, 1, 0), beside the 1-NN.

The template sets, training runs and good test runs are the cached cases of
``bench_quality_cases.py`` (vdi2230 and forming, good-only 40 and labelled 8 per class, draws 0-1,
sizes M2/M3/M5; build them once with ``python bench/bench_quality_cases.py --build``). The late-angle
classes are never taught (labelled teaching taught the five classes of the family only): an
unseen fault, as on a line that has not met it yet. Test runs: ``--n`` per class, size and draw, from
their own random stream ([300, draw, size]); the soft-joint severity sweep draws [301, draw, size, f].
False rejects of each tail setting are re-scored on the cached cases' own test sets, same run::

    python bench/bench_quality_late.py            # --n 20, severity sweep 1.25-6
    python bench/bench_quality_late.py --n 5 --no-sweep
"""
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import bench_quality_cases as bc  # noqa: E402
import bench_quality_families as bf  # noqa: E402
from quality import conformal  # noqa: E402
from quality.late_faults import LATE_CLASSES, forming_late_curves, late_curves, simulate_forming_late, simulate_late  # noqa: E402
from quality.process_model import random_params  # noqa: E402
from quality.verdict import classify_curve  # noqa: E402

SIZES = ("M2", "M3", "M5")
# the default (conformal.SMALL_N_TAIL / _LABELLED, now 0/1/0), the last pass's default (late-side angle
# tail), the one before it, no tail at all, and the shut-off torque's and the late side's tails only
TAILS = {"default": None, "last pass (1/1/0|1)": (1.0, 1.0, (0.0, 1.0)), "before (1/1/0)": (1.0, 1.0, 0.0),
         "no tail (0/0/0)": (0.0, 0.0, 0.0), "0/1/0|1": (0.0, 1.0, (0.0, 1.0))}
SWEEP = (1.25, 1.5, 2.0, 3.0, 6.0)


def verdicts(case, curves, margin):
    ts = case["ts"]
    keep = ts.acceptance.get("margin")
    if margin is not None:
        ts.acceptance["margin"] = margin
    try:
        return [classify_curve(c, ts) for c in curves]
    finally:
        ts.acceptance["margin"] = keep


def late_test(fam, size, rep, n):
    k = int(round(10 * float(size[1:])))
    rng = np.random.default_rng([300, rep, k])
    return late_curves(size, n, rng) if fam == "vdi2230" else forming_late_curves(size, n, rng)


def sweep_test(fam, size, rep, n, f):
    k = int(round(10 * float(size[1:])))
    rng = np.random.default_rng([301, rep, k, int(100 * f)])
    if fam == "vdi2230":
        return [simulate_late("soft_joint", size, rng, f, random_params(rng), float(rng.uniform(0.001, 0.003)))
                for _ in range(n)]
    return [simulate_forming_late("soft_joint", size, rng, f) for _ in range(n)]


def soften(c, f: float, snug_frac: float = 0.5):
    """A real run made softer: the angle turned above ``snug_frac`` x its peak torque stretched by f
    (a resilience in series scales the angle per torque increment; from half the peak, not from head
    contact, so the run's own seating before that is kept as recorded)."""
    a, t = c.angle_deg.copy(), c.torque_Nm
    k = int(np.argmax(np.abs(t)))
    below = np.nonzero(np.abs(t[:k + 1]) < snug_frac * abs(t[k]))[0]
    s = int(below[-1]) if below.size else 0
    a[s + 1:] = a[s] + f * (a[s + 1:] - a[s])
    out = bf.Curve(a, t.copy(), step=c.step, source=c.source)
    out.label = "soft_joint"
    return out


def cs351_soft(n, reps, fs=(1.5, 2.0, 3.0)):
    """CS351's own good test runs softened (never taught), judged by the cached CS351 template sets."""
    cases = bc.load(["cs351-json", "cs351-csv"], reps)
    default = {False: conformal.SMALL_N_TAIL_LABELLED, True: conformal.SMALL_N_TAIL}
    res = {}
    for case in cases:
        rng = np.random.default_rng([302, case["rep"]])
        ok = [c for c, y in zip(case["test"], case["truth"]) if y == "ok"]
        pick = [ok[i] for i in rng.choice(len(ok), min(n, len(ok)), replace=False)]
        prot = "good-only" if case["good_only"] else "labelled"
        for f in fs:
            te = [soften(c, f) for c in pick]
            for name, mg in TAILS.items():
                vs = verdicts(case, te, default[case["good_only"]] if mg is None else mg)
                res.setdefault((case["fam"], prot, f, name), []).extend(v.label == "ok" for v in vs)
        print(f"  {case['fam']} {prot} draw {case['rep']}", flush=True)
    print("\nCS351 good runs softened (angle above half the peak x f), false accepts %:\n")
    print("| family | teaching | f | " + " | ".join(TAILS) + " |\n|---|---|---|" + "---|" * len(TAILS))
    for k in sorted({k[:3] for k in res}):
        print(f"| {k[0]} | {k[1]} | {k[2]:g} | " + " | ".join(
            f"{100 * np.mean(res[k + (n_,)]):.1f} ({len(res[k + (n_,)])})" for n_ in TAILS) + " |")
    return {f"{k[0]}|{k[1]}|{k[2]:g}|{k[3]}": float(np.mean(v)) for k, v in res.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20, help="runs per late class, size and draw")
    ap.add_argument("--no-sweep", action="store_true", help="skip the soft-joint severity sweep")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--cs351", type=int, default=0, metavar="N",
                    help="only: N of CS351's good test runs per case softened (x1.5, 2, 3) and judged")
    ap.add_argument("--quick", action="store_true", help="5 runs per class, one repeat, no severity sweep")
    ap.add_argument("--clamp-snug", type=bc.snug_arg, default=-1.0, metavar="FRAC|none",
                    help="the clamp angle's snug torque / median shut-off (default conformal.CLAMP_SNUG_FRAC)")
    ap.add_argument("--clamp-tail", type=float, default=None, metavar="W",
                    help="tail weight of the clamp-angle window (default: as the angle window's)")
    a = ap.parse_args(argv)
    bc.set_clamp_snug(a.clamp_snug, a.clamp_tail)
    if a.quick:
        a.n, a.repeats, a.no_sweep = min(a.n, 5), 1, True
    t0 = time.perf_counter()
    if a.cs351:
        rec = cs351_soft(a.cs351, a.repeats)
        (bf.OUT / "late_cs351.json").write_text(json.dumps(rec, indent=1))
        print(f"\n-> {bf.OUT / 'late_cs351.json'} ({time.perf_counter() - t0:.0f} s)")
        return
    cases = bc.load(["vdi2230", "forming"], a.repeats)
    if not cases:
        sys.exit("no cached cases: run python bench/bench_quality_cases.py --build --family vdi2230 --family forming")
    default = {False: conformal.SMALL_N_TAIL_LABELLED, True: conformal.SMALL_N_TAIL}
    fa, fr, sw, why = {}, {}, {}, {}
    for i, case in enumerate(cases):
        fam, g, rep, size = case["fam"], case["good_only"], case["rep"], SIZES[case["part"]]
        steps = fam == "vdi2230"
        prot = "good-only" if g else "labelled"
        raw = late_test(fam, size, rep, a.n)
        te = [bf.bare(c, steps) for c in raw]
        for x, c in zip(te, raw):
            x.label = c.label
        nn = bf.nn_predict(case["train"], te, g)
        for name, mg in TAILS.items():
            mgv = default[g] if mg is None else mg
            vs = verdicts(case, te, mgv)
            for c, v, p in zip(te, vs, nn):
                fa.setdefault((fam, prot, c.label, name), []).append(v.label == "ok")
                if name == "default" and v.label != "ok":
                    why.setdefault((fam, prot, c.label), []).append(v.reason.split(";")[0][:60])
            for c, p in zip(te, nn):
                if name == "default":
                    fa.setdefault((fam, prot, c.label, "1-NN"), []).append(p == "ok")
            r, _ = bc.judge(case) if mg is None else judge_margin(case, mgv)
            fr.setdefault((fam, prot, name), []).append(r)
        if not a.no_sweep:
            for f in SWEEP:
                st = [bf.bare(c, steps) for c in sweep_test(fam, size, rep, max(5, a.n // 2), f)]
                for name, mg in TAILS.items():
                    vs = verdicts(case, st, default[g] if mg is None else mg)
                    sw.setdefault((fam, prot, f, name), []).extend(v.label == "ok" for v in vs)
        print(f"  case {i + 1}/{len(cases)} {fam} {prot} draw {rep} {size}: {time.perf_counter() - t0:.0f} s", flush=True)
    methods = ["1-NN"] + list(TAILS)
    print("\nfalse accepts of unseen late-angle faults, % (runs):\n")
    print("| family | teaching | class | " + " | ".join(methods) + " |\n|---|---|---|" + "---|" * len(methods))
    rec = {"fa": {}, "fr": {}, "sweep": {}, "n": a.n}
    for fam in ("vdi2230", "forming"):
        for prot in ("good-only", "labelled"):
            for cls in LATE_CLASSES:
                if (fam, prot, cls, "1-NN") not in fa:
                    continue
                xs = [fa[(fam, prot, cls, m)] for m in methods]
                print(f"| {fam} | {prot} | {cls} | " + " | ".join(f"{100 * np.mean(x):.1f} ({len(x)})" for x in xs) + " |")
                rec["fa"][f"{fam}|{prot}|{cls}"] = {m: float(np.mean(x)) for m, x in zip(methods, xs)}
    print("\nthe same template sets on their cached test sets (five classes + good), binary % (FA, FR):\n")
    print("| family | teaching | " + " | ".join(TAILS) + " |\n|---|---|" + "---|" * len(TAILS))
    for fam in ("vdi2230", "forming"):
        for prot in ("good-only", "labelled"):
            ms = [bc._mean(fr[(fam, prot, n)]) for n in TAILS if (fam, prot, n) in fr]
            if ms:
                print(f"| {fam} | {prot} | " + " | ".join(
                    f"{100 * m['binary']:.1f} ({100 * m['false_accept']:.1f}, {100 * m['false_reject']:.1f})" for m in ms) + " |")
                rec["fr"][f"{fam}|{prot}"] = dict(zip(TAILS, ms))
    if sw:
        print("\nsoft-joint severity sweep (rise angle x f), false accepts %:\n")
        print("| family | teaching | f | " + " | ".join(TAILS) + " |\n|---|---|---|" + "---|" * len(TAILS))
        for fam in ("vdi2230", "forming"):
            for prot in ("good-only", "labelled"):
                for f in SWEEP:
                    if (fam, prot, f, "default") in sw:
                        print(f"| {fam} | {prot} | {f:g} | " + " | ".join(
                            f"{100 * np.mean(sw[(fam, prot, f, n)]):.1f} ({len(sw[(fam, prot, f, n)])})" for n in TAILS) + " |")
                        rec["sweep"][f"{fam}|{prot}|{f:g}"] = {n: float(np.mean(sw[(fam, prot, f, n)])) for n in TAILS}
    print("\nwhat rejected them (default, first reason, count):")
    for k, v in sorted(why.items()):
        u, cnt = np.unique(v, return_counts=True)
        top = sorted(zip(cnt, u), reverse=True)[:3]
        print(f"  {k}: " + "; ".join(f"{c}x {s}" for c, s in top))
    out = bf.OUT / "late.json"
    out.write_text(json.dumps(rec, indent=1))
    print(f"\n-> {out} ({time.perf_counter() - t0:.0f} s)")


def judge_margin(case, margin):
    ts = case["ts"]
    keep = ts.acceptance.get("margin")
    ts.acceptance["margin"] = margin
    try:
        return bc.judge(case)
    finally:
        ts.acceptance["margin"] = keep


if __name__ == "__main__":
    main()
