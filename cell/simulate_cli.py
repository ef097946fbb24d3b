"""``screwcell simulate`` (and ``sweep``): the main job's command line."""
from __future__ import annotations

from models.errors import InputError


def register(subparsers):
    p = subparsers.add_parser("simulate", help="simulate a whole panel in the cell (the main job)")
    p.add_argument("--scenario", default="default", help="scenario name (models/scenarios/scenarios.yaml) or YAML file")
    p.add_argument("--out", help="run folder (log.jsonl, report.json, curves/, plots/, playback.html)")
    p.add_argument("--resume", metavar="DIR", help="continue an interrupted run from its log")
    p.add_argument("--max-holes", type=int, default=None, help="stop after this many holes (plan order)")
    p.add_argument("--no-playback", action="store_true", help="skip the Meshcat recording")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat (its address is printed on stderr; loopback only)")
    p.add_argument("--meshcat-port", type=int, default=None, metavar="PORT", help="port for --meshcat (default: the first free one from 7000)")
    p.set_defaults(func=_simulate)
    register_sweep(subparsers)


def _simulate(args) -> int:
    from .simulate import run_simulation

    if args.resume:
        out = args.resume
    elif args.out:
        out = args.out
    else:
        raise InputError(None, "--out", "give a run folder with --out DIR (or --resume DIR)")
    report = run_simulation(args.scenario, out, resume=bool(args.resume), progress=not args.quiet,
                            playback=not args.no_playback, plots=not args.no_plots, max_holes=args.max_holes,
                            meshcat=args.meshcat, meshcat_port=args.meshcat_port)
    return 0 if not report["summary"].get("error") else 1


def register_sweep(subparsers):
    try:
        from . import sweep
    except ImportError as e:   # the sweep module has not landed in this checkout
        if "sweep" not in str(e):
            raise
        return

    p = subparsers.add_parser("sweep", help="success rate, iterations and errors over arm and plate placement errors")
    sweep.add_arguments(p)
    p.set_defaults(func=sweep.run)
