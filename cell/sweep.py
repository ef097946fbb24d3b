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

Every configuration is a full ``run_simulation``, run as one Ray task (``cell.sweep_ray``) in a
private folder on its worker and stored whole, as its own folder (``scenario.yaml`` beside its
``log.jsonl`` and ``report.json``), once it has finished, so any result can be rerun and
inspected alone. The sweep folder, its journal ``results.jsonl`` (appended and fsynced as each
configuration completes; ``--resume`` never reruns what is in it), ``sweep.json`` and
``sweep.png`` belong to ``cell.sweep_driver``; the figures to ``cell.sweep_report``.
A configuration's result depends only on its scenario and seed: the worker process runs that
one configuration and exits, and nothing in it reads the clock or the engine.
"""
from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from models.errors import InputError

from .arm_error import (SCALE_REL_TOL, absolute_error_mm, base_arm_errors, calibrate_arm_scale,  # noqa: F401
                        scaled_arm, tool_points_flange, working_poses)
from .sweep_report import _public, aggregate, config_result, format_table, wilson_interval, write_plot  # noqa: F401

DEFAULT_ARM_ERRORS_MM = (0.0, 2.0, 4.0, 6.0, 8.0)
MAX_ARM_ERROR_MM = 50.0        # --arm-error-mm above this is a typo, not an arm
MAX_PLATE_XY_MM = 100.0        # --plate-error: a plate placed this far off is not on its fixture
DEFAULT_PLATE_ERRORS = ("0:0", "3:1", "5:2")
SWEEP_JSON = "sweep.json"
SWEEP_PNG = "sweep.png"
SWEEP_RUN = "sweep_run.json"          # the sweep's settings, written once, read by --resume
BASE_SCENARIO = "base_scenario.yaml"  # the base scenario as loaded, so a resume uses the same one
RESULTS = "results.jsonl"             # one line per finished configuration, appended and fsynced
DEFAULT_SCENARIO = "fast"
POPULATION_ARM_MAX_MM = 8.0
POPULATION_PLATE = "5:2"
ARM_BIN_MM = 2.0              # population rows: cells pooled per 2 mm of drawn arm error
DEFAULT_OUT = "out/sweep"


# ---------------------------------------------------------------------------- arguments
def add_arguments(p) -> None:
    # the sweep's definition: None = not given, so that --resume can refuse a changed definition
    p.add_argument("--scenario", default=None, help=f"base scenario name or YAML file (default: {DEFAULT_SCENARIO})")
    p.add_argument("--scenario-text", default=None, metavar="YAML",
                   help="YAML applied over the base scenario, typed, as simulate's (e.g. 'calibration: {offset: pixel}'); "
                        "kept in the sweep folder's base scenario")
    p.add_argument("--arm-error-mm", nargs="+", default=None, metavar="MM",
                   help="arm absolute error levels, mm (nominal vs true tool position; default 0 2 4 6 8)")
    p.add_argument("--plate-error", nargs="+", default=None, metavar="MM:DEG",
                   help="plate placement error bounds, xy mm : yaw deg (default 0:0 3:1 5:2)")
    p.add_argument("--seeds", default=None, help="seeds per configuration (default 1)")
    p.add_argument("--max-holes", default=None, help="holes per run in plan order, 0 = all (default 4)")
    p.add_argument("--population", default=None, metavar="N",
                   help="a Monte-Carlo population of N cells instead of the grid: cell k has seed --seed-start + k, "
                        "its arm error drawn uniformly in 0..--arm-error-max-mm and its plate placement uniformly "
                        "inside --plate-error-max, both from its seed")
    p.add_argument("--seed-start", default=None, metavar="S",
                   help="first seed of the population (default: the base scenario's random_seed)")
    p.add_argument("--arm-error-max-mm", default=None, metavar="MM",
                   help=f"population: upper end of the arm error draw (default {POPULATION_ARM_MAX_MM:g})")
    p.add_argument("--plate-error-max", default=None, metavar="MM:DEG",
                   help=f"population: plate placement bounds (default {POPULATION_PLATE})")
    p.add_argument("--out", "-o", "--output", dest="out", default=None, metavar="DIR",
                   help=f"The sweep folder (default {DEFAULT_OUT}); -o, --out and --output are the same flag.")
    p.add_argument("--json", action="store_true", help="print sweep.json instead of the table")
    # how it runs (never changes a result)
    p.add_argument("--workers", default=None, metavar="N",
                   help="configurations run at once, as Ray tasks (default: all cores, or the cluster's CPUs)")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="join this running Ray cluster instead of starting a local Ray (see docs/sweep.md)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue an interrupted sweep; finished configurations are never rerun")
    p.add_argument("--force", action="store_true",
                   help="start a new sweep in a folder that holds one: the old folder is moved aside")


def run(args) -> int:
    from .sweep_driver import run as run_sweep

    return run_sweep(args)


def parse_arm_levels(values) -> list[float]:
    out = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError("--arm-error-mm", str(v), "not a number") from None
        if not (math.isfinite(x) and 0 <= x <= MAX_ARM_ERROR_MM):
            raise InputError("--arm-error-mm", str(v), f"must be a number from 0 to {MAX_ARM_ERROR_MM:g} mm "
                                                       "(a 6R arm's absolute error; calibrated arms are below 1 mm)")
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
    if xy > MAX_PLATE_XY_MM or yaw > 180.0:
        raise InputError("--plate-error", str(text), f"the bounds must be at most {MAX_PLATE_XY_MM:g} mm and 180 deg")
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


def population_configs(n: int, seed_start: int, arm_max_mm: float, plate: tuple) -> list[dict]:
    """N cells, cell k with seed ``seed_start + k``; its arm error level is drawn uniformly in
    [0, arm_max_mm] from that seed alone (its own stream, so a cell is the same cell in any
    population that holds its seed), its plate placement inside ``plate`` by the scenario's
    own draw from the same seed. Rows pool the cells per ``ARM_BIN_MM`` of arm error."""
    xy, yaw = plate
    out = []
    for k in range(n):
        seed = int(seed_start) + k
        arm = round(float(np.random.default_rng([seed, 15]).uniform(0.0, arm_max_mm)), 3)
        out.append({"arm_error_mm": arm, "plate_xy_mm": float(xy), "plate_yaw_deg": float(yaw), "seed": seed,
                    "arm_bin_mm": float(min(math.floor(arm / ARM_BIN_MM) * ARM_BIN_MM, max(arm_max_mm - ARM_BIN_MM, 0.0))),
                    "name": f"cell{seed}_arm{arm:.3f}mm_plate{xy:g}mm{yaw:g}deg"})
    return out


def config_scenario(base, cfg: dict, arm_scale: float):
    s = copy.deepcopy(base)
    s.arm_errors = scaled_arm(base.arm_errors, arm_scale)
    s.plate.max_xy_error_mm = cfg["plate_xy_mm"]
    s.plate.max_yaw_error_deg = cfg["plate_yaw_deg"]
    s.random_seed = cfg["seed"]
    return s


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


# ---------------------------------------------------------------------------- one configuration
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


PANEL_TOKEN = "__sweep_panel__"
SCRATCH = "screwcell-sweep-"


def _clear_stale_scratch() -> None:
    """Remove the scratch folders of tasks whose process is gone (a cancelled task is killed
    before it can clean up); they hold nothing that was recorded."""
    import shutil
    import tempfile

    for d in Path(tempfile.gettempdir()).glob(f"{SCRATCH}*-*"):
        try:
            pid = int(d.name[len(SCRATCH):].split("-", 1)[0])
            os.kill(pid, 0)
        except ValueError:
            continue
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except PermissionError:   # someone else's live process
            continue


def config_task(base_yaml: str, panel_text: str | None, panel_ref: str, cfg: dict, final_dir: str,
                poses, arm_base, max_holes: int) -> dict:
    """One configuration on a worker, in a private temporary folder on the worker's own disk;
    returns its result and every file of its folder, which the driver writes into the sweep
    folder. No shared filesystem is assumed, and a configuration cut short leaves nothing
    half-written in the sweep folder. A panel given as a file travels as text."""
    import shutil
    import tempfile

    from pydrake.common.yaml import yaml_dump_typed

    from .scenario import load_scenario
    from .simulate import atomic_write

    _clear_stale_scratch()
    tmp = Path(tempfile.mkdtemp(prefix=f"{SCRATCH}{os.getpid()}-"))
    try:
        local_panel = panel_ref
        if panel_text is not None:
            local_panel = str(tmp / "panel.yaml")
            (tmp / "panel.yaml").write_text(panel_text)
        (tmp / "base.yaml").write_text(base_yaml.replace(PANEL_TOKEN, local_panel))
        base = load_scenario(str(tmp / "base.yaml"))
        run_dir = tmp / "run"
        res = run_config(base, cfg, run_dir, poses, arm_base, max_holes)
        # the folder's own records name the driver's panel and folder, so it reruns from there
        if panel_text is not None:
            sc = load_scenario(str(run_dir / "scenario.yaml"))
            sc.panel = panel_ref
            atomic_write(run_dir / "scenario.yaml", yaml_dump_typed(sc))
        run_json = run_dir / "run.json"
        if run_json.exists():
            meta = json.loads(run_json.read_text())
            meta["scenario"] = str(Path(final_dir) / "scenario.yaml")
            atomic_write(run_json, json.dumps(meta, indent=2))
        files = {str(f.relative_to(run_dir)): f.read_bytes() for f in sorted(run_dir.rglob("*")) if f.is_file()}
        return {"result": res, "files": files}
    except InputError as e:      # exceptions with their own constructor do not travel well: send the line
        return {"input_error": str(e)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
