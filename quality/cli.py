"""``screwcell quality fit | classify | evaluate | plot``.

The defaults are the configuration whose figures docs/quality.md and the README report:
conformal acceptance at alpha 0.01 with the taught shut-off windows in the test; no flag needed.
"""
from __future__ import annotations

import json
import math
import os
import sys

from models.errors import InputError
from models.outputs import guard_output

from .conformal import DEFAULT_ALPHA, n_tests
from .edges import side_exact
from .expected_rejects import sentence
from .labels import label_kind, load_curves
from .templates import TemplateSet, calibrate_acceptance, fit_templates
from .verdict import classify_curve, evaluate, teaching_label


def _out_flag(p, required: bool, what: str) -> None:
    p.add_argument("-o", "--out", "--output", dest="output", required=required, metavar="FILE",
                   help=f"Write {what} to FILE (-o, --out and --output are the same flag); never over one of "
                        "the command's inputs, and over an existing file only with --force.")
    p.add_argument("--force", action="store_true",
                   help="If the output exists, move it aside to OUTPUT.1 (or the next free OUTPUT.N) and write anew.")


def _check_output(path, inputs, force: bool) -> None:
    """Fail before the work: the output is one of the inputs, or exists without --force (the
    file is moved aside only when the new one is written, by ``guard_output``)."""
    for src in inputs:
        if os.path.exists(path) and os.path.exists(src) and os.path.samefile(path, src):
            raise InputError(path, "--output", "is an input of this command: write the output to another file")
    if os.path.isdir(path):
        raise InputError(path, "--output", "is a directory: name a file")
    if os.path.lexists(path) and not force:
        raise InputError(path, "--output", "exists: name another file, or give --force to move it aside")


def _input_files(*groups) -> list[str]:
    """Every path the command reads: the names given and the curve files inside given folders."""
    from .labels import walk_curve_files

    out = []
    for g in groups:
        for item in g or ():
            out.append(str(item))
            if os.path.isdir(item):
                out.extend(str(f) for f, _ in walk_curve_files([item], notes=[]))
    return out


def _alpha(text: str) -> float:
    import argparse
    try:
        a = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, got {text!r}") from None
    if not 0.0 < a < 1.0:
        raise argparse.ArgumentTypeError(f"significance must lie strictly between 0 and 1, got {a:g}")
    return a


def register(subparsers) -> None:
    q = subparsers.add_parser("quality", help="Judge tightening curves: fit templates, classify, evaluate and plot.",
                              description="Judge angle-torque curves of screw tightenings with polynomial templates, "
                                          "the discrete Fréchet distance and a conformal accept region.")
    sub = q.add_subparsers(dest="quality_verb", metavar="SUBVERB")
    sub.required = True

    p = sub.add_parser("fit", help="Fit templates from reference curves (labelled, or good runs only with --good).",
                       description="Fit templates from reference curves. Curves in sub-folders take the folder's name "
                                   "as their label (ok/, cross_thread/ ...); CS351 files carry their own label.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="Curve files or folders of curve files.")
    _out_flag(p, True, "the templates (JSON)")
    p.add_argument("--good", action="store_true",
                   help="Treat every input as a good run and teach one class (no labels needed).")
    p.add_argument("--alpha", type=_alpha, default=DEFAULT_ALPHA,
                   help="Significance of the accept region: the expected share of good runs rejected "
                        f"(default {DEFAULT_ALPHA}).")
    p.add_argument("--degree", default="auto", help="Polynomial degree: auto (chosen by validation) or an integer N.")
    p.add_argument("--shape", choices=("monotone", "free"), default="monotone",
                   help="Constrain rising phases to non-decreasing torque (monotone) or not (free).")
    p.add_argument("--max-per-class", type=int, default=8, help="Largest number of templates per class (default 8).")
    p.add_argument("--calibrate", nargs="+", metavar="GOOD", default=None,
                   help="Calibrate the accept region on these further good runs (files or folders, not used for "
                        "the template shapes) instead of leave-one-out on the teaching runs.")
    p.set_defaults(func=_fit)

    for name, fn, hlp in (("classify", _classify, "Label each curve and say why (nearest template, distance, p-value, "
                                                  "which window failed)."),
                          ("evaluate", _evaluate, "Score labelled curves: confusion matrix, accuracy, macro-F1, "
                                                  "false accepts and false rejects.")):
        p = sub.add_parser(name, help=hlp, description=hlp)
        p.add_argument("templates", help="The templates file written by 'quality fit'.")
        p.add_argument("inputs", nargs="+", metavar="INPUT", help="Curve files or folders of curve files.")
        p.add_argument("--json", action="store_true", help="Print JSON instead of a table.")
        p.add_argument("--alpha", type=_alpha, default=None,
                       help="Override the significance stored in the templates file.")
        p.add_argument("--guard", dest="guard", action="store_true", default=True,
                       help="Keep the taught shut-off windows in the test (the default; kept for old scripts).")
        p.add_argument("--no-guard", dest="guard", action="store_false",
                       help="Judge the curve shape alone, without the taught shut-off windows (not recommended).")
        p.set_defaults(func=fn)

    p = sub.add_parser("plot", help="Plot curves in Nm and degrees with step names, taught windows and verdicts.",
                       description="Plot curves in Nm and degrees with step names, the taught window, the target "
                                   "and each curve's file name and verdict (PNG).")
    p.add_argument("templates", help="The templates file written by 'quality fit'.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="Curve files or folders of curve files.")
    _out_flag(p, True, "the figure (PNG)")
    p.add_argument("--alpha", type=_alpha, default=None, help="Override the significance stored in the templates file.")
    p.set_defaults(func=_plot)


# Labels that name a failed run (an export's own verdict such as CS351 'NOK', or a failure class
# folder): `fit --good` never teaches those as good. Kept for old callers; the rule that reads
# folder names (spellings such as cross-thread, NIO, failures) is quality.labels.
FAILURE_LABELS = {"nok", "not_ok", "notok", "bad", "fail", "failed", "reject", "rejected", "cross_thread",
                  "free_spin", "rehit", "stripped", "nio", "failure", "failures", "rejects", "ng"}


def _fit(args) -> int:
    inputs = _input_files(args.inputs, getattr(args, "calibrate", None))
    _check_output(args.output, inputs, getattr(args, "force", False))
    curves = load_curves(args.inputs, need_label=not args.good, good=args.good)
    if args.good:
        # a run its own export (or any of its folders) calls a failure is never taught as good: skipped, said
        bad = [c for c in curves if label_kind(c.label) == "failure" or c.meta.get("skip_reason")]
        if bad:
            b = bad[0]
            why = b.meta.get("skip_reason") or f"labelled {b.label!r}"
            print(f"note: --good skips {len(bad)} run(s) labelled as failures by their export or folder, or "
                  f"with an unknown export result (e.g. {b.source}: {why})", file=sys.stderr)
            curves = [c for c in curves if not any(c is x for x in bad)]
            if not curves:
                raise InputError(str(args.inputs[0]), "label", "every run is labelled as a failure; --good needs good runs")
        for c in curves:
            c.label = "ok"
    curves = _teaching_notes(curves, str(args.inputs[0]))
    ts = fit_templates(curves, degree=args.degree, shape=args.shape, max_per_class=args.max_per_class, alpha=args.alpha)
    if getattr(args, "calibrate", None):
        calibrate_acceptance(ts, _calibration_runs(load_curves(args.calibrate, good=True), curves), args.alpha,
                             failures=curves)
    guard_output(args.output, inputs, getattr(args, "force", False), "--output")
    ts.save(args.output)
    n = ts.acceptance["n"]
    print(f"{len(ts.templates)} templates for labels {ts.labels} from {len(curves)} curves -> {args.output}"
          f" (accept region: {ts.acceptance['method']})")
    m = n_tests(ts.acceptance)
    per_side = ts.acceptance.get("sides") == "mondrian"
    if n + 1 < m / args.alpha or (per_side and not side_exact(ts.acceptance, args.alpha, len(ts.acceptance["component_scores"]))):
        need = math.ceil(m / args.alpha) - 1
        print(f"note: {n} good runs are too few for alpha {args.alpha:g} with {m} test(s) "
              f"(need {need}{' on each side of every window' if per_side else ''}); "
              f"the limits are the largest taught deviations and their fitted tail")
    print(sentence(ts.acceptance))
    return 0


def _teaching_notes(curves, source: str):
    """Each distinct teaching curve once (exact copies said, too few distinct good runs refused),
    and a note when the good runs' shut-off torques fall in two groups far apart
    (``quality.teaching_notes``)."""
    from .conformal import orient
    from .teaching_notes import check_distinct_good, distinct_curves, stepless_note, torque_clusters

    n_ok = sum(c.label == "ok" for c in curves)
    curves, notes = distinct_curves(curves)
    good = [c for c in curves if c.label == "ok"]
    check_distinct_good(n_ok, len(good), source)
    mix = torque_clusters([orient(c)[0] for c in good])
    stepless = stepless_note(good)
    for note in notes + [n for n in (mix, stepless) if n]:
        print(note, file=sys.stderr)
    return curves


def _calibration_runs(cal, teaching):
    """The --calibrate runs, each distinct curve once and none that is also a teaching run (split
    conformal needs runs the templates never saw)."""
    from .teaching_notes import _key, distinct_curves

    cal, notes = distinct_curves(cal, "calibration")
    taught = {_key(c) for c in teaching}
    same = [c for c in cal if _key(c) in taught]
    if same:
        notes.append(f"note: {len(same)} calibration run(s) are exact copies of teaching runs (e.g. {same[0].source}); "
                     "left out of the calibration, which needs runs the templates never saw")
        cal = [c for c in cal if _key(c) not in taught]
    for note in notes:
        print(note, file=sys.stderr)
    if not cal:
        raise InputError("--calibrate", "input", "every calibration run is a copy of a teaching run")
    return cal


def _rows(args, need_label: bool = False):
    ts = TemplateSet.load(args.templates)
    curves = load_curves(args.inputs, need_label=need_label, known_labels=ts.labels)
    guard = getattr(args, "guard", True)
    return ts, curves, [classify_curve(c, ts, guard=guard, alpha=args.alpha) for c in curves]


def _classify(args) -> int:
    ts, curves, verdicts = _rows(args)
    out = [{"file": c.source, **v.to_json()} for c, v in zip(curves, verdicts)]
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        print()
    else:
        for r in out:
            p = "-" if r["p_value"] is None else f"{r['p_value']:.3g}"
            print(f"{r['file']}\t{r['label']}\tnearest {r['nearest']} {r['nearest_distance']:.4f}\tp={p}\t{r['reason']}"
                  + (f"\t{r['direction']}" if not r["direction"].startswith("as recorded") else ""))
    return 0


def _rate(x) -> str:
    return "n/a" if x is None else f"{x:.4f}"


def _evaluate(args) -> int:
    ts, curves, verdicts = _rows(args, need_label=True)
    missing = [c.source for c in curves if not c.label]
    if missing:   # load_curves(need_label=True) refuses these already; kept as a last line
        raise InputError(missing[0], "label", "evaluate needs labelled curves (sub-folder name or file label)")
    truth = [c.label for c in curves]
    r = evaluate(truth, [v.label for v in verdicts], ts.ok_label, ts.labels)
    tb = evaluate(truth, [teaching_label(c, ts) for c in curves], ts.ok_label, ts.labels)
    # a rate over no runs is no rate: false accepts need failures among the truth, false rejects good runs
    n_bad = sum(t != ts.ok_label for t in truth)
    r["n_not_ok"], r["n_ok"] = n_bad, len(truth) - n_bad
    for d in (r, tb):
        if n_bad == 0:
            d["false_accept_rate"] = None
        if n_bad == len(truth):
            d["false_reject_rate"] = None
    r["teaching_baseline"] = {k: tb[k] for k in ("accuracy", "macro_f1", "false_accept_rate")}
    if args.json:
        json.dump(r, sys.stdout, indent=1)
        print()
    else:
        print(f"n={r['n']}  accuracy={r['accuracy']:.4f}  macro_f1={r['macro_f1']:.4f}  "
              f"false_accept_rate={_rate(r['false_accept_rate'])}  false_reject_rate={_rate(r['false_reject_rate'])}"
              + (f"  (no failures among the {r['n']} runs: no false-accept rate)" if n_bad == 0 else ""))
        print(f"teaching baseline: accuracy={tb['accuracy']:.4f}  macro_f1={tb['macro_f1']:.4f}  "
              f"false_accept_rate={_rate(tb['false_accept_rate'])}")
        preds = sorted({p for row in r["confusion"].values() for p in row})
        print("true \\ pred".ljust(14) + "".join(p.rjust(12) for p in preds))
        for t, row in r["confusion"].items():
            print(t.ljust(14) + "".join(str(row.get(p, 0)).rjust(12) for p in preds))
    return 0


def _plot(args) -> int:
    from .plots import write_curves_png

    inputs = _input_files([args.templates], args.inputs)
    _check_output(args.output, inputs, getattr(args, "force", False))
    ts, curves, verdicts = _rows(args)
    guard_output(args.output, inputs, getattr(args, "force", False), "--output")
    write_curves_png(args.output, curves, verdicts, ts, alpha=args.alpha)
    print(f"plot -> {args.output}")
    return 0


def argparse_ns(args):
    """Kept for callers of the old module: fill flags a namespace may lack."""
    args.guard = getattr(args, "guard", True)
    args.alpha = getattr(args, "alpha", None)
    return args
