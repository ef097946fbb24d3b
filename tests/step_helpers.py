"""Shared by the step tests: drive a step generator that needs no answers, and a controller
program on the paper plate with the `fast` camera's geometry (no station)."""
from pathlib import Path

from pydrake.math import RigidTransform

from cell.steps.base import ControllerConfig, ProgramBase
from models.panel import load_panel

ROOT = Path(__file__).resolve().parents[1]
ROWS, COLS, FOCAL = 687, 916, 2142.857          # the `fast` camera


def drive(gen, actions: list | None = None):
    """Run a step generator whose actions need no answer (Compute only); its return value.
    ``actions``: a list that receives every action yielded, in order."""
    try:
        while True:
            a = gen.send(None)
            if actions is not None:
                actions.append(a)
    except StopIteration as e:
        return e.value


def fast_program(panel: str = "paper_plate") -> ProgramBase:
    """A controller program on ``panel`` with the `fast` camera, frame at the world origin."""
    return ProgramBase(ControllerConfig(image_rows=ROWS, image_cols=COLS, focal_x_px=FOCAL),
                       load_panel(ROOT / "models" / "panels" / f"{panel}.yaml"), RigidTransform())
