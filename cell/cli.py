"""screwcell: simulate, plan and judge the robotic assembly of small screws on flat panels.

Each package registers its own verbs. Bad input becomes one line on stderr
(``screwcell: error: FILE: FIELD: what is wrong``) and exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from models.errors import InputError

# Packages that contribute verbs, each with a ``register(subparsers)`` function.
_VERB_MODULES = ("models.cli", "perception.cli", "cell.plan_cli", "quality.cli", "cell.simulate_cli", "cell.model_cli")


def version() -> str:
    """The installed package's version, or the checkout's pyproject.toml when run from source."""
    try:
        from importlib.metadata import PackageNotFoundError, version as _v

        return _v("screwcell")
    except PackageNotFoundError:
        import re
        from pathlib import Path

        py = Path(__file__).resolve().parent.parent / "pyproject.toml"
        m = re.search(r'^version\s*=\s*"([^"]+)"', py.read_text(), re.M) if py.is_file() else None
        return m.group(1) if m else "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="screwcell", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"screwcell {version()}",
                        help="Print the version and exit.")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True
    for name in _VERB_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as e:  # a package that has not landed its verbs yet
            if e.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()          # a closed pipe shows here, not as an error at exit
        return rc
    except InputError as e:
        print(f"screwcell: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:      # whoever read stdout went away (``| head``): stop quietly, as Unix tools do
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no second error at exit's flush
        except (OSError, ValueError):
            pass
        return 141
    except KeyboardInterrupt:
        hint = getattr(args, "resume_hint", None)
        print("screwcell: interrupted" + (f"; continue with: {hint}" if hint else ""), file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
