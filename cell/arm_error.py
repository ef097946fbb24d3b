"""The arm's absolute error as a level in mm: what a sweep's arm-error axis means.

The DH error sigmas (length, twist, encoder zero) are scaled together until the *true* arm drawn
from a seed puts the tool points (camera centre, bit tip) that far, on average, from where the
nominal arm puts them, over working poses above the plate. Measured on the drawn arm, not from a
rule of thumb: one random draw's error differs from its expectation by tens of percent.
"""
from __future__ import annotations

import copy

import numpy as np

from models.errors import InputError

SCALE_REL_TOL = 0.01          # measured arm error within 1 % of the requested level


def working_poses(scenario) -> list[np.ndarray]:
    """Joint angles of camera and driver stops over five points of the plate (centre and the
    corners inset by 15 %), from the planner's IK on the nominal cell: the configurations
    where the arm's absolute error matters."""
    from models.panel import load_panel
    from planning.ik import StopIk

    from .scenario import panel_path
    from .station import nominal_plate_pose

    panel = load_panel(panel_path(scenario))
    W, H, T = panel.width_mm, panel.height_mm, panel.thickness_mm
    ik = StopIk(X_WF=nominal_plate_pose(scenario), plate_size_m=(W * 1e-3, H * 1e-3, T * 1e-3))
    points = [(0.5 * W, 0.5 * H)] + [(fx * W, fy * H) for fx in (0.15, 0.85) for fy in (0.15, 0.85)]
    poses = []
    for p in points:
        poses.append(ik.camera(p).q)
        poses.append(ik.driver(p).q)
    return poses


def tool_points_flange() -> list[np.ndarray]:
    from models.end_effector import tool_frame_offsets

    f = tool_frame_offsets()
    return [f["camera_optical"][:3, 3], f["driver_axis"][:3, 3]]


def absolute_error_mm(dh_nominal, dh_true, poses, points=None) -> float:
    """Mean distance (mm) between where the nominal and the true arm put the tool points
    (camera centre, bit tip) for the same joint angles, over ``poses``."""
    from models.arm import fk_flange

    points = tool_points_flange() if points is None else points
    d = []
    for q in poses:
        Tn, Tt = fk_flange(dh_nominal, q), fk_flange(dh_true, q)
        for p in points:
            ph = np.r_[p, 1.0]
            d.append(np.linalg.norm((Tn @ ph - Tt @ ph)[:3]))
    return 1e3 * float(np.mean(d))


def scaled_arm(base_errors, scale: float):
    e = copy.deepcopy(base_errors)
    e.sigma_length_mm = base_errors.sigma_length_mm * scale
    e.sigma_twist_deg = base_errors.sigma_twist_deg * scale
    e.sigma_encoder_deg = base_errors.sigma_encoder_deg * scale
    return e


def calibrate_arm_scale(measure, level_mm: float, tol: float = SCALE_REL_TOL, max_iter: int = 8) -> tuple[float, float]:
    """The sigma scale s with ``measure(s)`` (the seed's true-arm error, mm) at ``level_mm``.

    The seed fixes the standard-normal draws, so the DH perturbation is s times a fixed
    vector and the error is nearly linear in s: start from the linear guess and refine by
    secant steps. Returns (scale, measured error)."""
    if level_mm == 0:
        return 0.0, measure(0.0)
    e1 = measure(1.0)
    if not (e1 > 0):
        raise InputError("scenario", "arm_errors", "the base scenario's arm has no error to scale")
    s_prev, e_prev = 1.0, e1
    s = level_mm / e1
    e = measure(s)
    for _ in range(max_iter):
        if abs(e - level_mm) <= tol * level_mm:
            break
        slope = (e - e_prev) / (s - s_prev) if s != s_prev else e / s
        s_prev, e_prev = s, e
        s = s + (level_mm - e) / slope if slope > 0 else s * level_mm / e
        e = measure(s)
    return s, e


def base_arm_errors(base):
    """The sigma ratios to scale: the base scenario's, or the default arm's if it has none."""
    from .scenario import ArmErrors

    e = base.arm_errors
    if e.sigma_length_mm == 0 and e.sigma_twist_deg == 0 and e.sigma_encoder_deg == 0:
        d = ArmErrors()
        e = copy.deepcopy(e)
        e.sigma_length_mm, e.sigma_twist_deg, e.sigma_encoder_deg = d.sigma_length_mm, d.sigma_twist_deg, d.sigma_encoder_deg
    return e
