"""Shared types and model files of screwcell.

This package sits below ``cell``, ``planning``, ``perception`` and ``quality``: the panel and
its holes, the screw-size table, the arm's DH table and the generated model files. It imports
nothing from the packages above it.
"""
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
PANELS_DIR = MODELS_DIR / "panels"
SCENARIOS_DIR = MODELS_DIR / "scenarios"


def tightening_data_dir():
    """The real CS351 tightening runs shipped beside the repository (``../shared/data/...``),
    or where ``SCREWCELL_TIGHTENING_DATA`` points; None when absent."""
    import os

    candidates = [os.environ.get("SCREWCELL_TIGHTENING_DATA"),
                  MODELS_DIR.parent.parent / "shared" / "data" / "tightening" / "hicss-s01-dev",
                  Path("/work/shared/data/tightening/hicss-s01-dev")]
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    return None
