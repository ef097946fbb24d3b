"""``screwcell simulate`` (and ``sweep``): the main job's command line.

Run folders are records: a folder that already holds a run is never overwritten. ``--resume``
continues it; ``--force`` moves it aside to ``DIR.1``, ``DIR.2``, ... (never deletes it) and
starts afresh.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from models.errors import InputError

RUN_FILES = ("run.json", "log.jsonl", "report.json")


def register(subparsers):
    p = subparsers.add_parser("simulate", help="Simulate a whole panel in the cell (the main job).",
                              description="Simulate a whole panel in the cell: framing, calibration, photos, "
                                          "servoing, screwing and judgement, with a durable log per hole.")
    p.add_argument("--scenario", default=None,
                   help="The scenario: a name in models/scenarios/scenarios.yaml, a YAML file, or FILE:NAME "
                        "(default: default).")
    p.add_argument("--scenario-text", metavar="YAML",
                   help="YAML applied over the scenario, typed (e.g. 'laser: {noise_sigma_mm: 0.05}').")
    p.add_argument("--out", "-o", "--output", dest="out", metavar="DIR",
                   help="The run folder (log.jsonl, report.json, curves/, plots/, playback.html); "
                        "it must not hold a run already (see --resume and --force).")
    p.add_argument("--resume", metavar="DIR", help="Continue an interrupted run from its log; finished holes are never redone.")
    p.add_argument("--force", action="store_true",
                   help="If the --out folder holds a run, move it aside to DIR.1, DIR.2, ... and start afresh.")
    p.add_argument("--max-holes", type=int, default=None, help="Stop after this many holes, in plan order.")
    p.add_argument("--no-playback", action="store_true", help="Skip the Meshcat recording (playback.html).")
    p.add_argument("--no-plots", action="store_true", help="Skip the PNG plots in plots/.")
    p.add_argument("--quiet", action="store_true", help="Show no progress bar.")
    p.add_argument("--json", action="store_true",
                   help="Print the report as JSON on stdout; progress and the summary go to stderr.")
    p.add_argument("--meshcat", action="store_true",
                   help="Show the run live in Meshcat; its address is printed on stderr (loopback only).")
    p.add_argument("--meshcat-port", type=int, default=None, metavar="PORT",
                   help="The port for --meshcat (default: the first free one from 7000).")
    p.set_defaults(func=_simulate)
    register_sweep(subparsers)


def holds_run(d: Path) -> bool:
    return d.is_dir() and any((d / f).exists() for f in RUN_FILES)


def move_aside(d: Path) -> Path:
    """Rename a run folder to the first free DIR.N; nothing is deleted."""
    n = 1
    while True:
        target = d.with_name(f"{d.name}.{n}")
        if not target.exists():
            try:
                os.rename(d, target)
            except OSError as e:
                raise InputError(str(d), "--force", f"cannot move the old run aside to {target}: {e.strerror}") from None
            return target
        n += 1


def logged_hole_ids(log: Path) -> set:
    """Hole ids in a run log; an unreadable last line (a kill mid-write) is not counted."""
    ids = set()
    if not log.exists():
        return ids
    for raw in log.read_bytes().split(b"\n"):
        try:
            rec = json.loads(raw) if raw.strip() else None
        except ValueError:
            continue
        if isinstance(rec, dict) and rec.get("type") == "hole":
            ids.add(rec.get("hole_id"))
    return ids


def remaining_holes(out: Path):
    """(holes still to do, holes the run plans) of a run folder, from its kept scenario and panel
    and its log, or None when the folder is not in a form this check knows (the run then decides)."""
    from models.panel import load_panel

    from .scenario import panel_path
    from .simulate import _load_run_folder

    if not (out / "run.json").exists():
        raise InputError(str(out), "run.json", "not a screwcell run folder (nothing to resume)")
    try:
        sc, _spec, limit = _load_run_folder(out)
        if not (limit is None or (isinstance(limit, int) and limit >= 0)):
            raise TypeError
        ids = load_panel(panel_path(sc)).hole_ids
    except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError, InputError):
        return None
    chosen = [h for h in ids if not sc.holes or h in set(sc.holes)]
    limit = limit or sc.max_holes or len(chosen)
    n_plan = min(len(chosen), int(limit))
    done = logged_hole_ids(out / "log.jsonl") & set(chosen)
    return max(n_plan - len(done), 0), n_plan


def _simulate(args) -> int:
    if args.resume and args.out and Path(args.out) != Path(args.resume):
        raise InputError(None, "--out", "give either --out DIR (a new run) or --resume DIR, not both")
    if args.resume and args.force:
        raise InputError(None, "--force", "--force starts afresh; it cannot be combined with --resume")
    if args.max_holes is not None and args.max_holes < 1:
        raise InputError(None, "--max-holes", f"must be >= 1, got {args.max_holes}")
    if args.resume:
        for flag, value in (("--scenario", args.scenario), ("--scenario-text", getattr(args, "scenario_text", None)),
                            ("--max-holes", args.max_holes)):
            if value is not None:
                raise InputError(None, flag, "--resume continues the run with the scenario and hole limit kept in its "
                                             f"folder; drop {flag}")
    spec = args.scenario or "default"
    if not args.resume:
        # the scenario and its panel first: a refused input must leave the records as they are
        from models.panel import load_panel

        from .scenario import load_scenario, panel_path

        spec = load_scenario(spec, text=getattr(args, "scenario_text", None))
        # what the report and run.json call it: the name given, as before
        spec.label = f"{args.scenario or 'default'}" + (" + --scenario-text" if getattr(args, "scenario_text", None) else "")
        panel = load_panel(panel_path(spec))
        if not panel.holes:
            raise InputError(str(panel_path(spec)), "holes", "the panel has no holes to screw")
    if args.resume:
        out = Path(args.resume)
        state = remaining_holes(out)
        todo, n_plan = state or (None, None)
        if todo == 0 and (out / "report.json").exists():
            print(f"screwcell: {out}: nothing to do: all {n_plan} holes of the run are in its log "
                  f"(report: {out / 'report.json'})", file=sys.stderr)
            if args.json:
                sys.stdout.write((out / "report.json").read_text(encoding="utf-8", errors="replace"))
            return 0
    elif args.out:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise InputError(str(out), "--out", "exists and is not a folder")
        if holds_run(out):
            if not args.force:
                raise InputError(str(out), "--out", "already holds a run: continue it with --resume "
                                                    f"{out}, or start afresh with --force (moves it aside to {out}.N)")
            moved = move_aside(out)
            print(f"screwcell: the old run in {out} was moved aside to {moved}", file=sys.stderr)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(str(out), "--out", f"cannot create the run folder: {e.strerror}") from None
    else:
        raise InputError(None, "--out", "give a run folder with --out DIR (or --resume DIR)")
    args.resume_hint = f"screwcell simulate --resume {out}" + (" --no-playback" if args.no_playback else "") \
        + (" --no-plots" if args.no_plots else "")
    from .simulate import run_simulation


    kw = dict(resume=bool(args.resume), progress=not args.quiet, playback=not args.no_playback,
              plots=not args.no_plots, max_holes=args.max_holes,
              meshcat=args.meshcat, meshcat_port=args.meshcat_port)
    if args.json:
        import contextlib

        with contextlib.redirect_stdout(sys.stderr):
            report = run_simulation(spec, str(out), **kw)
        print(json.dumps(report, indent=1, default=_json_default))
    else:
        report = run_simulation(spec, str(out), **kw)
    return 0 if not report["summary"].get("error") else 1


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def register_sweep(subparsers):
    try:
        from . import sweep
    except ImportError as e:   # the sweep module has not landed in this checkout
        if "sweep" not in str(e):
            raise
        return

    p = subparsers.add_parser("sweep", help="Success rate, iterations and errors over arm and plate placement errors.")
    sweep.add_arguments(p)
    p.set_defaults(func=sweep.run)
