"""``screwcell plan``: photos, screw order and predicted cycle time for a panel."""
from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from models.errors import InputError

SCENARIOS = ("blow", "presenter")


def register(subparsers):
    p = subparsers.add_parser("plan", help="plan photos, screw sequence and moves for a panel",
                              description=__doc__.splitlines()[0])
    p.add_argument("panel", metavar="PANEL.yaml")
    p.add_argument("--fov-mm", nargs=2, type=float, metavar=("W", "H"), default=None,
                   help="camera footprint at the working height (default: from the 3664x2748 camera, ~64.1 x 48.1)")
    p.add_argument("--margin-mm", type=float, default=None, help="margin between a countersink and the image edge (1.0)")
    p.add_argument("--scenario", default="blow",
                   help="feeding: 'blow' (blow-feed driver), 'presenter' (one feeder per size beside the plate) "
                        "or a YAML file with feeder: {kind, positions_mm: {M3: [x, y], ...}} and cycle_times:")
    p.add_argument("--order-only", action="store_true", help="order the holes alone as a closed tour (no photos)")
    p.add_argument("--cost", choices=("ruckig", "euclidean"), default="ruckig", help="move cost for --order-only")
    p.add_argument("--time-limit", type=float, default=2.0, help="ILP time limit (s)")
    p.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                   help="draw plate, photos and route (default file: <panel>_plan.png)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("-o", "--output", default=None, help="write the JSON to this file")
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

    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as e:
        raise InputError(arg, None, f"cannot read scenario: {e}") from None
    if not isinstance(data, dict):
        raise InputError(arg, None, "the scenario must be a mapping")
    f = data.get("feeder", {"kind": "blow"}) or {"kind": "blow"}
    if not isinstance(f, dict):
        raise InputError(arg, "feeder", "must be a mapping with kind and positions_mm")
    kind = str(f.get("kind", "blow"))
    if kind not in ("blow", "presenter"):
        raise InputError(arg, "feeder.kind", f"must be blow or presenter, not {kind!r}")
    pos = {}
    for size, xy in (f.get("positions_mm") or {}).items():
        try:
            x, y = (float(v) for v in xy)
        except (TypeError, ValueError):
            raise InputError(arg, f"feeder.positions_mm.{size}", "expected [x, y] in mm") from None
        pos[str(size).upper()] = (x, y)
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


def _write_json(path, payload):
    d = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(suffix=".json", dir=d)
    except OSError as e:
        raise InputError(path, "output", f"cannot write: {e.strerror}") from None
    with os.fdopen(fd, "w") as f:
        json.dump(payload, f, indent=1)
        f.write("\n")
    os.replace(tmp, path)


def _finite(x):
    return None if x is None or not math.isfinite(x) else round(float(x), 4)


def run_plan(args) -> int:
    from models.panel import load_panel

    from .job import DEFAULT_FOV_MM, DEFAULT_MARGIN_MM

    panel = load_panel(args.panel)
    fov = tuple(args.fov_mm) if args.fov_mm else DEFAULT_FOV_MM
    margin = DEFAULT_MARGIN_MM if args.margin_mm is None else args.margin_mm
    if any(not math.isfinite(v) or v <= 0 for v in fov):
        raise InputError(args.panel, "--fov-mm", "W and H must be > 0")
    if not math.isfinite(margin) or margin < 0:
        raise InputError(args.panel, "--margin-mm", "must be >= 0")
    if not panel.holes:
        raise InputError(args.panel, "panel.holes", "no holes to plan")
    plot_path = None
    if args.plot is not None:
        plot_path = args.plot or f"{Path(args.panel).stem}_plan.png"

    if args.order_only:
        from .sequence import order_holes

        res = order_holes(panel.xy(), cost=args.cost,
                          plate_size_m=(panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3))
        ids = [panel.holes[i].id for i in res.order]
        payload = {"sequence": ids, "tour_length_mm": round(res.tour_length_mm, 4), "cost": args.cost,
                   "cost_value": round(res.cost, 6), "cost_unit": "mm" if args.cost == "euclidean" else "s",
                   "baseline_cost_value": round(res.baseline_cost, 6)}
        if plot_path:
            from .plot import plot_plan

            plot_plan(panel, plot_path, sequence=ids + ids[:1], title=f"{panel.name}: order only ({args.cost})")
        if args.output:
            _write_json(args.output, payload)
        if args.json:
            print(json.dumps(payload))
        else:
            unit = payload["cost_unit"]
            print(f"{panel.name}: {len(ids)} holes, closed tour {res.tour_length_mm:.1f} mm; "
                  f"{args.cost} cost {res.cost:.3f} {unit} vs row-by-row {res.baseline_cost:.3f} {unit} "
                  f"({100 * (1 - res.cost / res.baseline_cost) if res.baseline_cost else 0:.1f} % less)")
            print("order:", " ".join(ids))
        return 0

    from .job import plan_job

    feeder, times = _scenario(args.scenario, panel)
    plan = plan_job(panel, fov_mm=fov, margin_mm=margin, feeder=feeder, times=times, time_limit_s=args.time_limit)
    payload = {
        "photos": [{"center_mm": [round(p.center_mm[0], 4), round(p.center_mm[1], 4)], "holes": list(p.hole_ids),
                    "landing_tolerance_mm": _finite(p.landing_tolerance_mm), "ambiguity": round(p.ambiguity, 4),
                    "ambiguity_shift_mm": _finite(p.ambiguity_shift_mm)} for p in plan.photos],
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
    }
    if plot_path:
        from .plot import plot_plan

        plot_plan(panel, plot_path, plan.photos, plan.photo_order, plan.sequence, fov,
                  title=f"{panel.name}: {len(plan.photos)} photos, {plan.cycle_time_s:.1f} s "
                        f"(row-by-row grid {plan.baseline_cycle_time_s:.1f} s)")
    if args.output:
        _write_json(args.output, payload)
    if args.json:
        print(json.dumps(payload))
        return 0
    opt = "optimal" if plan.optimal else f"lower bound {plan.photos_lower_bound}"
    print(f"{panel.name}: {len(panel.holes)} holes, {len(plan.photos)} photos ({opt}); "
          f"paper grid {len(plan.baseline_layout.photos)} photos")
    print(f"{'#':>3} {'photo':>5} {'centre x,y (mm)':>18} {'holes':>5} {'tol (mm)':>8} {'ambiguity':>9}")
    for k, idx in enumerate(plan.photo_order):
        p = plan.photos[idx]
        print(f"{k + 1:>3} {idx:>5} {p.center_mm[0]:>8.2f},{p.center_mm[1]:>8.2f} {len(p.hole_ids):>5} "
              f"{p.landing_tolerance_mm:>8.2f} {p.ambiguity:>9.2f}")
    print(f"predicted cycle time {plan.cycle_time_s:.1f} s vs baseline (grid, row by row) "
          f"{plan.baseline_cycle_time_s:.1f} s: {100 * plan.reduction:.1f} % less ({feeder.kind} feeding)")
    if plot_path:
        print(f"plot: {plot_path}")
    return 0
