"""``screwcell quality fit | classify | evaluate | plot``."""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from models.errors import InputError

from .readers import load_curves
from .templates import TemplateSet, fit_templates
from .verdict import classify_curve, evaluate, teaching_label


def register(subparsers) -> None:
    q = subparsers.add_parser("quality", help="tightening quality: fit templates, judge angle-torque curves")
    sub = q.add_subparsers(dest="quality_verb", metavar="SUBVERB")
    sub.required = True

    p = sub.add_parser("fit", help="fit templates from labelled reference curves")
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--degree", default="auto", help="polynomial degree: auto (validated) or N")
    p.add_argument("--shape", choices=("monotone", "free"), default="monotone")
    p.add_argument("--max-per-class", type=int, default=8)
    p.set_defaults(func=_fit)

    for name, fn, hlp in (("classify", _classify, "label and distances per curve"),
                          ("evaluate", _evaluate, "confusion matrix, accuracy, macro-F1, false-accept rate")):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("templates")
        p.add_argument("inputs", nargs="+", metavar="INPUT")
        p.add_argument("--json", action="store_true")
        p.add_argument("--guard", action="store_true", help="also require the teaching windows for ok")
        p.set_defaults(func=fn)

    p = sub.add_parser("plot", help="curves against templates and per-curve distances (PNG)")
    p.add_argument("templates")
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_plot)


def _fit(args) -> int:
    curves = load_curves(args.inputs, need_label=True)
    ts = fit_templates(curves, degree=args.degree, shape=args.shape, max_per_class=args.max_per_class)
    ts.save(args.output)
    print(f"{len(ts.templates)} templates for labels {ts.labels} from {len(curves)} curves -> {args.output}")
    return 0


def _rows(args):
    ts = TemplateSet.load(args.templates)
    curves = load_curves(args.inputs)
    return ts, curves, [classify_curve(c, ts, guard=args.guard) for c in curves]


def _classify(args) -> int:
    ts, curves, verdicts = _rows(args)
    out = [{"file": c.source, "label": v.label, "distances": {k: float(d) for k, d in v.distances.items()},
            "teaching_ok": v.teaching_ok} for c, v in zip(curves, verdicts)]
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        print()
    else:
        for r in out:
            ds = " ".join(f"{k}={d:.4f}" for k, d in sorted(r["distances"].items()))
            print(f"{r['file']}\t{r['label']}\t{ds}")
    return 0


def _evaluate(args) -> int:
    ts, curves, verdicts = _rows(args)
    missing = [c.source for c in curves if not c.label]
    if missing:
        raise InputError(missing[0], "label", "evaluate needs labelled curves (sub-folder name or file label)")
    truth = [c.label for c in curves]
    r = evaluate(truth, [v.label for v in verdicts], ts.ok_label, ts.labels)
    tb = evaluate(truth, [teaching_label(c, ts) for c in curves], ts.ok_label, ts.labels)
    r["teaching_baseline"] = {k: tb[k] for k in ("accuracy", "macro_f1", "false_accept_rate")}
    if args.json:
        json.dump(r, sys.stdout, indent=1)
        print()
    else:
        print(f"n={r['n']}  accuracy={r['accuracy']:.4f}  macro_f1={r['macro_f1']:.4f}  "
              f"false_accept_rate={r['false_accept_rate']:.4f}")
        print(f"teaching baseline: accuracy={tb['accuracy']:.4f}  macro_f1={tb['macro_f1']:.4f}  "
              f"false_accept_rate={tb['false_accept_rate']:.4f}")
        preds = sorted({p for row in r["confusion"].values() for p in row})
        print("true \\ pred".ljust(14) + "".join(p.rjust(12) for p in preds))
        for t, row in r["confusion"].items():
            print(t.ljust(14) + "".join(str(row.get(p, 0)).rjust(12) for p in preds))
    return 0


def _plot(args) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ts, curves, verdicts = _rows(argparse_ns(args))
    nph = max(len(t.phases) for t in ts.templates)
    fig, axes = plt.subplots(1, nph + 1, figsize=(4 * (nph + 1), 4))
    axes = np.atleast_1d(axes)
    colours = {lab: f"C{i}" for i, lab in enumerate(ts.labels)}
    for c in curves:
        X = ts.normaliser.transform(c)
        for s, P in enumerate(X):
            axes[s].plot(P[:, 0], P[:, 1], lw=0.5, alpha=0.5, color=colours.get(c.label, "0.5"))
    for t in ts.templates:
        for s, P in enumerate(t.phases):
            axes[s].plot(P[:, 0], P[:, 1], lw=2.0, color=colours[t.label])
    for s in range(nph):
        axes[s].set_title(f"phase {s}: curves (thin) vs templates (thick)")
        axes[s].set_xlabel("angle / phase extent")
        axes[s].set_ylabel("torque / peak torque")
    ax = axes[-1]
    for lab in ts.labels:
        ax.plot([v.distances.get(lab, np.nan) for v in verdicts], "o-", ms=3, color=colours[lab], label=f"to {lab} template")
    ax.set_xlabel("curve")
    ax.set_ylabel("Fréchet distance")
    ax.legend()
    fig.tight_layout()
    out = Path(args.output)
    tmp = out.with_name(out.name + f".tmp{os.getpid()}.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    os.replace(tmp, out)
    print(f"plot -> {out}")
    return 0


def argparse_ns(args):
    args.guard = getattr(args, "guard", False)
    return args
