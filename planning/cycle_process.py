"""The screw procedures the cycle-time model and the cell's program share (``process:``), and
the stop geometry of the offset move (a J6 half turn: camera and driver opposite about J6)."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from models.arm import UR5E_LIMITS
from models.end_effector import WORKING_DISTANCE, tool_frame_offsets


# ---------------------------------------------------------------------------- the processes
@dataclass(frozen=True)
class Process:
    """The fixed waits and overlaps of one screw procedure (what ``process:`` selects).

    ``servo_settle_s`` None: the scenario's ``servo.settle_s``. ``in_position_rad`` 0: the
    controller's default window; a move ends when the encoders are inside it and still.
    ``slide_lead_m``: with ``slide_overlap`` the slide starts extending during the offset move
    so that this much stroke is left when the move ends (the bit never reaches the plate while
    the tool turns). ``retract_clear_m``: the next move starts once the bit has risen this far
    (None: the slide retracts fully first).

    ``batch_holes`` > 1: that many holes are positioned (sub-area photo, approximate and precise
    servo, each with its own camera stop kept) before one J6 half turn puts the driver over the
    last of them; the driver then visits the others in reverse order with the same J6 turn
    (``turn_j6``), so one half turn serves the batch. The driver over a hole is at the joint
    angles the half turn from its verified camera stop would give (joints 1-5 of that stop, J6
    half a turn on), so its accuracy is the paper's: the arm's repeatability at one joint
    configuration, not its absolute accuracy along a path. Blow feeding only (a presenter
    pick would need the driver between holes: one hole per half turn)."""
    name: str
    servo_settle_s: float | None
    photo_settle_s: float
    offset_settle_s: float
    seat_wait_s: float
    press_settle_s: float
    in_position_rad: float = 0.0
    slide_overlap: bool = False
    slide_lead_m: float = 0.0
    retract_clear_m: float | None = None
    offset_still: bool = True          # the offset move waits for the arm to be still (else in position)
    photo_still: bool = True           # the sub-area photo waits for the arm to be still
    photos_on_holes: bool = False      # plan: each photo centred on one of its holes (no travel to the first)
    skip_verify: bool = False          # skip the verifying photo when the measured residuals allow
    batch_holes: int = 1               # holes positioned per J6 half turn (see above)


PAPER = Process("paper", servo_settle_s=None, photo_settle_s=0.1, offset_settle_s=0.1, seat_wait_s=0.1,
                press_settle_s=0.1)
# settling from the encoders (in position and still) instead of fixed waits; the sub-area
# photo only needs the arm in position (its holes are looked for within millimetres). The
# offset move waits for the arm to be still: ending it at "in position" (0.2 mrad) let the
# thread start 0.04-0.06 mm off (fast, 3 holes). The bit clears a seated screw head after 4 mm. The verifying
# photo after a correction is skipped once the residuals the run has measured after its own
# corrections say the error is within what the servo accepts (``ProgramBase.skip_verification``)
FAST = Process("fast", servo_settle_s=0.0, photo_settle_s=0.0, offset_settle_s=0.0, seat_wait_s=0.0,
               press_settle_s=0.1, in_position_rad=0.0, slide_overlap=True, slide_lead_m=0.002,
               retract_clear_m=0.004, offset_still=True, photo_still=False, photos_on_holes=True, skip_verify=True)
# one hole per half turn: the fast process as first measured (3.48 s a screw on default), kept
# for comparison
FAST_SINGLE = replace(FAST, name="fast_single")
# The batch: the half turn (1.4 s) is the largest single cost of a hole; a driver leg between
# two holes of a batch costs the slide's full retract and extension (~0.7 s, the slide retracts
# fully so a blow-fed screw reaches the nosepiece). BATCH_HOLES = 6 was chosen on the model's
# prediction of `default` (docs/cycle-time.md): 1 hole 3.41 s, 6 holes ~2.7 s a screw, more gain
# little while the time between a hole's photo and its screw grows (~1 s a hole)
BATCH_HOLES = 6
FAST = replace(FAST, batch_holes=BATCH_HOLES)
PROCESSES = {"paper": PAPER, "fast": FAST, "fast_single": FAST_SINGLE}


def process(name: str) -> Process:
    return PROCESSES[name]


# ---------------------------------------------------------------------------- geometry
def flip_j6(q) -> np.ndarray:
    """The offset move: joint 6 half a turn, in the direction that keeps it nearer zero."""
    q = np.array(q, float)
    up, down = q[5] + math.pi, q[5] - math.pi
    q[5] = up if (abs(up) < abs(down) and up <= UR5E_LIMITS.upper[5]) or down < UR5E_LIMITS.lower[5] else down
    return q


def turn_j6(q, sign) -> np.ndarray:
    """Joint 6 half a turn in the given direction (+1, -1): a batch's driver stops all turn the
    way its one half turn went, so the driver legs between them never unwind J6."""
    q = np.array(q, float)
    q[5] += math.copysign(math.pi, sign)
    return q


def turn_sign(q_from, q_to) -> float:
    """The direction J6 turned from ``q_from`` to ``q_to`` (+1, -1)."""
    return 1.0 if float(q_to[5]) - float(q_from[5]) >= 0.0 else -1.0


def camera_target_for(frame, p_F_mm, height_m):
    """The camera stop (point in {F} mm, height m) that puts another tool frame with the
    camera's orientation over p at height (camera and that frame are rigid on the tool)."""
    off = tool_frame_offsets()
    d = off["camera_optical"][:3, 3] - off[frame][:3, 3]
    return tuple(np.asarray(p_F_mm, float) + np.array([d[0], -d[1]]) * 1e3), height_m - d[2]


def camera_stop(solver, p_F_mm, orient, q_seed=None):
    """Camera over p in orientation ``orient`` (+1 calibrated, -1 half a turn of J6 away), as
    the program solves it (``ProgramBase.camera_q``)."""
    if orient > 0:
        return np.asarray(solver.solve("camera_optical", tuple(p_F_mm), WORKING_DISTANCE, q_seed).q, float)
    seed = None if q_seed is None else flip_j6(q_seed)
    q = solver.solve("camera_optical", *camera_target_for("driver_axis", p_F_mm, 0.0), seed).q
    return flip_j6(q)
