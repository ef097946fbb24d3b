"""``screwcell sweep``: success rate, precise iterations and errors over the arm's absolute
error and the plate's placement error (issue "Targets": 0-8 mm, up to +-5 mm / +-2 deg).

Each configuration (arm error level, plate error level, seed) is the base scenario with:

* the arm's DH error sigmas (length, twist, encoder zero) scaled together so that the *true*
  arm drawn from the seed has the requested absolute error: the mean distance, over working
  poses above the plate (camera and driver stops from the planner's IK), between where the
  nominal and the true DH table put the tool points for the same joint angles. The scale is
  found by measuring that arm (``cell.station.sample_truth``), not from a rule of thumb,
  because the error of one random draw differs from its expectation by tens of percent;
* the plate's placement-error bounds (``plate.max_xy_error_mm`` / ``max_yaw_error_deg``);
* the seed (``random_seed`` = base seed + seed index).

Every configuration is a full ``run_simulation`` in its own folder (``scenario.yaml`` beside
its ``log.jsonl`` and ``report.json``), so any result can be rerun and inspected alone.
``sweep.json`` is rewritten after each configuration (atomically), and ``sweep.png`` shows
success rate and error against arm error, one line per plate level.
"""
from __future__ import annotations

import contextlib
import copy
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from models.errors import InputError

DEFAULT_ARM_ERRORS_MM = (0.0, 2.0, 4.0, 6.0, 8.0)
DEFAULT_PLATE_ERRORS = ("0:0", "3:1", "5:2")
SCALE_REL_TOL = 0.01          # measured arm error within 1 % of the requested level
SWEEP_JSON = "sweep.json"
SWEEP_PNG = "sweep.png"


# ---------------------------------------------------------------------------- arguments
def add_arguments(p) -> None:
    p.add_argument("--scenario", default="fast", help="base scenario name or YAML file (default: fast)")
    p.add_argument("--arm-error-mm", nargs="+", default=[str(x) for x in DEFAULT_ARM_ERRORS_MM], metavar="MM",
                   help="arm absolute error levels, mm (nominal vs true tool position; default 0 2 4 6 8)")
    p.add_argument("--plate-error", nargs="+", default=list(DEFAULT_PLATE_ERRORS), metavar="MM:DEG",
                   help="plate placement error bounds, xy mm : yaw deg (default 0:0 3:1 5:2)")
    p.add_argument("--seeds", default="1", help="seeds per configuration (default 1)")
    p.add_argument("--max-holes", default="4", help="holes per run in plan order, 0 = all (default 4)")
    p.add_argument("--out", default="out/sweep", help="sweep folder (default out/sweep)")
    p.add_argument("--json", action="store_true", help="print sweep.json instead of the table")


def parse_arm_levels(values) -> list[float]:
    out = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError("--arm-error-mm", str(v), "not a number") from None
        if not (math.isfinite(x) and x >= 0):
            raise InputError("--arm-error-mm", str(v), "must be a finite number >= 0")
        out.append(x)
    if len(set(out)) != len(out):
        raise InputError("--arm-error-mm", None, "levels repeat")
    return out


def parse_plate_level(text: str) -> tuple[float, float]:
    """``"5:2"`` -> (5.0 mm, 2.0 deg): the bounds of the uniform xy and yaw placement errors."""
    parts = str(text).split(":")
    if len(parts) != 2:
        raise InputError("--plate-error", str(text), "expected XY_MM:YAW_DEG, e.g. 5:2")
    try:
        xy, yaw = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError("--plate-error", str(text), "expected two numbers XY_MM:YAW_DEG") from None
    if not (math.isfinite(xy) and math.isfinite(yaw) and xy >= 0 and yaw >= 0):
        raise InputError("--plate-error", str(text), "both bounds must be finite and >= 0")
    return xy, yaw


def _int_arg(name, text, lo):
    try:
        n = int(str(text))
    except ValueError:
        raise InputError(name, str(text), "not an integer") from None
    if n < lo:
        raise InputError(name, str(text), f"must be >= {lo}")
    return n


# ---------------------------------------------------------------------------- configurations
def sweep_configs(arm_levels_mm, plate_levels, n_seeds: int, base_seed: int) -> list[dict]:
    """Every (arm level, plate level, seed), plate level outermost so that one plot line fills
    in order; each with a stable folder name."""
    configs = []
    for xy, yaw in plate_levels:
        for arm in arm_levels_mm:
            for k in range(n_seeds):
                seed = base_seed + k
                configs.append({"arm_error_mm": float(arm), "plate_xy_mm": float(xy), "plate_yaw_deg": float(yaw),
                                "seed": int(seed),
                                "name": f"arm{arm:g}mm_plate{xy:g}mm{yaw:g}deg_seed{seed}"})
    return configs


def working_poses(scenario) -> list[np.ndarray]:
    """Joint angles of camera and driver stops over five points of the plate (centre and the
    corners inset by 15 %), from the planner's IK on the nominal cell: the configurations
    where the arm's absolute error matters."""
    from models.panel import load_panel
    from planning.ik import StopIk

    from .scenario import panel_path
    from .station import nominal_plate_pose

    panel = load_panel(panel_path(scenario))
    W, H, T = panel.width_mm, panel.height_mm, panel.thickness_mm
    ik = StopIk(X_WF=nominal_plate_pose(scenario), plate_size_m=(W * 1e-3, H * 1e-3, T * 1e-3))
    points = [(0.5 * W, 0.5 * H)] + [(fx * W, fy * H) for fx in (0.15, 0.85) for fy in (0.15, 0.85)]
    poses = []
    for p in points:
        poses.append(ik.camera(p).q)
        poses.append(ik.driver(p).q)
    return poses


def tool_points_flange() -> list[np.ndarray]:
    from models.end_effector import tool_frame_offsets

    f = tool_frame_offsets()
    return [f["camera_optical"][:3, 3], f["driver_axis"][:3, 3]]


def absolute_error_mm(dh_nominal, dh_true, poses, points=None) -> float:
    """Mean distance (mm) between where the nominal and the true arm put the tool points
    (camera centre, bit tip) for the same joint angles, over ``poses``."""
    from models.arm import fk_flange

    points = tool_points_flange() if points is None else points
    d = []
    for q in poses:
        Tn, Tt = fk_flange(dh_nominal, q), fk_flange(dh_true, q)
        for p in points:
            ph = np.r_[p, 1.0]
            d.append(np.linalg.norm((Tn @ ph - Tt @ ph)[:3]))
    return 1e3 * float(np.mean(d))


def scaled_arm(base_errors, scale: float):
    e = copy.deepcopy(base_errors)
    e.sigma_length_mm = base_errors.sigma_length_mm * scale
    e.sigma_twist_deg = base_errors.sigma_twist_deg * scale
    e.sigma_encoder_deg = base_errors.sigma_encoder_deg * scale
    return e


def calibrate_arm_scale(measure, level_mm: float, tol: float = SCALE_REL_TOL, max_iter: int = 8) -> tuple[float, float]:
    """The sigma scale s with ``measure(s)`` (the seed's true-arm error, mm) at ``level_mm``.

    The seed fixes the standard-normal draws, so the DH perturbation is s times a fixed
    vector and the error is nearly linear in s: start from the linear guess and refine by
    secant steps. Returns (scale, measured error)."""
    if level_mm == 0:
        return 0.0, measure(0.0)
    e1 = measure(1.0)
    if not (e1 > 0):
        raise InputError("scenario", "arm_errors", "the base scenario's arm has no error to scale")
    s_prev, e_prev = 1.0, e1
    s = level_mm / e1
    e = measure(s)
    for _ in range(max_iter):
        if abs(e - level_mm) <= tol * level_mm:
            break
        slope = (e - e_prev) / (s - s_prev) if s != s_prev else e / s
        s_prev, e_prev = s, e
        s = s + (level_mm - e) / slope if slope > 0 else s * level_mm / e
        e = measure(s)
    return s, e


def config_scenario(base, cfg: dict, arm_scale: float):
    s = copy.deepcopy(base)
    s.arm_errors = scaled_arm(base.arm_errors, arm_scale)
    s.plate.max_xy_error_mm = cfg["plate_xy_mm"]
    s.plate.max_yaw_error_deg = cfg["plate_yaw_deg"]
    s.random_seed = cfg["seed"]
    return s


def base_arm_errors(base):
    """The sigma ratios to scale: the base scenario's, or the default arm's if it has none."""
    from .scenario import ArmErrors

    e = base.arm_errors
    if e.sigma_length_mm == 0 and e.sigma_twist_deg == 0 and e.sigma_encoder_deg == 0:
        d = ArmErrors()
        e = copy.deepcopy(e)
        e.sigma_length_mm, e.sigma_twist_deg, e.sigma_encoder_deg = d.sigma_length_mm, d.sigma_twist_deg, d.sigma_encoder_deg
    return e


def write_config_scenario(scenario, path: Path):
    """Dump the scenario as YAML and check that it loads back to the same arm, plate and seed."""
    from pydrake.common.yaml import yaml_dump_typed

    from .scenario import load_scenario
    from .simulate import atomic_write

    atomic_write(path, yaml_dump_typed(scenario))
    back = load_scenario(str(path))
    for got, want, name in ((back.arm_errors.sigma_length_mm, scenario.arm_errors.sigma_length_mm, "arm_errors.sigma_length_mm"),
                            (back.arm_errors.sigma_twist_deg, scenario.arm_errors.sigma_twist_deg, "arm_errors.sigma_twist_deg"),
                            (back.arm_errors.sigma_encoder_deg, scenario.arm_errors.sigma_encoder_deg, "arm_errors.sigma_encoder_deg"),
                            (back.plate.max_xy_error_mm, scenario.plate.max_xy_error_mm, "plate.max_xy_error_mm"),
                            (back.plate.max_yaw_error_deg, scenario.plate.max_yaw_error_deg, "plate.max_yaw_error_deg"),
                            (back.random_seed, scenario.random_seed, "random_seed"),
                            (back.panel, scenario.panel, "panel"), (back.camera.width, scenario.camera.width, "camera.width")):
        if not (got == want or (isinstance(want, float) and math.isclose(got, want, rel_tol=1e-12, abs_tol=1e-15))):
            raise InputError(str(path), name, f"does not load back ({got!r} != {want!r})")
    return back


def plate_error_drawn(truth) -> dict:
    """The placement error the seed actually drew (truth, for the table)."""
    dX = truth.X_WF_nominal.inverse() @ truth.X_WF_true
    return {"xy_mm": float(np.linalg.norm(dX.translation()[:2]) * 1e3),
            "yaw_deg": float(math.degrees(dX.rotation().ToRollPitchYaw().yaw_angle()))}


# ---------------------------------------------------------------------------- aggregation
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
    for r in results:
        groups.setdefault((r["arm_error_mm"], r["plate_xy_mm"], r["plate_yaw_deg"]), []).append(r)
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
              "wrong_hole": sum(r["wrong_hole"] for r in results),
              "final_error_mm": _stats([x for r in results for x in r.get("_final_errors", [])]),
              "configs_stopped_early": sum(1 for r in results if r.get("error"))}
    return {"rows": rows, "totals": totals}


# ---------------------------------------------------------------------------- output
def format_table(agg: dict) -> str:
    head = (f"{'arm mm':>7} {'meas':>5} {'plate':>7} {'ok/plan':>8} {'succ':>5} {'iters 0/1/2/3+':>15} "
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
        lines.append(f"{r['arm_error_mm']:>7g} {r['arm_error_measured_mm']:>5.2f} {r['plate_xy_mm']:>3g}:{r['plate_yaw_deg']:<3g} "
                     f"{r['ok']:>3}/{r['planned']:<4} {sr:>5} {hist:>15} {f('mean'):>9} {f('p95'):>7} {f('max'):>7} "
                     f"{r['wrong_hole']:>5} {fr['mean'] if fr.get('n') else float('nan'):>8.3f} {r['sim_time_s']:>6.0f} {r['wall_time_s']:>6.0f}  {why}")
    t = agg["totals"]
    lines.append(f"total: {t['ok']}/{t['planned']} holes ok over {t['configs']} configs, "
                 f"{t['wrong_hole']} screws into a wrong hole, {t['configs_stopped_early']} runs stopped early")
    return "\n".join(lines)


def write_plot(agg: dict, path: Path, title: str) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .simulate import atomic_write

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    by_plate = {}
    for r in agg["rows"]:
        by_plate.setdefault((r["plate_xy_mm"], r["plate_yaw_deg"]), []).append(r)
    for (xy, yaw), rows in by_plate.items():
        rows = sorted(rows, key=lambda r: r["arm_error_mm"])
        x = [r["arm_error_measured_mm"] for r in rows]
        label = f"plate +-{xy:g} mm / +-{yaw:g} deg"
        axes[0].plot(x, [100 * (r["success_rate"] or 0) for r in rows], "o-", label=label)
        mean = [r["final_error_mm"].get("mean", np.nan) for r in rows]
        mx = [r["final_error_mm"].get("max", np.nan) for r in rows]
        line, = axes[1].plot(x, mean, "o-", label=f"{label}: mean")
        axes[1].plot(x, mx, "v--", color=line.get_color(), alpha=0.7, label=f"{label}: max")
    axes[0].set_xlabel("arm absolute error (mm, measured)")
    axes[0].set_ylabel("holes screwed OK (%)")
    axes[0].set_ylim(-5, 105)
    axes[0].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].axhline(0.05, color="k", lw=0.8, ls=":", label="0.05 mm target")
    axes[1].set_xlim(axes[0].get_xlim())   # same arm-error axis, even where no hole was screwed
    axes[1].set_xlabel("arm absolute error (mm, measured)")
    axes[1].set_ylabel("true screwdriver-axis error (mm)")
    axes[1].grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(path, buf.getvalue())


def _public(results):
    return [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]


# ---------------------------------------------------------------------------- the sweep
def run_config(base, cfg: dict, cfg_dir: Path, poses, arm_base, max_holes: int) -> dict:
    """Scale the arm for this seed, write the scenario, run the cell, read its log."""
    from .simulate import LOG, read_log, run_simulation
    from .station import sample_truth

    def measure(scale):
        trial = config_scenario(base, cfg, 0.0)
        trial.arm_errors = scaled_arm(arm_base, scale)
        truth = sample_truth(trial)
        return absolute_error_mm(truth.dh_nominal, truth.dh_true, poses)

    scale, measured = calibrate_arm_scale(measure, cfg["arm_error_mm"])
    scenario = config_scenario(base, cfg, 0.0)
    scenario.arm_errors = scaled_arm(arm_base, scale)
    scenario.max_holes = max_holes
    cfg_dir.mkdir(parents=True, exist_ok=True)
    spec = cfg_dir / "scenario.yaml"
    write_config_scenario(scenario, spec)
    truth = sample_truth(scenario)
    n_holes = len(truth.panel.holes)
    planned = min(n_holes, max_holes) if max_holes else n_holes
    report, error = None, None
    t0 = time.perf_counter()
    with open(cfg_dir / "simulate.txt", "w") as sink, contextlib.redirect_stdout(sink):
        try:
            report = run_simulation(str(spec), cfg_dir, playback=False, plots=False, progress=False,
                                    max_holes=max_holes or None, stream=sink)
        except InputError:
            raise
        except Exception as e:   # a run that crashes is a result of the sweep, not its end
            error = f"{type(e).__name__}: {str(e).splitlines()[-1] if str(e) else ''}"
            print(f"sweep: run crashed: {error}", file=sink)
    records = read_log(cfg_dir / LOG, warn=lambda m: None)
    res = config_result(cfg, planned, records, report, error)
    res.update({"arm_scale": scale, "arm_error_measured_mm": measured,
                "sigma_length_mm": scenario.arm_errors.sigma_length_mm,
                "sigma_twist_deg": scenario.arm_errors.sigma_twist_deg,
                "sigma_encoder_deg": scenario.arm_errors.sigma_encoder_deg,
                "plate_error_drawn": plate_error_drawn(truth), "folder": cfg["name"],
                "config_wall_s": time.perf_counter() - t0})
    return res


def run(args) -> int:
    from .scenario import load_scenario
    from .simulate import atomic_write

    arm_levels = parse_arm_levels(args.arm_error_mm)
    plate_levels = [parse_plate_level(x) for x in args.plate_error]
    if len(set(plate_levels)) != len(plate_levels):
        raise InputError("--plate-error", None, "levels repeat")
    n_seeds = _int_arg("--seeds", args.seeds, 1)
    max_holes = _int_arg("--max-holes", args.max_holes, 0)
    base = load_scenario(args.scenario)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(str(out), "--out", f"cannot create the sweep folder: {e.strerror}") from None
    configs = sweep_configs(arm_levels, plate_levels, n_seeds, base.random_seed)
    err = sys.stderr
    print(f"sweep: {len(configs)} configs ({len(arm_levels)} arm x {len(plate_levels)} plate x {n_seeds} seeds) "
          f"of scenario {args.scenario!r}, {max_holes or 'all'} holes each, into {out}", file=err)
    t0 = time.perf_counter()
    poses = working_poses(base)
    arm_base = base_arm_errors(base)
    results = []
    meta = {"scenario": str(args.scenario), "arm_error_mm": arm_levels,
            "plate_error": [{"xy_mm": a, "yaw_deg": b} for a, b in plate_levels], "seeds": n_seeds,
            "max_holes": max_holes,
            "arm_error_definition": "mean |nominal - true| position of camera centre and bit tip over "
                                    f"{len(poses)} camera/driver stops above the plate, same joint angles",
            "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
    for i, cfg in enumerate(configs):
        res = run_config(base, cfg, out / cfg["name"], poses, arm_base, max_holes)
        results.append(res)
        agg = aggregate(results)
        atomic_write(out / SWEEP_JSON, json.dumps(meta | {"complete": i + 1 == len(configs), "configs": _public(results)} | agg,
                                                 indent=2))
        el = time.perf_counter() - t0
        eta = el / (i + 1) * (len(configs) - i - 1)
        sr = res["success_rate"]
        flag = f"  !!! {res['wrong_hole']} WRONG HOLE(S): {res['wrong_hole_ids']}" if res["wrong_hole"] else ""
        print(f"sweep: [{i + 1}/{len(configs)}] {cfg['name']}: arm {res['arm_error_measured_mm']:.2f} mm, "
              f"{res['ok']}/{res['planned']} ok ({100 * sr:.0f}%)" + (f", stopped: {res['error']}" if res.get("error") else "")
              + f"  {el:.0f}s elapsed, ETA {eta:.0f}s{flag}", file=err)
    agg = aggregate(results)
    write_plot(agg, out / SWEEP_PNG, f"screwcell sweep: {args.scenario}, {max_holes or 'all'} holes x {n_seeds} seed(s) per point")
    if args.json:
        print((out / SWEEP_JSON).read_text())
    else:
        print(format_table(agg))
        print(f"sweep: wrote {out / SWEEP_JSON} and {out / SWEEP_PNG}")
    wrong = agg["totals"]["wrong_hole"]
    if wrong:
        print(f"sweep: ERROR: {wrong} screw(s) went into a WRONG HOLE -- the Figure-1 failure "
              f"(configs: {', '.join(r['name'] for r in results if r['wrong_hole'])})", file=err)
        return 1
    return 0
