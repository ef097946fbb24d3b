"""Cycle time: the model's prediction against the simulation, and the fast process against the
paper's procedure in the same cell (same scenario, seed and arm).

Parts:

* ``settle``: how long the simulated arm takes after a move's trajectory until it is in
  position and still (the table ``cell.cycle_inputs.ARM_STILL_S`` comes from this).
* ``runs`` (default): for each scenario and each configuration (``paper-row``: the paper's
  procedure and row order; ``paper``: the paper's procedure, optimised order; ``fast_single``:
  the fast process with one hole per J6 half turn; ``fast``: the fast process with its batches
  of holes per half turn, optimised order) simulate (``--max-holes N`` for a quick run) or read an
  existing run folder (``--from DIR``), then print predicted vs simulated whole run, the
  error, s per screw (``summary.mean_hole_cycle_s``) as a ratio to ``paper-row`` of the same
  cell, and the accuracy (ok, max screwdriver-axis error, wrong holes).
* ``predict``: the model alone (no simulation) for every configuration of the scenarios.
* ``trace``: one short simulated run (``--max-holes``) with every action's start and end time
  of the screwing part printed (phase, action, label, s): where a phase's prediction misses.

    python bench/bench_cycle.py --scenario fast --max-holes 4
    python bench/bench_cycle.py --from out/run_default_paper out/run_default_fast
    python bench/bench_cycle.py --part predict --scenario default dense40
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Tee, bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

CONFIGS = {"paper-row": "process: paper\nsequence: row", "paper": "process: paper\nsequence: optimised",
           "fast_single": "process: fast_single\nsequence: optimised", "fast": "process: fast\nsequence: optimised",
           "fast-row": "process: fast\nsequence: row"}


def events_until_timeline(cell, t_max_s: float, step_s: float) -> list:
    """Simulate ``cell`` in ``step_s`` steps until the controller emits its timeline (or
    ``t_max_s``); the controller's events."""
    from cell.diagram import start_simulator

    sim = start_simulator(cell)
    ctx = sim.get_mutable_context()
    sim.Initialize()
    port = cell.diagram.GetOutputPort("controller.events")
    t = 0.0
    while t < t_max_s and not any(e.get("type") == "timeline" for e in port.Eval(ctx)):
        t += step_s
        sim.AdvanceTo(t)
    return port.Eval(ctx)


def settle_probe(scenario="fast"):
    """Moves of several sizes with no fixed wait: the time to in position and still."""
    import numpy as np

    from cell.controller import Emit, Move, Phase
    from cell.diagram import MakeCellDiagram
    from cell.scenario import load_scenario

    moves = [(5, np.pi), (5, -np.pi), (0, 0.002), (0, -0.002), (0, 0.05), (0, -0.05), (1, 0.1), (1, -0.1),
             (0, 0.15), (0, -0.15), (3, 0.0005), (3, -0.0005), (0, 0.0002), (0, -0.0002)]

    def steps(prog):
        q = prog.home_q()
        yield Move(q, settle_s=0.3)
        for k, (j, d) in enumerate(moves):
            q1 = q.copy()
            q1[j] += d
            yield Phase(f"J{j + 1} {d:+.4f} rad")
            yield Move(q1, settle_s=0.0)
            q = q1
        yield Emit({"type": "done"})

    ev = events_until_timeline(MakeCellDiagram(load_scenario(scenario), steps=steps), 60.0, 1.0)
    tl = [e for e in ev if e.get("type") == "timeline"][-1]["phases"]
    print(f"{'move':<18}{'trajectory s':>14}{'to still s':>12}")
    for p, k in tl.items():
        if p.startswith("J"):
            print(f"{p:<18}{k.get('move', 0.0):>14.4f}{k.get('settle', 0.0):>12.4f}")


def trace_actions(scenario, text, max_holes, out, phases=("photo", "rephoto", "approximate", "precise", "screw")):
    """Each action the program yields, with the simulated time it started and ended (an
    instantaneous Emit before and after it carries the controller's clock)."""
    from cell.controller import Emit, Move, Phase, Slide
    from cell.diagram import MakeCellDiagram
    from cell.scenario import load_scenario

    def steps(prog):
        gen = prog.run()
        r = None
        phase = ""
        try:
            a = next(gen)
            while True:
                if isinstance(a, Phase):
                    phase = a.name
                    r = yield a
                elif isinstance(a, Emit):
                    r = yield a
                else:
                    yield Emit({"type": "trace", "phase": phase, "what": type(a).__name__,
                                "label": getattr(a, "label", "") or ("extend" if isinstance(a, Slide) and a.extend else
                                                                      "retract" if isinstance(a, Slide) else ""),
                                "slide_at_s": getattr(a, "slide_at_s", None) if isinstance(a, Move) else None})
                    r = yield a
                    yield Emit({"type": "trace_end"})
                a = gen.send(r)
        except StopIteration:
            return

    sc = load_scenario(scenario, text=(text + "\n" if text else "") + f"max_holes: {int(max_holes)}")
    ev = events_until_timeline(MakeCellDiagram(sc, steps=steps), 600.0, 2.0)
    out(f"{'t0 s':>9}{'dt s':>8}  {'phase':<13}{'action':<12}{'label':<14}slide_at_s")
    cur = None
    for e in ev:
        if e.get("type") == "trace":
            cur = e
        elif e.get("type") == "trace_end" and cur is not None:
            if cur["phase"] in phases:
                sa = cur.get("slide_at_s")
                out(f"{cur['t_emit']:>9.3f}{e['t_emit'] - cur['t_emit']:>8.3f}  {cur['phase']:<13}{cur['what']:<12}"
                    f"{cur['label']:<14}{'' if sa is None else f'{sa:.3f}'}")
            cur = None
    tl = [e for e in ev if e.get("type") == "timeline"][-1]["phases"]
    for p in phases:
        if p in tl:
            out(f"{p}: " + ", ".join(f"{k} {v:.3f}" for k, v in tl[p].items()))


def figures(run: Path) -> dict:
    """A run folder's figures, its prediction recomputed with this checkout's model from the
    plan the run made (``report.json`` keeps the plan and the simulated timeline)."""
    from cell.report import cycle_time_figures
    from cell.simulate import _load_run_folder
    from cell.station import sample_truth

    r = json.loads((run / "report.json").read_text())
    s = r["summary"]
    sc, _, mh = _load_run_folder(run)
    if mh:
        sc.max_holes = int(mh)
    sim = r.get("cycle_time", {}).get("simulated", {})
    events = [dict(r["plan"], type="plan")] + ([{"type": "timeline", "phases": sim["phases"]}] if sim else [])
    if r.get("anchoring"):          # a loose board: the order it ran
        events.append(dict(r["anchoring"], type="anchoring"))
    ct = cycle_time_figures(sc, sample_truth(sc), events, s["sim_time_s"])
    pred = ct.get("predicted", {})
    return {"run": str(run), "holes": s["holes_done"], "ok": s["ok"], "wrong": s["wrong_hole"],
            "max_mm": s["final_error_mm"].get("max"), "sim_s": s["sim_time_s"], "pred_s": pred.get("total_s"),
            "err_pct": ct.get("error_pct"), "per_hole_s": s["mean_hole_cycle_s"], "pred_per_hole_s": pred.get("per_hole_s"),
            "config": _config_of(run), "group": f"{r['panel']} {sc.camera.width} px, {s['holes_done']} holes",
            "phase_error_s": ct.get("phase_error_s", {})}


def _config_of(run: Path) -> str:
    import yaml

    try:
        text = (run / "resolved_scenario.yaml").read_text()
        d = yaml.safe_load(text.split("\n", 1)[1]) if text.startswith("#") else yaml.safe_load(text)
    except Exception:
        return "?"
    proc, seq = d.get("process", "paper"), d.get("sequence", "optimised")
    return "paper-row" if (proc, seq) == ("paper", "row") else proc if seq == "optimised" else f"{proc}-{seq}"


def table(rows, out):
    out(f"{'panel (holes)':<34}{'config':<11}{'holes':>6}{'ok':>4}{'max mm':>8}{'sim s':>9}{'pred s':>9}"
        f"{'err %':>7}{'s/screw':>9}{'pred':>7}{'vs paper':>10}")
    base = {}    # the paper's procedure in the same cell: paper-row, else paper (optimised order)
    for want in ("paper", "paper-row"):
        for r in rows:
            if r["config"] == want:
                base[r["group"]] = r["per_hole_s"]
    for r in rows:
        b = base.get(r["group"])
        ratio = f"{r['per_hole_s'] / b:.3f}" if b and r["per_hole_s"] else "--"
        fmt = lambda v, f: (f.format(v) if v is not None else "--")  # noqa: E731
        out(f"{r['group'][:33]:<34}{r['config']:<11}{r['holes']:>6}{r['ok']:>4}{fmt(r['max_mm'], '{:.4f}'):>8}"
            f"{r['sim_s']:>9.1f}{fmt(r['pred_s'], '{:.1f}'):>9}{fmt(r['err_pct'], '{:+.2f}'):>7}"
            f"{fmt(r['per_hole_s'], '{:.3f}'):>9}{fmt(r['pred_per_hole_s'], '{:.2f}'):>7}{ratio:>10}")


def predict_only(scenarios, out):
    from cell.cycle_inputs import cell_timing, predict, scale_to_arm, view_counts
    from cell.diagram import controller_config
    from cell.scenario import load_scenario, panel_path
    from cell.station import nominal_plate_pose
    from models.panel import load_panel
    from planning.job import plan_job

    out(f"{'scenario':<14}{'config':<11}{'holes':>6}{'photos':>7}{'whole run s':>12}{'screwing s':>11}{'s/screw':>9}")
    for spec in scenarios:
        for name, text in CONFIGS.items():
            sc = load_scenario(spec, text=text)
            cfg = controller_config(sc)
            panel = load_panel(panel_path(sc))
            X = nominal_plate_pose(sc)
            cyc = scale_to_arm(cell_timing(cfg, panel), sc)
            view_counts(cyc, cfg, panel, [])
            plan = plan_job(panel, X_WF=X, fov_mm=cfg.fov_mm, margin_mm=cfg.fov_margin_mm, sequence=cfg.sequence,
                            photos_on_holes=cfg.proc.photos_on_holes, cycle=cyc)
            pr = predict(sc, cfg, panel, plan, X)
            out(f"{spec:<14}{name:<11}{pr.holes:>6}{len(plan.photos):>7}{pr.total_s:>12.1f}"
                f"{pr.per_hole_s * pr.holes:>11.1f}{pr.per_hole_s:>9.3f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=("runs", "settle", "predict", "trace"), default="runs")
    ap.add_argument("--scenario-text", default="", help="YAML over each scenario (part trace)")
    ap.add_argument("--scenario", nargs="+", default=["fast"])
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--max-holes", type=int, default=4, help="0: the whole panel")
    ap.add_argument("--from", dest="runs", nargs="+", default=None, metavar="DIR",
                    help="Read these run folders instead of simulating.")
    args = ap.parse_args(argv)
    out_dir = bench_out("cycle", fresh=True)
    tee = Tee(out_dir / "bench_cycle.txt")
    out = tee
    out(checkout_line("cell"))
    out(load_line())
    if args.part == "settle":
        settle_probe(args.scenario[0])
        return 0
    if args.part == "trace":
        trace_actions(args.scenario[0], args.scenario_text, args.max_holes, out)
        return 0
    if args.part == "predict":
        predict_only(args.scenario, out)
        return 0
    rows = []
    if args.runs:
        for d in args.runs:
            rows.append(figures(Path(d)))
    else:
        from cell.scenario import load_scenario
        from cell.simulate import run_simulation

        for spec in args.scenario:
            for name in args.configs:
                run = out_dir / f"{spec}-{name}"
                run_simulation(load_scenario(spec, text=CONFIGS[name]), run, progress=False, playback=False, plots=False,
                               max_holes=args.max_holes or None, stream=sys.stderr)
                rows.append(figures(run))
    table(rows, out)
    out(f"records: {out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
