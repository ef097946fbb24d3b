"""Real-data figures on the CS351 runs (West & Deuse, HICSS 2024; pyscrew s01,
doi:10.5281/zenodo.14729547): fit from 8/20/50/200 random runs, judge all the others."""
import argparse
import glob

import numpy as np

from quality.readers import read_cs351_json
from quality.templates import fit_templates
from quality.verdict import classify_curve, evaluate, teaching_label

DATA = "/work/shared/data/tightening/hicss-s01-dev"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    files = sorted(glob.glob(f"{DATA}/*.json"))
    C = [read_cs351_json(f) for f in files]
    y = np.array([c.label for c in C])
    sizes = (8, 50) if a.quick else (8, 20, 50, 200)
    reps = 1 if a.quick else a.repeats
    print(f"{'train':>5s} {'rep':>3s} {'method':18s} {'accuracy':>9s} {'macro_f1':>9s} {'false_acc':>9s} {'unknown':>8s}")
    for n in sizes:
        for rep in range(reps):
            rng = np.random.default_rng([n, rep])
            tr = rng.choice(len(C), n, replace=False)
            if not (y[tr] == "nok").any():
                tr[0] = rng.choice(np.nonzero(y == "nok")[0])
            te = np.setdiff1d(np.arange(len(C)), tr)
            ts = fit_templates([C[i] for i in tr])
            truth = list(y[te])
            for name, pred in (("templates", [classify_curve(C[i], ts, guard=False).label for i in te]),
                               ("templates+guard", [classify_curve(C[i], ts, guard=True).label for i in te]),
                               ("teaching windows", [teaching_label(C[i], ts) for i in te])):
                r = evaluate(truth, pred)
                unk = sum(p == "unknown" for p in pred)
                print(f"{n:5d} {rep:3d} {name:18s} {r['accuracy']:9.4f} {r['macro_f1']:9.4f} {r['false_accept_rate']:9.4f} {unk:8d}")


if __name__ == "__main__":
    main()
