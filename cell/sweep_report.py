"""The sweep's figures: one configuration's result from its hole log, the rows (seeds pooled
per arm x plate level) with a Wilson 95 % interval on each success rate, the table and the plot.

Why Wilson: a sweep row has tens of holes and success rates near 100 %, where the textbook
normal interval p +- z sqrt(p(1-p)/n) collapses to zero width at p = 1 and leaves [0, 1];
the Wilson score interval (Wilson 1927; Newcombe 1998, method 3) keeps its coverage there.
The interval treats the holes of a row as independent trials; holes of one configuration share
one drawn arm and plate, so read it as a lower bound on the real uncertainty.
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from models.intervals import Z95, wilson_interval  # noqa: F401  (Z95 moved there; both importable from here)


def _stats(values) -> dict:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return {"n": 0}
    return {"n": int(len(v)), "mean": float(v.mean()), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def config_result(cfg: dict, planned: int, records: list[dict], report: dict | None, error: str | None) -> dict:
    """One configuration's figures from its hole log records (and report, if the run ended).
    Holes planned but never reached (the run stopped early) count as failures."""
    holes = [r for r in records if r.get("type", "hole") == "hole"]
    ok = [r for r in holes if r.get("result") == "ok"]
    reasons = Counter((r.get("reason") or r.get("result") or "failed") for r in holes if r.get("result") != "ok")
    summary = (report or {}).get("summary", {})
    cal = (report or {}).get("calibration", {})
    stop = error or summary.get("error")
    if planned > len(holes):
        reasons[f"not reached ({stop or 'run ended'})"] += planned - len(holes)
    wrong = [r.get("hole_id", r.get("id")) for r in holes
             if r.get("wrong_hole") or (r.get("screwed_hole_id") and r.get("screwed_hole_id") != r.get("hole_id", r.get("id")))]
    return cfg | {
        "planned": planned, "done": len(holes), "ok": len(ok), "failed": planned - len(ok),
        "success_rate": len(ok) / planned if planned else None,
        "success_ci95": wilson_interval(len(ok), planned),
        "wrong_hole": len(wrong), "wrong_hole_ids": wrong,
        "precise_iterations": dict(sorted(Counter(int(r.get("precise_iterations") or 0) for r in ok).items())),
        "final_error_mm": _stats([r.get("final_error_mm") for r in holes if r.get("screwed_hole_id")]),
        "camera_error_mm": _stats([r.get("camera_error_mm") for r in ok]),
        "failure_reasons": dict(reasons),
        "frame_error": cal.get("frame_error"),
        "affine": {k: cal["affine"].get(k) for k in ("rms_mm", "scale_error_pct", "rotation_error_deg")} if cal.get("affine") else None,
        "sim_time_s": summary.get("sim_time_s"), "wall_time_s": summary.get("wall_time_s"),
        "real_time_factor": summary.get("real_time_factor"),
        "error": stop,
        "_final_errors": [r.get("final_error_mm") for r in holes if r.get("screwed_hole_id")],
    }


def aggregate(results: list[dict]) -> dict:
    """Pool the seeds of each (arm level, plate level): success rate over all planned holes,
    iteration histogram, final-error statistics; and the sweep totals."""
    groups = {}
    for r in results:     # a population's cells pool per bin of drawn arm error
        groups.setdefault((r.get("arm_bin_mm", r["arm_error_mm"]), r["plate_xy_mm"], r["plate_yaw_deg"]), []).append(r)
    rows = []
    for (arm, xy, yaw), rs in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][2], kv[0][0])):
        planned = sum(r["planned"] for r in rs)
        ok = sum(r["ok"] for r in rs)
        iters = Counter()
        reasons = Counter()
        for r in rs:
            iters.update({int(k): v for k, v in r["precise_iterations"].items()})
            reasons.update(r["failure_reasons"])
        finals = [x for r in rs for x in r.get("_final_errors", [])]
        frame = [r["frame_error"]["origin_mm"] for r in rs if r.get("frame_error")]
        rows.append({"arm_error_mm": arm, "plate_xy_mm": xy, "plate_yaw_deg": yaw, "seeds": len(rs),
                     "arm_error_measured_mm": float(np.mean([r.get("arm_error_measured_mm", arm) for r in rs])),
                     "planned": planned, "ok": ok, "success_rate": ok / planned if planned else None,
                     "success_ci95": wilson_interval(ok, planned),
                     "wrong_hole": sum(r["wrong_hole"] for r in rs),
                     "precise_iterations": dict(sorted(iters.items())),
                     "final_error_mm": _stats(finals), "failure_reasons": dict(reasons),
                     "frame_error_mm": _stats(frame),
                     "sim_time_s": float(sum(r.get("sim_time_s") or 0 for r in rs)),
                     "wall_time_s": float(sum(r.get("wall_time_s") or 0 for r in rs))})
    planned = sum(r["planned"] for r in results)
    ok = sum(r["ok"] for r in results)
    totals = {"configs": len(results), "planned": planned, "ok": ok,
              "success_rate": ok / planned if planned else None,
              "success_ci95": wilson_interval(ok, planned),
              "wrong_hole": sum(r["wrong_hole"] for r in results),
              "final_error_mm": _stats([x for r in results for x in r.get("_final_errors", [])]),
              "configs_stopped_early": sum(1 for r in results if r.get("error"))}
    out = {"rows": rows, "totals": totals}
    if any("arm_bin_mm" in r for r in results):
        out["population"] = population_summary(results)
    return out


TARGET_MM = 0.05              # the paper's accuracy: every screwed hole within this (true bit error)
WORST_CELLS = 10


def population_summary(results: list[dict]) -> dict:
    """A Monte-Carlo population's figures: holes and whole cells OK with Wilson intervals (the
    cell figure does not assume the holes of one cell independent), the distribution of the
    true bit error of every screwed hole, how many exceed 0.05 mm, and the worst cells."""
    finals = np.array([x for r in results for x in r.get("_final_errors", []) if x is not None and np.isfinite(x)], float)
    cells_ok = [r for r in results if r["ok"] == r["planned"] and not r["wrong_hole"]
                and max([x for x in r.get("_final_errors", []) if x is not None] or [0.0]) <= TARGET_MM]
    planned = sum(r["planned"] for r in results)
    ok = sum(r["ok"] for r in results)

    def cell_max(r):
        v = [x for x in r.get("_final_errors", []) if x is not None and np.isfinite(x)]
        return max(v) if v else None

    worst = sorted(results, key=lambda r: (-(r["wrong_hole"]), -(r["planned"] - r["ok"]), -(cell_max(r) or 0.0)))
    dist = {"n": int(len(finals))}
    if len(finals):
        dist |= {"mean": float(finals.mean()), "p50": float(np.percentile(finals, 50)),
                 "p95": float(np.percentile(finals, 95)), "p99": float(np.percentile(finals, 99)),
                 "max": float(finals.max()), "over_target": int((finals > TARGET_MM).sum()),
                 "histogram_mm": {"edges": [round(float(e), 4) for e in np.arange(0.0, max(0.08, finals.max()) + 0.005, 0.005)]}}
        dist["histogram_mm"]["counts"] = np.histogram(finals, bins=dist["histogram_mm"]["edges"])[0].tolist()
    return {"cells": len(results), "seeds": [min(r["seed"] for r in results), max(r["seed"] for r in results)] if results else [],
            "holes_planned": planned, "holes_ok": ok, "success_rate": ok / planned if planned else None,
            "success_ci95": wilson_interval(ok, planned), "wrong_hole": sum(r["wrong_hole"] for r in results),
            "cells_all_ok_within_target": len(cells_ok), "cell_success_ci95": wilson_interval(len(cells_ok), len(results)),
            "target_mm": TARGET_MM, "final_error_mm": dist,
            "arm_error_measured_mm": _stats([r.get("arm_error_measured_mm") for r in results]),
            "worst_cells": [{"name": r["name"], "seed": r["seed"], "arm_error_mm": r.get("arm_error_measured_mm", r["arm_error_mm"]),
                             "plate_error_drawn": r.get("plate_error_drawn"), "ok": r["ok"], "planned": r["planned"],
                             "wrong_hole": r["wrong_hole"], "max_final_error_mm": cell_max(r),
                             "failure_reasons": r["failure_reasons"]} for r in worst[:WORST_CELLS]]}


# ---------------------------------------------------------------------------- output
def format_table(agg: dict) -> str:
    head = (f"{'arm mm':>7} {'meas':>5} {'plate':>7} {'ok/plan':>8} {'succ':>5} {'95% CI':>9} {'iters 0/1/2/3+':>15} "
            f"{'err mean':>9} {'p95':>7} {'max':>7} {'wrong':>5} {'frame mm':>8} {'sim s':>6} {'wall s':>6}  failures")
    lines = [head, "-" * len(head)]
    for r in agg["rows"]:
        it = r["precise_iterations"]
        hist = "/".join(str(it.get(k, 0)) for k in (0, 1, 2)) + f"/{sum(v for k, v in it.items() if k >= 3)}"
        fe = r["final_error_mm"]
        f = lambda k: f"{fe[k]:.4f}" if fe.get("n") else "--"
        fr = r["frame_error_mm"]
        why = "; ".join(f"{k} x{v}" for k, v in r["failure_reasons"].items())
        sr = f"{100 * r['success_rate']:.0f}%" if r["success_rate"] is not None else "--"
        ci = r.get("success_ci95")
        ci = f"{100 * ci[0]:.0f}-{100 * ci[1]:.0f}%" if ci else "--"
        lines.append(f"{r['arm_error_mm']:>7g} {r['arm_error_measured_mm']:>5.2f} {r['plate_xy_mm']:>3g}:{r['plate_yaw_deg']:<3g} "
                     f"{r['ok']:>3}/{r['planned']:<4} {sr:>5} {ci:>9} {hist:>15} {f('mean'):>9} {f('p95'):>7} {f('max'):>7} "
                     f"{r['wrong_hole']:>5} {fr['mean'] if fr.get('n') else float('nan'):>8.3f} {r['sim_time_s']:>6.0f} {r['wall_time_s']:>6.0f}  {why}")
    t = agg["totals"]
    ci = t.get("success_ci95")
    ci = f" (95% CI {100 * ci[0]:.1f}-{100 * ci[1]:.1f}%)" if ci else ""      # one decimal: 99.5 is not 100
    lines.append(f"total: {t['ok']}/{t['planned']} holes ok{ci} over {t['configs']} configs, "
                 f"{t['wrong_hole']} screws into a wrong hole, {t['configs_stopped_early']} runs stopped early")
    pop = agg.get("population")
    if pop:
        d = pop["final_error_mm"]
        cc = pop["cell_success_ci95"]
        lines.append(f"population: seeds {pop['seeds'][0]}-{pop['seeds'][1]}, {pop['cells_all_ok_within_target']}/{pop['cells']} "
                     f"cells with every hole ok and within {pop['target_mm']} mm (95% CI {100 * cc[0]:.1f}-{100 * cc[1]:.1f}%)")
        if d.get("n"):
            lines.append(f"true bit error over {d['n']} screwed holes: mean {d['mean']:.4f}, p50 {d['p50']:.4f}, p95 {d['p95']:.4f}, "
                         f"p99 {d['p99']:.4f}, max {d['max']:.4f} mm; {d['over_target']} over {pop['target_mm']} mm")
        lines.append("worst cells:")
        for w in pop["worst_cells"][:5]:
            why = "; ".join(f"{k} x{v}" for k, v in w["failure_reasons"].items())
            mx = f"{w['max_final_error_mm']:.4f}" if w["max_final_error_mm"] is not None else "--"
            lines.append(f"  {w['name']}: arm {w['arm_error_mm']:.2f} mm, {w['ok']}/{w['planned']} ok, max {mx} mm"
                         + (f", {w['wrong_hole']} WRONG" if w["wrong_hole"] else "") + (f"  {why}" if why else ""))
    return "\n".join(lines)


def write_plot(agg: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if agg.get("population"):
        return _write_population_plot(agg, path, title, plt)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    by_plate = {}
    for r in agg["rows"]:
        by_plate.setdefault((r["plate_xy_mm"], r["plate_yaw_deg"]), []).append(r)
    for (xy, yaw), rows in by_plate.items():
        rows = sorted(rows, key=lambda r: r["arm_error_mm"])
        x = [r["arm_error_measured_mm"] for r in rows]
        label = f"plate +-{xy:g} mm / +-{yaw:g} deg"
        sr = np.array([100 * (r["success_rate"] or 0) for r in rows])
        lo = np.array([100 * (r["success_ci95"] or [0, 0])[0] for r in rows])
        hi = np.array([100 * (r["success_ci95"] or [0, 0])[1] for r in rows])
        axes[0].errorbar(x, sr, yerr=[sr - lo, hi - sr], fmt="o-", capsize=3, label=label)
        mean = [r["final_error_mm"].get("mean", np.nan) for r in rows]
        mx = [r["final_error_mm"].get("max", np.nan) for r in rows]
        line, = axes[1].plot(x, mean, "o-", label=f"{label}: mean")
        axes[1].plot(x, mx, "v--", color=line.get_color(), alpha=0.7, label=f"{label}: max")
    axes[0].set_xlabel("arm absolute error (mm, measured)")
    axes[0].set_ylabel("holes screwed OK (%, Wilson 95 % interval)")
    axes[0].set_ylim(-5, 105)
    axes[0].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].axhline(0.05, color="k", lw=0.8, ls=":", label="0.05 mm target")
    axes[1].set_xlim(axes[0].get_xlim())   # same arm-error axis, even where no hole was screwed
    axes[1].set_xlabel("arm absolute error (mm, measured)")
    axes[1].set_ylabel("true screwdriver-axis error (mm)")
    axes[1].grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    _save_figure(fig, path, title, plt)


def _write_population_plot(agg, path, title, plt):
    """Population: success per arm-error bin (Wilson 95 %), the bit error histogram with the
    0.05 mm target, and each cell's worst bit error against its arm error."""
    pop = agg["population"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    rows = sorted(agg["rows"], key=lambda r: r["arm_error_mm"])
    x = [r["arm_error_mm"] + 1.0 for r in rows]
    sr = np.array([100 * (r["success_rate"] or 0) for r in rows])
    lo = np.array([100 * (r["success_ci95"] or [0, 0])[0] for r in rows])
    hi = np.array([100 * (r["success_ci95"] or [0, 0])[1] for r in rows])
    axes[0].errorbar(x, sr, yerr=[sr - lo, hi - sr], fmt="o", capsize=3)
    for xi, r in zip(x, rows):
        axes[0].annotate(f"{r['ok']}/{r['planned']}", (xi, 2), ha="center", fontsize=7)
    axes[0].set_xlabel("arm absolute error bin (mm, centre)")
    axes[0].set_ylabel("holes screwed OK (%, Wilson 95 % interval)")
    axes[0].set_ylim(-5, 105)
    axes[0].grid(alpha=0.3)
    d = pop["final_error_mm"]
    if d.get("n"):
        e = d["histogram_mm"]["edges"]
        axes[1].bar(e[:-1], d["histogram_mm"]["counts"], width=np.diff(e), align="edge", edgecolor="k", lw=0.4)
    axes[1].axvline(pop["target_mm"], color="r", ls=":", label=f"{pop['target_mm']} mm target")
    axes[1].set_xlabel("true screwdriver-axis error per screwed hole (mm)")
    axes[1].set_ylabel("holes")
    axes[1].legend(fontsize=8)
    axes[1].grid(alpha=0.3)
    axes[2].axhline(pop["target_mm"], color="r", ls=":")
    for r in agg.get("_cells", []):
        v = [t for t in r.get("_final_errors", []) if t is not None]
        y = max(v) if v else 0.0
        bad = r["ok"] < r["planned"]
        axes[2].plot(r.get("arm_error_measured_mm", r["arm_error_mm"]), y, "x" if bad else "o",
                     color="r" if bad else "C0", ms=5 if bad else 3)
    axes[2].set_xlabel("arm absolute error (mm, measured)")
    axes[2].set_ylabel("worst true bit error of the cell (mm; x: a hole failed)")
    axes[2].grid(alpha=0.3)
    _save_figure(fig, path, title, plt)


def _save_figure(fig, path, title, plt):
    """Title, layout and an atomic PNG write (a sweep's plot is replaced whole or not at all)."""
    import io

    from .simulate import atomic_write

    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(path, buf.getvalue())


def _public(results):
    return [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]

