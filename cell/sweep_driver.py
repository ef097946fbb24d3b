"""The sweep folder and the loop that fills it: configurations go to the engine
(``cell.sweep_ray``), at most ``--workers`` at a time, and each one that comes back is stored
whole (its folder), then recorded (``results.jsonl``, appended and fsynced), then summarised
(``sweep.json``, rewritten atomically, configurations in plan order whatever finished first).

* ``--resume DIR`` takes the settings and the base scenario from the folder and runs only the
  configurations that have no line in ``results.jsonl``: a finished one is never rerun.
* A new sweep never writes over an old one: without ``--force`` it refuses, with it the old
  folder is moved aside.
* Ctrl-C cancels the running tasks (``ray.cancel(force=True)``), stops the embedded Ray and
  prints the command that resumes. What was recorded stays recorded.
* A task lost to the engine (a worker killed, out of memory) is not a result: it is reported
  and left for ``--resume``; a run that crashes inside the simulation is a result.
"""
from __future__ import annotations

import copy
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

from models.errors import InputError

from .sweep import (BASE_SCENARIO, DEFAULT_ARM_ERRORS_MM, DEFAULT_OUT, DEFAULT_PLATE_ERRORS, DEFAULT_SCENARIO, PANEL_TOKEN,
                    POPULATION_ARM_MAX_MM, POPULATION_PLATE, RESULTS, SWEEP_JSON, SWEEP_PNG, SWEEP_RUN, _int_arg,
                    base_arm_errors, parse_arm_levels, parse_plate_level, population_configs, sweep_configs,
                    working_poses)
from .sweep_report import _public, aggregate, format_table, write_plot



def _settings(args) -> dict:
    """The sweep's definition, from the flags (new sweep) or from DIR/sweep_run.json (--resume)."""
    pop_flags = (("--population", getattr(args, "population", None)), ("--seed-start", getattr(args, "seed_start", None)),
                 ("--arm-error-max-mm", getattr(args, "arm_error_max_mm", None)),
                 ("--plate-error-max", getattr(args, "plate_error_max", None)))
    given = [f for f, v in (("--scenario", args.scenario), ("--scenario-text", getattr(args, "scenario_text", None)),
                            ("--arm-error-mm", args.arm_error_mm),
                            ("--plate-error", args.plate_error), ("--seeds", args.seeds),
                            ("--max-holes", args.max_holes), ("--out", args.out)) + pop_flags if v is not None]
    if args.resume:
        if given:
            raise InputError("--resume", args.resume, f"takes the sweep's settings from its folder; drop {', '.join(given)}")
        out = Path(args.resume)
        try:
            meta = json.loads((out / SWEEP_RUN).read_text())
            st = {"out": out, "resume": True, "scenario": meta["scenario"], "arm_levels": meta["arm_error_mm"],
                  "plate_levels": [(p["xy_mm"], p["yaw_deg"]) for p in meta["plate_error"]],
                  "n_seeds": meta["seeds"], "max_holes": meta["max_holes"], "meta": meta}
            if meta.get("population"):
                pop = meta["population"]
                st["population"] = {"cells": int(pop["cells"]), "seed_start": int(pop["seed_start"]),
                                    "arm_error_max_mm": float(pop["arm_error_max_mm"]),
                                    "plate": (float(pop["plate_xy_mm"]), float(pop["plate_yaw_deg"]))}
            return st
        except FileNotFoundError:
            raise InputError(str(out / SWEEP_RUN), None, "not a resumable sweep folder") from None
        except (ValueError, KeyError, TypeError) as e:
            raise InputError(str(out / SWEEP_RUN), None, f"unreadable sweep settings ({e})") from None
    if getattr(args, "population", None) is not None:
        clash = [f for f, v in (("--arm-error-mm", args.arm_error_mm), ("--plate-error", args.plate_error),
                                ("--seeds", args.seeds)) if v is not None]
        if clash:
            raise InputError(clash[0], None, "a --population draws each cell's errors; give --arm-error-max-mm "
                                             "and --plate-error-max instead")
        n = _int_arg("--population", args.population, 1)
        arm_max = parse_arm_levels([args.arm_error_max_mm if args.arm_error_max_mm is not None else str(POPULATION_ARM_MAX_MM)])[0]
        plate = parse_plate_level(args.plate_error_max or POPULATION_PLATE)
        seed_start = _int_arg("--seed-start", args.seed_start, 0) if args.seed_start is not None else None
        return {"out": Path(args.out or DEFAULT_OUT), "resume": False, "scenario": args.scenario or DEFAULT_SCENARIO,
                "scenario_text": getattr(args, "scenario_text", None), "arm_levels": [], "plate_levels": [plate], "n_seeds": 1,
                "max_holes": _int_arg("--max-holes", args.max_holes if args.max_holes is not None else "4", 0),
                "population": {"cells": n, "seed_start": seed_start, "arm_error_max_mm": arm_max, "plate": plate}}
    for f, v in pop_flags[1:]:
        if v is not None:
            raise InputError(f, str(v), "only with --population N")
    plate_levels = [parse_plate_level(x) for x in (args.plate_error or DEFAULT_PLATE_ERRORS)]
    if len(set(plate_levels)) != len(plate_levels):
        raise InputError("--plate-error", None, "levels repeat")
    return {"out": Path(args.out or DEFAULT_OUT), "resume": False, "scenario": args.scenario or DEFAULT_SCENARIO,
            "scenario_text": getattr(args, "scenario_text", None), "arm_levels": parse_arm_levels(args.arm_error_mm or [str(x) for x in DEFAULT_ARM_ERRORS_MM]),
            "plate_levels": plate_levels, "n_seeds": _int_arg("--seeds", args.seeds or "1", 1),
            "max_holes": _int_arg("--max-holes", args.max_holes if args.max_holes is not None else "4", 0)}


def _prepare_folder(st: dict, force: bool) -> None:
    out = st["out"]
    if st["resume"]:
        return
    held = [n for n in (SWEEP_RUN, RESULTS, SWEEP_JSON) if (out / n).exists()]
    if held and not force:
        raise InputError(str(out), "--out", f"holds a sweep already ({held[0]}): continue it with "
                                           f"--resume {out}, or give --force to move it aside")
    if held:
        aside = out.with_name(f"{out.name}.replaced-{time.strftime('%Y%m%dT%H%M%S')}")
        out.rename(aside)
        print(f"sweep: --force: moved the previous sweep to {aside}", file=sys.stderr)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(str(out), "--out", f"cannot create the sweep folder: {e.strerror}") from None


def _store_folder(out: Path, name: str, files: dict) -> None:
    """Write a finished configuration's folder beside the others, whole or not at all; a folder
    already there (a run cut before its result was recorded) is moved aside, never deleted."""
    import shutil

    part = out / f".{name}.partial"
    if part.exists():
        shutil.rmtree(part)
    for rel, data in files.items():
        f = part / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        with open(f, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    final = out / name
    if final.exists():
        aside = out / "superseded" / f"{name}.{time.strftime('%Y%m%dT%H%M%S')}"
        aside.parent.mkdir(exist_ok=True)
        final.rename(aside)
    part.rename(final)
    fd = os.open(out, os.O_RDONLY)
    try:
        os.fsync(fd)          # the rename itself, before the journal says done
    finally:
        os.close(fd)


def _write_summary(out, meta, configs, done, engine, complete):
    from .simulate import atomic_write

    results = [done[c["name"]] for c in configs if c["name"] in done]   # plan order, whatever finished first
    atomic_write(out / SWEEP_JSON, json.dumps(meta | {"engine": engine, "complete": complete,
                                                      "configs": _public(results)} | aggregate(results), indent=2))
    return results


def _line(k, total, res, el, eta, running):
    sr = res["success_rate"]
    ci = res.get("success_ci95")
    flag = f"  !!! {res['wrong_hole']} WRONG HOLE(S): {res['wrong_hole_ids']}" if res["wrong_hole"] else ""
    return (f"sweep: [{k}/{total}] {res['name']}: arm {res['arm_error_measured_mm']:.2f} mm, "
            f"{res['ok']}/{res['planned']} ok ({100 * (sr or 0):.0f}%"
            + (f", 95% CI {100 * ci[0]:.0f}-{100 * ci[1]:.0f}%" if ci else "") + ")"
            + (f", stopped: {res['error']}" if res.get("error") else "")
            + f"  {el:.0f}s elapsed, ETA {eta}, {running} running{flag}")


def _terminate_as_interrupt():
    """SIGTERM (a batch scheduler, ``kill``, a container stop) ends a sweep as Ctrl-C does: the
    running tasks are cancelled and every finished configuration stays recorded. Returns the
    handler to restore (None when not on the main thread, where no handler can be set)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def _raise(signum, frame):
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, _raise)


def run(args) -> int:
    from pydrake.common.yaml import yaml_dump_typed

    from .scenario import load_scenario
    from .simulate import RunLog, atomic_write, read_log
    from .sweep_ray import Engine, check_reachable, parse_address, worker_versions

    st = _settings(args)
    workers = _int_arg("--workers", args.workers, 1) if args.workers is not None else None
    if parse_address(args.address):
        check_reachable(args.address)     # before anything is written
    out = st["out"]
    base = load_scenario(str(out / BASE_SCENARIO)) if st["resume"] else load_scenario(st["scenario"], text=st.get("scenario_text"))
    pop = st.get("population")
    if pop:
        if pop["seed_start"] is None:
            pop["seed_start"] = int(base.random_seed)
        configs = population_configs(pop["cells"], pop["seed_start"], pop["arm_error_max_mm"], pop["plate"])
    else:
        configs = sweep_configs(st["arm_levels"], st["plate_levels"], st["n_seeds"], base.random_seed)
    _prepare_folder(st, args.force)
    poses = working_poses(base)
    arm_base = base_arm_errors(base)
    if st["resume"]:
        meta = st["meta"]
    else:
        meta = {"scenario": str(st["scenario"]), "scenario_text": st.get("scenario_text"), "arm_error_mm": st["arm_levels"],
                "plate_error": [{"xy_mm": a, "yaw_deg": b} for a, b in st["plate_levels"]], "seeds": st["n_seeds"],
                "max_holes": st["max_holes"],
                "arm_error_definition": "mean |nominal - true| position of camera centre and bit tip over "
                                        f"{len(poses)} camera/driver stops above the plate, same joint angles",
                "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "configs": [c["name"] for c in configs]}
        if pop:
            meta["population"] = {"cells": pop["cells"], "seed_start": pop["seed_start"],
                                  "arm_error_max_mm": pop["arm_error_max_mm"], "plate_xy_mm": pop["plate"][0],
                                  "plate_yaw_deg": pop["plate"][1],
                                  "draw": "arm error uniform in [0, arm_error_max_mm] from numpy default_rng([seed, 15]); "
                                          "plate placement uniform inside the bounds by the scenario's own draw"}
        atomic_write(out / BASE_SCENARIO, yaml_dump_typed(base))
        atomic_write(out / SWEEP_RUN, json.dumps(meta, indent=2))
    meta = {k: v for k, v in meta.items() if k != "configs"}
    if [c["name"] for c in configs] != st.get("meta", {}).get("configs", [c["name"] for c in configs]):
        raise InputError(str(out / SWEEP_RUN), "configs", "the configurations no longer match the saved settings")
    done = {r["name"]: {k: v for k, v in r.items() if k != "type"}
            for r in read_log(out / RESULTS, warn=lambda m: print(m, file=sys.stderr)) if r.get("type") == "config"}
    todo = [c for c in configs if c["name"] not in done]
    # what travels to the workers: the base scenario as YAML, a panel file as text
    from .scenario import PANELS_DIR

    panel_ref = str(base.panel)
    shipped = Path(panel_ref).is_file() and not (PANELS_DIR / f"{panel_ref}.yaml").is_file()
    panel_text = Path(panel_ref).read_text() if shipped else None
    b = copy.deepcopy(base)
    b.panel = PANEL_TOKEN if shipped else panel_ref
    base_yaml = yaml_dump_typed(b)

    err = sys.stderr
    resume_cmd = f"screwcell sweep --resume {out}" + (f" --address {args.address}" if args.address else "") \
        + (f" --workers {workers}" if workers else "")
    shape = (f"population of {pop['cells']} cells, seeds {pop['seed_start']}-{pop['seed_start'] + pop['cells'] - 1}, "
             f"arm 0-{pop['arm_error_max_mm']:g} mm, plate +-{pop['plate'][0]:g} mm / +-{pop['plate'][1]:g} deg") if pop else \
        f"{len(st['arm_levels'])} arm x {len(st['plate_levels'])} plate x {st['n_seeds']} seeds"
    print(f"sweep: {len(configs)} configs ({shape}) of scenario {st['scenario']!r}, {st['max_holes'] or 'all'} holes each, into {out}"
          + (f"; {len(done)} already done, {len(todo)} to run" if done else ""), file=err)
    engine = Engine(workers, args.address) if todo else None
    rec = engine.record() if engine else _previous_engine(out)
    if engine:
        print(f"sweep: engine: {engine.describe()}", file=err)
    mine = worker_versions()
    journal = RunLog(out / RESULTS)
    pending, failed = {}, []
    t0, last_note, n_new = time.perf_counter(), time.perf_counter(), 0
    queue = list(todo)
    previous_term = _terminate_as_interrupt()
    try:
        while queue or pending:
            while queue and len(pending) < engine.workers:
                c = queue.pop(0)
                pending[engine.submit(base_yaml, panel_text, panel_ref, c, str(out / c["name"]), poses, arm_base,
                                      st["max_holes"])] = c
            ready = engine.wait(pending, timeout=1.0)
            now = time.perf_counter()
            if not ready and now - last_note > 60:
                print(f"sweep: {len(done)}/{len(configs)} done, {len(pending)} running, {now - t0:.0f}s elapsed", file=err)
                last_note = now
            for ref in ready:
                c = pending.pop(ref)
                got = engine.get(ref)
                if "input_error" in got:
                    raise InputError(None, None, got["input_error"])
                if "engine_error" in got:
                    failed.append(c["name"])
                    print(f"sweep: {c['name']}: engine failure, not recorded ({got['engine_error']})", file=err)
                    continue
                w = got.get("worker", {})
                bad = [k for k in mine if w.get(k) != mine[k]]
                if bad:
                    raise InputError("--address", args.address, f"worker {w.get('node')} has {bad[0]} {w.get(bad[0])} "
                                     f"but the driver {mine[bad[0]]}: results would not be reproducible")
                _store_folder(out, c["name"], got["files"])
                res = got["result"] | {"worker": {k: w.get(k) for k in ("node", "pid")}}
                journal.append({"type": "config", **res})      # durable before it counts as done
                done[c["name"]] = res
                n_new += 1
                last_note = now
                _write_summary(out, meta, configs, done, rec, len(done) == len(configs))
                el = now - t0
                left = len(queue) + len(pending)
                print(_line(len(done), len(configs), res, el, f"{el / n_new * left:.0f}s", len(pending)), file=err)
    except KeyboardInterrupt:
        if engine:
            engine.cancel(list(pending))
            engine.shutdown()
        journal.close()
        print(f"sweep: interrupted: {len(done)}/{len(configs)} configs recorded in {out / RESULTS}, "
              f"{len(pending)} running cancelled; resume with: {resume_cmd}", file=err)
        return 130
    except BaseException:
        if engine:
            engine.cancel(list(pending))
            engine.shutdown()
        raise
    finally:
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)
    journal.close()
    if engine:
        engine.shutdown()
    results = _write_summary(out, meta, configs, done, rec, len(done) == len(configs))
    agg = aggregate(results)
    if pop:
        write_plot(agg | {"_cells": results}, out / SWEEP_PNG, f"screwcell sweep: {st['scenario']}, population of {pop['cells']} cells "
                                         f"(seeds {pop['seed_start']}+), {st['max_holes'] or 'all'} holes each")
    else:
        write_plot(agg, out / SWEEP_PNG, f"screwcell sweep: {st['scenario']}, {st['max_holes'] or 'all'} holes x "
                                         f"{st['n_seeds']} seed(s) per point")
    if args.json:
        print((out / SWEEP_JSON).read_text())
    else:
        print(format_table(agg))
        print(f"sweep: wrote {out / SWEEP_JSON} and {out / SWEEP_PNG}")
    if failed:
        print(f"sweep: ERROR: {len(failed)} config(s) lost to engine failures ({', '.join(failed)}); "
              f"rerun them with: {resume_cmd}", file=err)
    wrong = agg["totals"]["wrong_hole"]
    if wrong:
        print(f"sweep: ERROR: {wrong} screw(s) went into a WRONG HOLE -- the Figure-1 failure "
              f"(configs: {', '.join(r['name'] for r in results if r['wrong_hole'])})", file=err)
    return 1 if (wrong or failed) else 0



def _previous_engine(out: Path) -> dict:
    """Nothing left to run: keep the engine record of the session that finished the sweep."""
    try:
        return json.loads((out / SWEEP_JSON).read_text())["engine"]
    except (OSError, ValueError, KeyError):
        return {"name": "ray", "version": None, "workers": 0}
