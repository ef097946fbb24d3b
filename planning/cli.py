"""``screwcell plan``: photos, screw order and predicted cycle time for a panel."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from models.arm import JOINT_NAMES
from models.errors import InputError
from models.screw_sizes import SCREW_SIZES

from .robot_table import (FIG1_AMBIGUITY, _deg, hole_table, photo_stops, plate_pose_text,  # noqa: F401
                          reach_error, write_csv)

SCENARIOS = ("blow", "presenter")


OUTPUT_FLAGS = ("-o", "--output", "--out")   # one output flag across verbs; every spelling works


def add_plan_arguments(p) -> None:
    p.add_argument("panel", metavar="PANEL.yaml", nargs="?", default=None,
                   help="The panel to plan (a YAML file; with a simulate --scenario it may be left out "
                        "and the scenario's panel is planned).")
    p.add_argument("--fov-mm", nargs=2, type=float, metavar=("W", "H"), default=None,
                   help="Camera footprint at the working height in mm (default: from the scenario's camera, "
                        "or the 3664 x 2748 px camera, about 64.1 x 48.1 mm).")
    p.add_argument("--margin-mm", type=float, default=None,
                   help="Margin between a countersink and the image edge in mm (default 1.0, or the scenario's fov_margin_mm).")
    p.add_argument("--scenario", default="blow",
                   help="Feeding and cell: 'blow' (blow-feed driver, the default), 'presenter' (one feeder per size "
                        "beside the plate), a YAML file with feeder: {kind, positions_mm: {M3: [x, y]}} and "
                        "cycle_times: {photo_s: ...}, or any scenario that simulate takes (a name or YAML), "
                        "whose camera, plate pose and feeding are then used.")
    p.add_argument("--order-only", action="store_true",
                   help="Order the holes alone as a closed tour, without photos or joint values.")
    p.add_argument("--cost", choices=("ruckig", "euclidean"), default="ruckig",
                   help="Move cost for --order-only: time-optimal joint moves (ruckig) or straight-line mm.")
    p.add_argument("--node-limit", type=int, default=None,
                   help="Branch-and-bound nodes per independent group of the photo-layout ILP "
                        "(a deterministic work budget; default: the planner's, 2000).")
    p.add_argument("--time-limit", type=float, default=None,
                   help="Deprecated: a time limit in seconds, mapped to a node budget (1000 nodes per second).")
    p.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                   help="Draw plate, photos, feeders and route into a PNG (default file: <panel>_plan.png).")
    p.add_argument("--json", action="store_true", help="Print the plan as JSON on stdout instead of text.")
    p.add_argument(*OUTPUT_FLAGS, dest="output", default=None, metavar="FILE",
                   help="Write the plan JSON to this file (mode 0644 under the umask).")
    p.add_argument("--force", action="store_true",
                   help="If an output (-o, --csv, --plot) exists, move it aside to FILE.1, FILE.2, ... and write anew "
                        "(an input is never replaced).")
    p.add_argument("--csv", default=None, metavar="FILE",
                   help="Write the per-hole robot table (order, hole, size, x/y in {F}, photo, camera and driver "
                        "joint values in degrees) as CSV.")


def register(subparsers):
    p = subparsers.add_parser("plan", help="Plan photos, screw sequence and joint values for a panel.",
                              description=__doc__.splitlines()[0])
    add_plan_arguments(p)
    p.set_defaults(func=run_plan)


def _scenario(arg, panel):
    from .sequence import CycleTimes, Feeder

    if arg in (None, "", "blow"):
        return Feeder("blow"), CycleTimes()
    if arg == "presenter":
        sizes = sorted({h.size for h in panel.holes}, key=lambda s: float(s[1:]))
        step = panel.width_mm / max(len(sizes), 1)
        return Feeder("presenter", {s: (step * (k + 0.5), -40.0) for k, s in enumerate(sizes)}), CycleTimes()
    path = Path(arg)
    if not path.is_file():
        raise InputError(arg, "scenario", "not 'blow', 'presenter' or an existing YAML file")
    import yaml

    from models.panel import read_text_utf8

    text = read_text_utf8(path)
    try:
        data = yaml.safe_load(text) or {}
    except (yaml.YAMLError, RecursionError) as e:
        raise InputError(arg, None, f"cannot read scenario: {e}") from None
    if not isinstance(data, dict):
        raise InputError(arg, None, "the scenario must be a mapping")
    for k in data:
        if k not in ("feeder", "cycle_times"):
            raise InputError(arg, str(k), "unknown key of a plan-only scenario (known: feeder, cycle_times)")
    f = data.get("feeder", {"kind": "blow"}) or {"kind": "blow"}
    if not isinstance(f, dict):
        raise InputError(arg, "feeder", "must be a mapping with kind and positions_mm")
    for k in f:
        if k not in ("kind", "positions_mm"):
            raise InputError(arg, f"feeder.{k}", "unknown key (known: kind, positions_mm)")
    kind = str(f.get("kind", "blow"))
    if kind not in ("blow", "presenter"):
        raise InputError(arg, "feeder.kind", f"must be blow or presenter, not {kind!r}")
    pos = {}
    raw_pos = f.get("positions_mm") or {}
    if not isinstance(raw_pos, dict):
        raise InputError(arg, "feeder.positions_mm", "must be a mapping {M3: [x, y], ...} in mm")
    for size, xy in raw_pos.items():
        try:
            x, y = (float(v) for v in xy)
        except (TypeError, ValueError):
            raise InputError(arg, f"feeder.positions_mm.{size}", "expected [x, y] in mm") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(arg, f"feeder.positions_mm.{size}", f"must be finite, got [{x}, {y}]")
        key = str(size).strip().upper()
        if key not in SCREW_SIZES:
            raise InputError(arg, f"feeder.positions_mm.{size}", f"not a screw size (known: {', '.join(SCREW_SIZES)})")
        if key in pos:
            raise InputError(arg, f"feeder.positions_mm.{size}", f"{key} is given twice")
        pos[key] = (x, y)
    if kind == "presenter":
        missing = sorted({h.size for h in panel.holes} - set(pos))
        if missing:
            raise InputError(arg, f"feeder.positions_mm.{missing[0]}", "no feeder for this screw size")
    times = CycleTimes()
    ct = data.get("cycle_times") or {}
    if not isinstance(ct, dict):
        raise InputError(arg, "cycle_times", "must be a mapping")
    kw = {}
    for k, v in ct.items():
        if k not in CycleTimes.__dataclass_fields__:
            raise InputError(arg, f"cycle_times.{k}", f"unknown (known: {', '.join(CycleTimes.__dataclass_fields__)})")
        try:
            kw[k] = float(v)
        except (TypeError, ValueError):
            raise InputError(arg, f"cycle_times.{k}", "expected seconds") from None
        if not math.isfinite(kw[k]) or kw[k] < 0:
            raise InputError(arg, f"cycle_times.{k}", "must be >= 0")
    return Feeder(kind, pos), CycleTimes(**{**times.__dict__, **kw})


def _write_json(path, payload, inputs=None, force=False):
    from models.outputs import write_text

    write_text(path, json.dumps(payload, indent=1) + "\n", inputs=inputs, force=force)


def _finite(x):
    return None if x is None or not math.isfinite(x) else round(float(x), 4)


@dataclass
class PlanContext:
    """What a cell scenario fixes for the plan (``cell/plan_cli.py`` builds it from a simulate
    scenario); None fields fall back to the flags and defaults."""
    label: str = ""
    X_WF: object = None           # RigidTransform of {F} in the robot base frame
    fov_mm: tuple | None = None
    margin_mm: float | None = None
    feeder: object = None
    times: object = None
    sequence: str = "optimised"   # or "row": the paper's photos and order
    photos_on_holes: bool = False  # each photo centred on one of its holes (process fast)
    cycle: object = None          # planning.cycle_time.CellTiming: order on the predicted cycle
    predict: object = None        # plan -> planning.cycle_time.Prediction of the whole run (a cell scenario)
    holes: tuple = ()             # the scenario screws only these ids (empty: all) ...
    max_holes: int = 0            # ... and at most this many, in plan order (0: no limit)


def run_plan(args, context: PlanContext | None = None) -> int:
    from models.panel import load_panel

    from .ik import IkError
    from .job import DEFAULT_FOV_MM, DEFAULT_MARGIN_MM

    ctx = context or PlanContext()
    if args.panel is None:
        raise InputError(None, "PANEL.yaml", "give the panel to plan (or a simulate --scenario that names one)")
    panel = load_panel(args.panel)
    fov = tuple(args.fov_mm) if args.fov_mm else (ctx.fov_mm or DEFAULT_FOV_MM)
    margin = args.margin_mm if args.margin_mm is not None else (
        ctx.margin_mm if ctx.margin_mm is not None else DEFAULT_MARGIN_MM)
    if any(not math.isfinite(v) or v <= 0 for v in fov):
        raise InputError(args.panel, "--fov-mm", "W and H must be > 0")
    if not math.isfinite(margin) or margin < 0:
        raise InputError(args.panel, "--margin-mm", "must be >= 0")
    if args.time_limit is not None and (not math.isfinite(args.time_limit) or args.time_limit <= 0):
        raise InputError(None, "--time-limit", f"must be > 0 s, got {args.time_limit}")
    if args.node_limit is not None and args.node_limit < 1:
        raise InputError(None, "--node-limit", f"must be >= 1, got {args.node_limit}")
    if not panel.holes:
        raise InputError(args.panel, "panel.holes", "no holes to plan")
    plot_path = None
    if args.plot is not None:
        plot_path = args.plot or f"{Path(args.panel).stem}_plan.png"
    from models.outputs import precheck_output

    inputs = [args.panel] + ([args.scenario] if args.scenario and Path(args.scenario).is_file() else [])
    force = bool(getattr(args, "force", False))
    outs = [("--output", args.output), ("--csv", getattr(args, "csv", None)), ("--plot", plot_path)]
    named = [p for _, p in outs if p]
    if len({str(Path(p).resolve()) for p in named}) < len(named):
        raise InputError(None, "--output", "two outputs name the same file")
    for flag, path in outs[:2]:
        if path is not None and not str(path).strip():
            raise InputError(None, flag, "an empty file name")
    if args.order_only and getattr(args, "csv", None):
        raise InputError(None, "--csv", "the robot table needs the plan's joint values: drop --order-only")
    for flag, path in outs:         # said now, not after the plan's seconds of work
        if path:
            precheck_output(path, inputs, force, flag)
    args._out_guard = {"inputs": inputs, "force": force}

    if args.order_only:
        try:
            return _order_only(args, panel, plot_path)
        except IkError as e:
            raise reach_error(args.panel, panel, None, e, "") from None

    from .job import plan_job

    if ctx.feeder is not None:
        feeder, times = ctx.feeder, ctx.times
        if times is None:
            from .sequence import CycleTimes

            times = CycleTimes()
    else:
        feeder, times = _scenario(args.scenario, panel)
    if feeder.kind == "presenter":
        missing = sorted({h.size for h in panel.holes} - set(feeder.positions_mm))
        if missing:
            raise InputError(ctx.label or args.scenario, f"feeder.{missing[0]}", "no presenter feeder for this screw size")
    try:
        plan = plan_job(panel, X_WF=ctx.X_WF, fov_mm=fov, margin_mm=margin, feeder=feeder, times=times,
                        time_limit_s=args.time_limit, node_limit=args.node_limit, sequence=ctx.sequence,
                        photos_on_holes=ctx.photos_on_holes, cycle=ctx.cycle)
        feeder_q = {}
        if feeder.kind == "presenter":
            from .ik import _solver_for

            solver = _solver_for(ctx.X_WF, (panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3))
            feeder_q = {s: _deg(solver.driver(feeder.positions_mm[s], plan.home_q).q)
                        for s in sorted({h.size for h in panel.holes})}
    except IkError as e:
        feed_src = args.scenario if args.scenario and Path(args.scenario).is_file() else (ctx.label or None)
        raise reach_error(args.panel, panel, ctx.X_WF, e, ctx.label,
                          feeder.positions_mm if feeder.kind == "presenter" else None, feed_src) from None
    stops = photo_stops(plan)
    table = hole_table(plan, panel)
    payload = {
        "photos": [{"center_mm": [round(p.center_mm[0], 4), round(p.center_mm[1], 4)], "holes": list(p.hole_ids),
                    "landing_tolerance_mm": _finite(p.landing_tolerance_mm), "ambiguity": round(p.ambiguity, 4),
                    "ambiguity_shift_mm": _finite(p.ambiguity_shift_mm),
                    "fig1_risk": bool(p.ambiguity >= FIG1_AMBIGUITY)} for p in plan.photos],
        "sequence": plan.sequence,
        "photo_order": plan.photo_order,
        "cycle_time_s": round(plan.cycle_time_s, 4),
        "baseline_cycle_time_s": round(plan.baseline_cycle_time_s, 4),
        "photos_lower_bound": plan.photos_lower_bound,
        "optimal": plan.optimal,
        "baseline_photos": len(plan.baseline_layout.photos),
        "feeder": feeder.kind,
        "fov_mm": [round(v, 4) for v in fov],
        "margin_mm": margin,
        "photo_q": [[round(float(v), 9) for v in q] for q in plan.photo_q],
        "photo_q_unit": "rad",
        "joint_names": list(JOINT_NAMES),
        "frame": "{F}: origin at plate corner a, X along the long edge, Y along the short edge, Z out of the face; mm",
        "plate_pose": plate_pose_text(ctx.X_WF, panel),
        "scenario": ctx.label or args.scenario,
        "home_q_deg": _deg(plan.home_q),
        "photo_stops": stops,
        "holes": table,
        "feeders": {s: {"position_F_mm": [round(v, 4) for v in feeder.positions_mm[s]], "driver_q_deg": q}
                    for s, q in feeder_q.items()},
        "fig1_risk_photos": [s["photo"] for s in stops if s["fig1_risk"]],
    }
    if ctx.holes or ctx.max_holes:
        # what the scenario screws (holes:, max_holes: in plan order, as the cell's program takes them)
        chosen = [h for h in plan.sequence if not ctx.holes or h in set(ctx.holes)]
        chosen = set(chosen[:ctx.max_holes] if ctx.max_holes else chosen)
        for row in table:
            row["screw"] = row["hole_id"] in chosen
        payload["holes_screwed"] = len(chosen)
    prediction = ctx.predict(plan) if ctx.predict is not None else None
    if prediction is not None:
        payload["predicted_run"] = prediction.to_json()
        gap = prediction.total_s - plan.cycle_time_s
        if abs(gap) > 0.5:
            # cycle_time_s is the model the hole order was optimised on; the whole-run prediction
            # also counts what that model leaves out (the attitude probe's readings at each hole)
            payload["cycle_time_note"] = (f"cycle_time_s is the planner's order model; the whole run is predicted at "
                                          f"{prediction.total_s:.1f} s (predicted_run.total_s), {gap:+.1f} s")
    if plot_path:
        from .plot import plot_plan

        plot_plan(panel, plot_path, plan.photos, plan.photo_order, plan.sequence, fov,
                  title=f"{panel.name}: {len(plan.photos)} photos, {plan.cycle_time_s:.1f} s "
                        f"(row-by-row grid {plan.baseline_cycle_time_s:.1f} s)",
                  feeders=feeder.positions_mm if feeder.kind == "presenter" else None,
                  risky=payload["fig1_risk_photos"], **args._out_guard)
    if args.output:
        _write_json(args.output, payload, **args._out_guard)
    if getattr(args, "csv", None):
        write_csv(args.csv, table, **args._out_guard)
    if args.json:
        print(json.dumps(payload))
        return 0
    opt = "optimal" if plan.optimal else f"lower bound {plan.photos_lower_bound}"
    print(f"{panel.name}: {len(panel.holes)} holes, {len(plan.photos)} photos ({opt}); "
          f"paper grid {len(plan.baseline_layout.photos)} photos")
    print(f"{'#':>3} {'photo':>5} {'centre x,y (mm)':>18} {'holes':>5} {'tol (mm)':>8} {'ambiguity':>9}")
    for k, idx in enumerate(plan.photo_order):
        p = plan.photos[idx]
        flag = "  Fig. 1 risk: a regular pitch, every hole has a shifted twin" if p.ambiguity >= FIG1_AMBIGUITY else ""
        print(f"{k + 1:>3} {idx:>5} {p.center_mm[0]:>8.2f},{p.center_mm[1]:>8.2f} {len(p.hole_ids):>5} "
              f"{p.landing_tolerance_mm:>8.2f} {p.ambiguity:>9.2f}{flag}")
    if payload["fig1_risk_photos"]:
        print(f"{len(payload['fig1_risk_photos'])} photo(s) fully ambiguous (paper Fig. 1): the approximate stage "
              "must land within the tolerance shown, or the servo may centre on a neighbour")
    if plan.predicted:
        print(f"predicted run {plan.cycle_time_s:.1f} s vs the paper's procedure (grid photos, row order, "
              f"process paper) {plan.baseline_cycle_time_s:.1f} s: {100 * plan.reduction:.1f} % less ({feeder.kind} feeding)")
    else:
        print(f"predicted cycle time {plan.cycle_time_s:.1f} s vs baseline (grid, row by row) "
              f"{plan.baseline_cycle_time_s:.1f} s: {100 * plan.reduction:.1f} % less ({feeder.kind} feeding)")
    if "holes_screwed" in payload:
        print(f"the scenario screws {payload['holes_screwed']} of the {len(table)} holes (holes: / max_holes); "
              "the table lists all, its 'screw' key marks them (the --csv table lists all)")
    if prediction is not None:
        if "cycle_time_note" in payload:
            print(f"note: {payload['cycle_time_note']}")
        print_prediction(prediction)
    if plot_path:
        print(f"plot: {plot_path}")
    return 0


def print_prediction(pred, stream=None):
    """The whole run as the cycle-time model predicts it, per phase (s) and kind."""
    import sys

    w = (stream or sys.stdout).write
    kinds = ("move", "settle", "photo", "laser", "compute", "slide", "wait", "tighten")
    w(f"predicted run (cycle-time model): {pred.total_s:.1f} s, {pred.holes} holes, "
      f"{pred.per_hole_s:.2f} s per hole (photos included)\n")
    w(f"  {'phase':<20}{'total':>8}" + "".join(f"{k:>9}" for k in kinds) + "\n")
    for p, ks in pred.phases.items():
        w(f"  {p:<20}{sum(ks.values()):>8.2f}" + "".join(f"{ks.get(k, 0.0):>9.2f}" for k in kinds) + "\n")


def _order_only(args, panel, plot_path) -> int:
    from .sequence import order_holes

    res = order_holes(panel.xy(), cost=args.cost,
                      plate_size_m=(panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3))
    ids = [panel.holes[i].id for i in res.order]
    payload = {"sequence": ids, "tour_length_mm": round(res.tour_length_mm, 4), "cost": args.cost,
               "cost_value": round(res.cost, 6), "cost_unit": "mm" if args.cost == "euclidean" else "s",
               "baseline_cost_value": round(res.baseline_cost, 6)}
    if plot_path:
        from .plot import plot_plan

        plot_plan(panel, plot_path, sequence=ids + ids[:1], title=f"{panel.name}: order only ({args.cost})",
                  **args._out_guard)
    if args.output:
        _write_json(args.output, payload, **args._out_guard)
    if args.json:
        print(json.dumps(payload))
    else:
        unit = payload["cost_unit"]
        print(f"{panel.name}: {len(ids)} holes, closed tour {res.tour_length_mm:.1f} mm; "
              f"{args.cost} cost {res.cost:.3f} {unit} vs row-by-row {res.baseline_cost:.3f} {unit} "
              f"({100 * (1 - res.cost / res.baseline_cost) if res.baseline_cost else 0:.1f} % less)")
        print("order:", " ".join(ids))
    return 0
