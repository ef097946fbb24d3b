"""The ``screwcell`` command line. Each package registers its own verbs; bad input becomes one
line on stderr and exit status 2, never a traceback."""
from __future__ import annotations

import argparse
import importlib
import sys

from models.errors import InputError

# Packages that contribute verbs, each with a ``cli.register(subparsers)`` function.
_VERB_MODULES = ("perception.cli", "planning.cli", "quality.cli", "cell.simulate_cli", "cell.model_cli")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="screwcell", description=__doc__.splitlines()[0])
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
        return int(args.func(args) or 0)
    except InputError as e:
        print(f"screwcell: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("screwcell: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
