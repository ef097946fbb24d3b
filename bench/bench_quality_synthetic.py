"""Synthetic figure: process-model curves of every class for M2-M5 (six sizes), templates fitted
from 8 curves per class (as in the paper), judged on fresh curves with varied rundown length
(engaged turns 3.5-6.5), spindle speed and sampling step (1-3 ms), sensor noise (0.5-2.5 %),
friction and joint stiffness. Prints accuracy and false-accept rate per size and writes a PNG
(normalised curves against their templates, per class, and accuracy per size)."""
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # small least-squares fits: threads only contend
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))                         # this checkout, not an installed copy

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from quality.curve import Curve  # noqa: E402
from quality.process_model import CLASSES, synthetic_curves  # noqa: E402
from quality.templates import fit_templates  # noqa: E402
from quality.verdict import classify_curve, evaluate  # noqa: E402

SIZES = ("M2", "M2.5", "M3", "M3.5", "M4", "M5")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--test-per-class", type=int, default=60)
    ap.add_argument("-o", "--out", "--output", dest="output", default=str(ROOT / "out" / "bench_quality" / "synthetic.png"),
                    help="Where to write the figure (default out/bench_quality/synthetic.png).")
    a = ap.parse_args(argv)
    sizes = ("M2", "M5") if a.quick else SIZES
    n_test = 12 if a.quick else a.test_per_class
    print(f"{'size':5s} {'n':>5s} {'accuracy':>9s} {'macro_f1':>9s} {'false_acc':>9s} {'unknown':>8s} {'fit_s':>6s}")
    rows, keep = [], {}
    tot_t, tot_p = [], []
    for k, size in enumerate(sizes):
        t0 = time.perf_counter()
        ts = fit_templates(synthetic_curves(size, 8, np.random.default_rng([100, k])), screw_type=size)
        fit_s = time.perf_counter() - t0
        test = synthetic_curves(size, n_test, np.random.default_rng([200, k]))
        # the verdict sees only the curve: angle, torque and controller steps
        pred = [classify_curve(Curve(c.angle_deg, c.torque_Nm, step=c.step), ts).label for c in test]
        truth = [c.label for c in test]
        r = evaluate(truth, pred, labels=ts.labels)
        tot_t += truth
        tot_p += pred
        rows.append((size, r))
        keep[size] = (ts, test)
        print(f"{size:5s} {r['n']:5d} {r['accuracy']:9.4f} {r['macro_f1']:9.4f} {r['false_accept_rate']:9.4f} "
              f"{sum(p == 'unknown' for p in pred):8d} {fit_s:6.2f}")
        for t_, p_ in zip(truth, pred):
            if t_ != p_:
                print(f"      {t_} -> {p_}")
    r = evaluate(tot_t, tot_p)
    print(f"{'all':5s} {r['n']:5d} {r['accuracy']:9.4f} {r['macro_f1']:9.4f} {r['false_accept_rate']:9.4f}")
    _plot(a.output, keep[sizes[min(2, len(sizes) - 1)]], rows)


def _plot(path, kept, rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ts, test = kept
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for i, cls in enumerate(CLASSES):
        col = f"C{i}"
        for c in [c for c in test if c.label == cls][:10]:
            X = ts.normaliser.transform(c)
            for s, P in enumerate(X[:2]):
                axes[s].plot(P[:, 0], P[:, 1], lw=0.5, alpha=0.5, color=col)
        for t in ts.templates:
            if t.label == cls:
                for s, P in enumerate(t.phases[:2]):
                    axes[s].plot(P[:, 0], P[:, 1], lw=2, color=col, label=cls if s == 0 and t is next(
                        u for u in ts.templates if u.label == cls) else None)
    for s, name in enumerate(("rundown", "final")):
        axes[s].set_title(f"{ts.screw_type} {name}: test curves (thin), templates (thick)")
        axes[s].set_xlabel("angle / phase scale")
        axes[s].set_ylabel("torque / typical peak")
    axes[0].legend(fontsize=8)
    ax = axes[2]
    ax.bar([s for s, _ in rows], [100 * r["accuracy"] for _, r in rows], color="C0")
    ax.set_ylim(95, 100.5)
    ax.axhline(99, color="k", lw=0.8, ls="--")
    ax.set_ylabel("accuracy %  (8 training curves per class)")
    ax.set_title("accuracy per size; false accepts: " + ", ".join(f"{100 * r['false_accept_rate']:.1f}" for _, r in rows))
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}.png"
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    os.replace(tmp, path)
    print(f"figure -> {path}")


if __name__ == "__main__":
    main()
