"""``screwcell model export``: the cell as URDF/SDFormat files and a model-directives file."""
from __future__ import annotations

import sys
from pathlib import Path

from models.errors import InputError


def register(subparsers):
    p = subparsers.add_parser("model", help="the cell's model files (URDF/SDFormat + model directives)")
    sub = p.add_subparsers(dest="model_verb", metavar="ACTION")
    sub.required = True
    e = sub.add_parser("export", help="write DIR/cell.dmd.yaml, its URDF/SDFormat files and a package.xml")
    e.add_argument("--out", "-o", "--output", dest="out", required=True, metavar="DIR",
                   help="The folder to write (a Drake package, screwcell_cell); -o, --out and --output are the same flag.")
    e.add_argument("--scenario", default="default", help="scenario name or YAML file (default: default)")
    e.add_argument("--scenario-text", default=None, metavar="YAML", help="YAML applied over the scenario, typed")
    e.add_argument("--true", action="store_true", help="the scenario's sampled true cell instead of the nominal one")
    e.add_argument("--force", action="store_true", help="overwrite an earlier export in DIR")
    e.set_defaults(func=_export)


def _export(args) -> int:
    from .model_export import DIRECTIVES, MODEL_FILES, export_cell
    from .scenario import load_scenario

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(str(out), "--out", "exists and is not a folder")
    ours = {DIRECTIVES, "package.xml", "meshes", *MODEL_FILES}
    present = {p.name for p in out.iterdir()} if out.is_dir() else set()
    if present & ours and not args.force:
        raise InputError(str(out), "--out", "holds an earlier export: give --force to overwrite it")
    if present - ours:
        raise InputError(str(out), "--out", f"holds other files ({sorted(present - ours)[0]}, ...): export into an empty folder")
    scenario = load_scenario(args.scenario, text=args.scenario_text)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(str(out), "--out", f"cannot create the folder: {e.strerror}") from None
    path = export_cell(scenario, out, true=args.true)
    print(f"wrote {path} ({'true' if args.true else 'nominal'} cell) and {', '.join(MODEL_FILES)}; view it with\n"
          f"  ROS_PACKAGE_PATH={out} python -m pydrake.visualization.model_visualizer {path}", file=sys.stderr)
    print(path)
    return 0
