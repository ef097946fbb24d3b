"""Real-data figures on the CS351 runs (Nikolai West and Jochen Deuse, "A comparative study of
machine learning approaches for anomaly detection in industrial screw driving data", HICSS 2024;
pyscrew scenario s01, doi:10.5281/zenodo.14729547): fit from 8/20/50/200 runs, judge all others.

Training-run selection (each repeated with seeds [n, rep]):
- ``random``: n runs drawn at random from all 1000 (at least one NOK forced in);
- ``stratified``: 80 % OK / 20 % NOK drawn at random within each label (the line's own share,
  as a user who keeps a few failures of each day would have).
Scoring: the data has only OK/NOK labels, so ``unknown`` is a rejection (correct for a NOK run,
a false reject for an OK run); ``strict`` also counts every ``unknown`` as an error.
"""
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # small least-squares fits: threads only contend
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))                         # this checkout, not an installed copy

import argparse  # noqa: E402
import glob  # noqa: E402

import numpy as np  # noqa: E402

from quality.readers import read_cs351_json  # noqa: E402
from quality.templates import fit_templates  # noqa: E402
from quality.verdict import classify_curve, classify_radius, evaluate, teaching_label  # noqa: E402

from models import tightening_data_dir  # noqa: E402

DATA = str(tightening_data_dir() or "../shared/data/tightening/hicss-s01-dev")


def training_runs(y: np.ndarray, n: int, rep: int, rule: str) -> np.ndarray:
    rng = np.random.default_rng([n, rep, 7])
    nok = np.nonzero(y == "nok")[0]
    if rule == "random":
        tr = rng.choice(len(y), n, replace=False)
        if not (y[tr] == "nok").any():
            tr[0] = rng.choice(nok)
        return tr
    k = max(1, int(round(0.2 * n)))
    return np.concatenate([rng.choice(np.nonzero(y == "ok")[0], n - k, replace=False), rng.choice(nok, k, replace=False)])


def main(argv=None):
    ap = argparse.ArgumentParser(description="Fit from n CS351 runs, judge all the others.")
    ap.add_argument("--quick", action="store_true", help="Two training sizes and one repeat.")
    ap.add_argument("--repeats", type=int, default=3, help="Training draws per row.")
    a = ap.parse_args(argv)
    files = sorted(glob.glob(f"{DATA}/*.json"))
    if not files:
        print(f"no data in {DATA}")
        return
    C = [read_cs351_json(f) for f in files]
    y = np.array([c.label for c in C])
    sizes = (8, 50) if a.quick else (8, 20, 50, 200)
    reps = 1 if a.quick else a.repeats
    summary = {}
    print(f"{'train':>5s} {'rule':10s} {'rep':>3s} {'method':17s} {'accuracy':>9s} {'macro_f1':>9s} {'false_acc':>9s}"
          f" {'false_rej':>9s} {'strict':>7s} {'unknown':>7s}")
    for n in sizes:
        for rule in ("random", "stratified"):
            for rep in range(reps):
                tr = training_runs(y, n, rep, rule)
                te = np.setdiff1d(np.arange(len(C)), tr)
                ts = fit_templates([C[i] for i in tr])
                truth = list(y[te])
                for name, pred in (("conformal (new)", [classify_curve(C[i], ts).label for i in te]),
                                   ("templates", [classify_radius(C[i], ts, guard=False).label for i in te]),
                                   ("templates+guard", [classify_radius(C[i], ts, guard=True).label for i in te]),
                                   ("teaching windows", [teaching_label(C[i], ts) for i in te])):
                    r = evaluate(truth, pred, labels=ts.labels)
                    summary.setdefault((n, rule, name), []).append(r)
                    print(f"{n:5d} {rule:10s} {rep:3d} {name:17s} {r['accuracy']:9.4f} {r['macro_f1']:9.4f} "
                          f"{r['false_accept_rate']:9.4f} {r['false_reject_rate']:9.4f} {r['accuracy_strict']:7.4f} "
                          f"{sum(p == 'unknown' for p in pred):7d}")
    print("\nREADME table (min-max over repeats; accuracy / macro-F1 / false-accept rate, %):")
    print("| train runs | selection | conformal (new default) | previous: templates + guard | previous: templates alone "
          "| teaching windows alone |")
    print("|---|---|---|---|---|---|")

    def rng_(rs, k):
        v = [100 * r[k] for r in rs]
        return f"{min(v):.1f}" if max(v) - min(v) < 0.05 else f"{min(v):.1f}–{max(v):.1f}"
    for n in sizes:
        for rule in ("random", "stratified"):
            cells = [" / ".join(rng_(summary[(n, rule, m)], k) for k in ("accuracy", "macro_f1", "false_accept_rate"))
                     for m in ("conformal (new)", "templates+guard", "templates", "teaching windows")]
            print(f"| {n} | {rule} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
