"""Shared types and model files of screwcell.

This package sits below ``cell``, ``planning``, ``perception`` and ``quality``: the panel and
its holes, the screw-size table, the arm's DH table and the generated model files. It imports
nothing from the packages above it.
"""
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
PANELS_DIR = MODELS_DIR / "panels"
SCENARIOS_DIR = MODELS_DIR / "scenarios"
