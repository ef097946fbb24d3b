"""One cycle-time model for the planner and the simulated cell.

The cell controller runs at a fixed period: every action (move, photo, laser reading, slide,
tightening, computation) starts on a controller tick and ends on the first tick at which it is
done. The model therefore runs the program's per-hole action sequence on a clock with the same
rules (``Clock``): ruckig rest-to-rest move times on the arm's joint limits
(``planning.moves.move_duration``), the fixed waits of the process, the camera's frame rate,
the slide's cushioned stroke, the expected tightening angle over the spindle speed, and the
latency model's compute times, each rounded up to ticks. The expected number of precise
corrections comes from the servo's tolerance against the arm's repeatability and the
detection noise.

The process constants are defined here (``PAPER``, ``FAST``, in ``cycle_process``) and the program's steps import
them from here, so the cell and its prediction cannot drift apart. What only the cell knows
(the controller period, the slide, the spindle, the calibration steps' own action sequences)
it hands in as a ``CellTiming`` (``cell.cycle_inputs``).

Phases and kinds are the simulated timeline's (``cell.controller.Phase``): per phase a dict
kind -> seconds, kinds move, settle, photo, laser, slide, wait, tighten, compute.

The model is split by idea: ``cycle_process`` (the procedures and the offset move's geometry),
``cycle_clock`` (the cell's inputs and the clock), ``cycle_holes`` (the per-hole timelines and
the whole run), ``cycle_order`` (the order-dependent tables and the order search). This module
keeps the one import path the cell, the planner and the tests use.
"""
from .cycle_clock import CellTiming, Clock  # noqa: F401
from .cycle_holes import (HoleStops, LooseBoard, Prediction, batches, feed_trip, hole_stops, precise_and_screw,  # noqa: F401
                          precise_part, predict_holes, predict_run, screw_part)
from .cycle_order import optimise_order, order_cost, travel_costs  # noqa: F401
from .cycle_process import (BATCH_HOLES, FAST, FAST_SINGLE, PAPER, PROCESSES, Process, camera_stop,  # noqa: F401
                            camera_target_for, flip_j6, process, turn_j6, turn_sign)
