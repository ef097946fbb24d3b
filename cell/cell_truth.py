"""The true world of one cell, drawn once from the scenario's seed.

The arm's true kinematics (perturbed DH lengths, twists and encoder zeros), the plate's true
pose off its nominal placement, the tool mounting errors and the calibration coupon's layout.
The station builds its plant from this; the scorer and the truth systems read it; the
controller never does (it has only the nominal values, ``cell.station.MakeControllerPlant``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from models.arm import UR5E_DH, perturb_dh
from models.panel import Panel, load_panel

from .scenario import Scenario, attitude_mode, panel_path


@dataclass
class CellTruth:
    """What the world really is (scoring only) next to what the controller believes."""
    panel: Panel
    dh_nominal: tuple
    dh_true: tuple
    X_WF_nominal: RigidTransform
    X_WF_true: RigidTransform
    hole_xyz_W: dict          # hole id -> true centre on the working face, world, m
    drilled: frozenset        # ids of holes that exist in the plate (missing_hole removes)
    occluded: frozenset
    tool_errors_m: dict       # true tool frame mounting errors (camera, laser, driver)
    faults: dict              # hole id -> injected hole fault
    X_PB_camera: RigidTransform = None   # the camera body in camera.X_PB.base_frame (drawn if stochastic)
    reference_ledge: bool = False        # the coupon stand's reference ledge (``servo.attitude: probe``)

    def hole_in_F_true(self, hole_id):
        return self.X_WF_true.inverse() @ self.hole_xyz_W[hole_id]


def nominal_plate_pose(scenario: Scenario) -> RigidTransform:
    p = scenario.plate
    return RigidTransform(RollPitchYaw(0, 0, math.radians(p.nominal_yaw_deg)), np.asarray(p.nominal_xyz_m, float))


def sample_truth(scenario: Scenario, panel: Panel | None = None) -> CellTruth:
    """Draw the true arm and plate pose from the scenario's seed (deterministic)."""
    panel = panel or load_panel(panel_path(scenario))
    rng = np.random.default_rng([scenario.random_seed, 1])
    e = scenario.arm_errors
    dh_true = perturb_dh(UR5E_DH, rng, e.sigma_length_mm * 1e-3, math.radians(e.sigma_twist_deg),
                         math.radians(e.sigma_encoder_deg))
    p = scenario.plate
    dx, dy = rng.uniform(-1, 1, 2) * p.max_xy_error_mm * 1e-3
    dyaw = rng.uniform(-1, 1) * math.radians(p.max_yaw_error_deg)
    droll, dpitch = rng.uniform(-1, 1, 2) * math.radians(p.max_tilt_error_deg)
    X_WF_nom = nominal_plate_pose(scenario)
    X_err = RigidTransform(RollPitchYaw(droll, dpitch, dyaw), [dx, dy, 0.0])
    # error about corner a, expressed in the nominal plate frame
    X_WF_true = X_WF_nom @ X_err
    holes = {h.id: X_WF_true @ (np.array([h.x_mm, h.y_mm, 0.0]) * 1e-3) for h in panel.holes}
    missing = {f.hole_id for f in scenario.faults if f.kind == "missing_hole"}
    occluded = {f.hole_id for f in scenario.faults if f.kind == "occluded_hole"}
    drilled = frozenset(h.id for h in panel.holes if h.id not in missing)
    sig_tool = e.sigma_tool_mm * 1e-3
    tool_errors = {name: np.r_[rng.normal(0.0, sig_tool, 2), 0.0] for name in ("camera_optical", "laser_beam", "driver_axis")}
    hole_faults = {f.hole_id: f.kind for f in scenario.faults if f.hole_id}
    unknown = [k for k in hole_faults if k not in holes]
    if unknown:
        from models.errors import InputError

        raise InputError("scenario", "faults.hole_id", f"no hole {unknown[0]!r} on panel {panel.name!r}")
    return CellTruth(panel, UR5E_DH, dh_true, X_WF_nom, X_WF_true, holes, drilled, frozenset(occluded),
                     tool_errors, hole_faults, sample_camera_mount(scenario),
                     reference_ledge=attitude_mode(scenario) == "probe")


def sample_camera_mount(scenario: Scenario) -> RigidTransform:
    """camera.X_PB as a pose: its own value, or drawn from the seed if it is a distribution
    (a random camera mounting, as Drake's stochastic transforms allow)."""
    import copy

    from pydrake.common import RandomGenerator

    X = copy.deepcopy(scenario.camera.X_PB)
    X.base_frame = None
    if X.IsDeterministic():
        return X.GetDeterministicValue()
    seed = int(np.random.default_rng([scenario.random_seed, 17]).integers(2 ** 31))
    return X.Sample(RandomGenerator(seed))


COUPON_F_MM = (-45.0, None)      # coupon centre in {F} (x, y), clear of the edge probes; y None = mid height
COUPON_HALF_MM = 18.0
MARKER_OFFSET_MM = (0.0, 9.0)    # printed 6 mm disc for the nine-point calibration
MARKER_RADIUS_MM = 3.0
PRESS_OFFSET_MM = (0.0, -9.0)    # where the offset calibration presses its marks
LEDGE_F_MM = (-200.0, -35.0, -130.0, 130.0)   # the coupon stand's reference ledge in {F}: x0, x1, and y0, y1 about
                                 # the coupon's y; a flat face LEDGE_DROP_MM under the coupon's, machined with it
                                 # (``servo.attitude: probe``): where the laser reads the coupon's attitude
LEDGE_DROP_MM = 5.0
FAR_COUPON_GAP_MM = 45.0         # a second, plain coupon this far beyond the plate's far edge (x = width + gap):
                                 # marks pressed there map the offset residual over the plate (cell.steps.offset)


def coupon_layout_F(panel: Panel) -> dict:
    """Nominal coupon geometry in {F} (mm): centre, marker centre, press point."""
    cx = COUPON_F_MM[0]
    cy = panel.height_mm / 2 if COUPON_F_MM[1] is None else COUPON_F_MM[1]
    return {"centre": np.array([cx, cy]), "marker": np.array([cx + MARKER_OFFSET_MM[0], cy + MARKER_OFFSET_MM[1]]),
            "press": np.array([cx + PRESS_OFFSET_MM[0], cy + PRESS_OFFSET_MM[1]]), "half": COUPON_HALF_MM,
            "marker_radius": MARKER_RADIUS_MM,
            "ledge": np.array([LEDGE_F_MM[0], LEDGE_F_MM[1], cy + LEDGE_F_MM[2], cy + LEDGE_F_MM[3]]), "ledge_drop": LEDGE_DROP_MM,
            "far_centre": np.array([panel.width_mm + FAR_COUPON_GAP_MM, cy]),
            "far_press": np.array([panel.width_mm + FAR_COUPON_GAP_MM + PRESS_OFFSET_MM[0], cy + PRESS_OFFSET_MM[1]])}


def ledge_box_m(lay: dict, face_height_m: float):
    """The reference ledge as a box on the coupon's body (``coupon_layout_F``'s ``ledge``): its size
    and its centre in the coupon body's frame (m), from the ledge's top down to the table at the
    coupon face's height ``face_height_m`` above it. One definition for the station and the export."""
    x0, x1, y0, y1 = lay["ledge"] * 1e-3
    drop = lay["ledge_drop"] * 1e-3
    size = (x1 - x0, y1 - y0, face_height_m - drop)
    xy = np.r_[(x0 + x1) / 2, (y0 + y1) / 2] - lay["centre"] * 1e-3
    return size, np.r_[xy, -drop - size[2] / 2]


def _coupon_truth(truth: CellTruth):
    """The coupon as the truth knows it (its model is in ``cell.model_export``)."""
    from .truth import Coupon

    lay = coupon_layout_F(truth.panel)
    X_WF = truth.X_WF_nominal
    c_W = X_WF @ np.r_[lay["centre"] * 1e-3, 0.0]
    return Coupon(centre_W=c_W, half_size_m=lay["half"] * 1e-3, marker_W=X_WF @ np.r_[lay["marker"] * 1e-3, 0.0],
                  marker_radius_m=lay["marker_radius"] * 1e-3, surface_z=c_W[2],
                  far_centre_W=X_WF @ np.r_[lay["far_centre"] * 1e-3, 0.0])
