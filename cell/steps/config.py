"""What the controller is told and what it learns: its config (never the world's truth) and
its knowledge of the cell (all from its own sensors). Plain data, so that the program's steps,
the cell's builder and the cycle-time prediction share one definition."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from models.end_effector import WORKING_DISTANCE

from ..latency import Latency


@dataclass
class FeederConfig:
    size: str
    position_mm: tuple


@dataclass
class ControllerConfig:
    """Everything the controller is told (never the world's truth): the camera's nominal
    intrinsics, the laser's datasheet noise, servo tolerances, feeding, calibration modes, which
    holes to screw, and how long its computations take."""
    image_rows: int
    image_cols: int
    focal_x_px: float
    laser_noise_sigma_mm: float = 0.035
    servo_tolerance_mm: float = 0.02
    servo_accept_mm: float = 0.03
    servo_target_iterations: int = 2
    servo_max_iterations: int = 4
    servo_settle_s: float = 0.15
    feed: str = "blow_feed"
    feeders: tuple = ()                 # FeederConfig per size (presenter feeding)
    nine_point: str = "procedure"
    offset: str = "procedure"
    fov_margin_mm: float = 1.0
    precise_roi_mm: float = 12.0        # half size of the window read out for a precise photo (0: full frame)
    attitude: str = "none"              # "probe": the driver moved by the face's attitude at each hole (steps.attitude)
    holes: tuple = ()                   # screw only these ids (plan order); empty = all
    max_holes: int = 0
    latency: Latency = field(default_factory=Latency)
    board: object = None                # cell.board.Board: fixtured, or loose with its nominal friction and mass
    process: str = "paper"              # planning.cycle_time.PROCESSES: the waits and overlaps
    sequence: str = "optimised"         # or "row": the paper's photos and row order
    slide_speed_m_s: float = 0.10       # the slide's datasheet speed (when to start it during a move)
    slide_accel_m_s2: float = 1.5       # ... and its end cushions' deceleration
    camera_fps: float = 8.0             # the camera's frame rate (datasheet)
    repeatability_mm: float = 0.02      # the arm's repeatability (datasheet, 3 sigma)

    @property
    def proc(self):
        from planning.cycle_time import process

        return process(self.process)

    @property
    def mm_per_px(self) -> float:
        """Nominal image scale at the working distance (before the nine-point calibration)."""
        return WORKING_DISTANCE * 1e3 / self.focal_x_px

    @property
    def centre_px(self) -> tuple:
        """The servo pixel (row, col): the image centre."""
        return ((self.image_rows - 1) / 2.0, (self.image_cols - 1) / 2.0)

    @property
    def fov_mm(self) -> tuple:
        return (self.image_cols * self.mm_per_px, self.image_rows * self.mm_per_px)


@dataclass
class Knowledge:
    """What the controller has learnt about the cell (all from its own sensors)."""
    X_WF: object = None               # estimated workpiece frame (RigidTransform)
    framing: dict = field(default_factory=dict)
    affine: object = None             # perception.calibration.AffineCalibration
    offset_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))   # driver lands here, rel. camera axis
    offset_flipped_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))   # the same, camera half-turned
    offset_check_mm: float = float("nan")
    offset_map: dict | None = None    # corrections at the near and far coupons (cell.steps.offset.offset_at)
    offset_far_change_mm: dict | None = None
    plan: object = None
    coupon_shift_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))   # coupon seen vs drawn
    cal_q_centre: object = None                        # camera over the marker (nine-point centre)
    cal_pixels: list = field(default_factory=list)     # the nine-point data, kept to save and refit
    cal_points: list = field(default_factory=list)
    coupon_marks: list = field(default_factory=list)   # where this run's marks are on the coupon ({F} mm)
    driver_ref_aim: dict = field(default_factory=dict) # {orient: camera aim of the last verified press} ({F} mm)
    attitude_ref: dict = field(default_factory=dict)   # {orient: the coupon's reference} (steps.attitude)
    attitude_field: dict = field(default_factory=dict) # {orient: [(hole xy mm, attitude)]} probed so far
