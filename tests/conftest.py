"""Shared test setup: no model downloads, headless rendering, and small helpers."""
import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
os.environ.setdefault("MPLBACKEND", "Agg")
