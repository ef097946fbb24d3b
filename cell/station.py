"""The cell station: one named Drake Diagram with the true arm, tool, plate, camera and laser.

After RussTedrake/manipulation's ``MakeHardwareStation``: ``MakeCellStation(scenario)`` returns
a Diagram named ``screwcell_station`` whose exported ports are named ``<instance>.<signal>``.
Ports starting with ``sim.`` are simulation-only "cheat" ports (the truth, for scoring and for
the physics of the screwdriver); a controller must never read them.

Inputs:  arm.position_commanded (6), slide.extend (1), camera.trigger (1), laser.trigger (1)
Outputs: arm.position_measured (6), arm.velocity_estimated (6), slide.position (1),
         camera.rgb_image (ImageRgba8U), laser.distance (1 m, or the no-return value),
         sim.plant_state, sim.body_poses, sim.query_object, sim.camera_rgb_clean

The *true* world is drawn once from the scenario's seed (``sample_truth``): a perturbed arm
(DH lengths, twists, encoder zeros) and a plate pose off its nominal placement. The nominal
arm and plate pose are what the controller's own plant uses (``MakeControllerPlant``).
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (Cylinder, MakeRenderEngineVtk, RenderEngineVtkParams, Role,
                              MeshcatVisualizer, MeshcatVisualizerParams)
from pydrake.geometry import LightParameter
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains, SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer, StateInterpolatorWithDiscreteDerivative
from pydrake.geometry import Mesh
from pydrake.systems.sensors import RgbdSensor, CameraInfo
from pydrake.geometry import ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera, RenderCameraCore

from models.arm import UR5E_DH, perturb_dh, JOINT_NAMES
from models.end_effector import SLIDE_STROKE, CAMERA_OFFSET, LASER_OFFSET
from models.panel import Panel, load_panel
from models.plate_mesh import write_plate_meshes
from models.robot import add_arm_and_tool, add_table_and_fixture

from .arm_systems import GravityCompensation, RepeatabilityNoise, SlideCylinder
from .camera import CameraModel
from .laser import LASER_FOV_RAD, LASER_IMAGE_SIZE, LaserRangeSensor
from .scenario import Scenario, panel_path

ARM_KP = (6000.0, 6000.0, 4000.0, 800.0, 800.0, 500.0)
ARM_KD = (250.0, 250.0, 160.0, 30.0, 30.0, 20.0)
SLIDE_KP, SLIDE_KD = 20000.0, 400.0
REPEATABILITY_LEVER_M = 0.7   # lever from the joints to the tool, converting mm to joint rad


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
    holes = {h.id: X_WF_true @ np.array([h.x_mm, h.y_mm, 0.0]) * 1.0 for h in panel.holes}
    holes = {k: X_WF_true @ (np.array([h.x_mm, h.y_mm, 0.0]) * 1e-3) for k, h in zip(holes, panel.holes)}
    missing = {f.hole_id for f in scenario.faults if f.kind == "missing_hole"}
    occluded = {f.hole_id for f in scenario.faults if f.kind == "occluded_hole"}
    drilled = frozenset(h.id for h in panel.holes if h.id not in missing)
    return CellTruth(panel, UR5E_DH, dh_true, X_WF_nom, X_WF_true, holes, drilled, frozenset(occluded))


def _render_params() -> RenderEngineVtkParams:
    """A ring light: a point light at the camera, plus a little ambient fill."""
    params = RenderEngineVtkParams()
    params.lights = [LightParameter(type="point", frame="camera", position=[0, 0, 0], intensity=0.95,
                                    attenuation_values=[1.0, 0.0, 0.0])]
    params.default_clear_color = [0.1, 0.1, 0.1]
    return params


def _add_plate_visuals(plant, truth: CellTruth, mesh_dir: str):
    """The plate with its drilled holes (render mesh), the bores on their own body (so the
    laser's label render can tell a bore from the face) and covers on occluded holes."""
    panel = truth.panel
    drilled_panel = panel.with_holes([h for h in panel.holes if h.id in truth.drilled])
    plate_obj, bores_obj = write_plate_meshes(drilled_panel, mesh_dir, name="plate")
    covers = {}
    for h in panel.holes:
        if h.id in truth.occluded:
            X = RigidTransform([h.x_mm * 1e-3, h.y_mm * 1e-3, 0.0002])
            covers[f"cover_{h.id}"] = (X, Cylinder(0.6e-3 * h.countersink_mm + 1e-3, 0.0004), (0.12, 0.35, 0.15, 1.0))
    W, H, T = panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3
    plate = add_table_and_fixture(plant, truth.X_WF_true, W, H, T, plate_visual_mesh=plate_obj, extra_visuals=covers)
    bores = plant.AddRigidBody("bores", plate.model_instance(), SpatialInertia(0.01, np.zeros(3), UnitInertia.SolidSphere(0.01)))
    plant.WeldFrames(plate.body_frame(), bores.body_frame(), RigidTransform())
    if drilled_panel.holes:
        plant.RegisterVisualGeometry(bores, RigidTransform(), Mesh(bores_obj), "bores_visual", np.array([0.03, 0.03, 0.035, 1.0]))
    return plate, bores


def camera_intrinsics(scenario: Scenario) -> CameraInfo:
    color, _ = scenario.camera.MakeCameras()
    return color.core().intrinsics()


def project_to_pixel(intrinsics: CameraInfo, p_C) -> tuple[float, float]:
    """(row, col) of a point in the camera frame, in screwcell's pixel convention (pixel
    (0, 0)'s centre at 0.0). Drake's intrinsics put the top-left pixel's *corner* at 0."""
    col = intrinsics.focal_x() * p_C[0] / p_C[2] + intrinsics.center_x() - 0.5
    row = intrinsics.focal_y() * p_C[1] / p_C[2] + intrinsics.center_y() - 0.5
    return row, col


def image_centre(intrinsics: CameraInfo) -> tuple[float, float]:
    """The principal point (row, col) in screwcell's pixel convention."""
    return intrinsics.center_y() - 0.5, intrinsics.center_x() - 0.5


def MakeCellStation(scenario: Scenario, meshcat=None, truth: CellTruth | None = None, mesh_dir: str | None = None):
    """Build the station Diagram for ``scenario``. See the module docstring for its ports."""
    truth = truth or sample_truth(scenario)
    mesh_dir = mesh_dir or tempfile.mkdtemp(prefix="screwcell_mesh_")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name("plant")
    robot = add_arm_and_tool(plant, truth.dh_true, name="arm")
    plate, bores = _add_plate_visuals(plant, truth, mesh_dir)
    for i, jn in enumerate(JOINT_NAMES):
        act = plant.GetJointActuatorByName(f"{jn}_motor", robot.arm)
        act.set_controller_gains(PdControllerGains(p=ARM_KP[i], d=ARM_KD[i]))
    plant.GetJointActuatorByName("slide_cylinder", robot.tool).set_controller_gains(PdControllerGains(p=SLIDE_KP, d=SLIDE_KD))
    plant.Finalize()
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(_render_params()))

    # --- arm: position command -> repeatability scatter -> desired state for the PD actuators
    rep_sigma = scenario.arm_errors.repeatability_mm * 1e-3 / (3.0 * REPEATABILITY_LEVER_M)
    noise = builder.AddNamedSystem("arm.repeatability", RepeatabilityNoise(6, rep_sigma, scenario.random_seed))
    interp = builder.AddNamedSystem("arm.desired_state", StateInterpolatorWithDiscreteDerivative(6, scenario.plant_config.time_step, suppress_initial_transient=True))
    builder.Connect(noise.get_output_port(), interp.get_input_port())
    builder.Connect(interp.get_output_port(), plant.get_desired_state_input_port(robot.arm))
    builder.ExportInput(noise.get_input_port(), "arm.position_commanded")

    # --- the true arm's servo integral action (gravity feed-forward from the true model)
    true_copy = MultibodyPlant(0.0)
    add_arm_and_tool(true_copy, truth.dh_true, name="arm")
    true_copy.Finalize()
    grav = builder.AddNamedSystem("arm.gravity_compensation", GravityCompensation(true_copy))
    # plant state is [arm q(6), slide q(1), arm v(6), slide v(1)] in model order
    builder.Connect(plant.get_state_output_port(), grav.get_input_port())
    builder.Connect(grav.get_output_port(), plant.get_actuation_input_port())

    # --- slide (pneumatic cylinder)
    slide = builder.AddNamedSystem("slide.cylinder", SlideCylinder(SLIDE_STROKE, scenario.screwdriver.slide_speed_m_s))
    builder.Connect(slide.get_output_port(), plant.get_desired_state_input_port(robot.tool))
    builder.ExportInput(slide.get_input_port(), "slide.extend")

    # --- measured outputs (joint encoders)
    from pydrake.systems.primitives import Demultiplexer
    arm_state = plant.get_state_output_port(robot.arm)
    demux = builder.AddNamedSystem("arm.state_demux", Demultiplexer([6, 6]))
    builder.Connect(arm_state, demux.get_input_port())
    builder.ExportOutput(demux.get_output_port(0), "arm.position_measured")
    builder.ExportOutput(demux.get_output_port(1), "arm.velocity_estimated")
    sdemux = builder.AddNamedSystem("slide.state_demux", Demultiplexer([1, 1]))
    builder.Connect(plant.get_state_output_port(robot.tool), sdemux.get_input_port())
    builder.ExportOutput(sdemux.get_output_port(0), "slide.position")

    # --- camera: RgbdSensor on the camera's optical frame + image formation model
    tool_body = plant.GetBodyByName("tool_flange", robot.tool)
    tool_fid = plant.GetBodyFrameIdOrThrow(tool_body.index())
    intrinsics = camera_intrinsics(scenario)
    color_cam = ColorRenderCamera(RenderCameraCore("vtk", intrinsics, ClippingRange(0.01, 5.0), RigidTransform()), False)
    depth_cam = DepthRenderCamera(color_cam.core(), DepthRange(0.011, 4.9))
    rgbd = builder.AddNamedSystem("camera.sensor", RgbdSensor(tool_fid, RigidTransform(CAMERA_OFFSET), color_cam, depth_cam))
    builder.Connect(scene_graph.get_query_output_port(), rgbd.query_object_input_port())
    dropped = [f.index for f in scenario.faults if f.kind == "dropped_frame"]
    cam = builder.AddNamedSystem("camera.model", CameraModel(scenario.camera.width, scenario.camera.height,
                                                             scenario.camera_noise, scenario.random_seed, dropped))
    builder.Connect(rgbd.color_image_output_port(), cam.get_input_port(0))
    builder.ExportInput(cam.get_input_port(1), "camera.trigger")
    builder.ExportOutput(cam.get_output_port(), "camera.rgb_image")
    builder.ExportOutput(rgbd.color_image_output_port(), "sim.camera_rgb_clean")

    # --- laser: a single-beam depth + label render along the beam axis
    depth_cam = _beam_camera(scenario.laser.min_range_m, scenario.laser.max_range_m)
    beam = builder.AddNamedSystem("laser.beam", RgbdSensor(tool_fid, RigidTransform(LASER_OFFSET),
                                                            ColorRenderCamera(depth_cam.core(), False), depth_cam))
    builder.Connect(scene_graph.get_query_output_port(), beam.query_object_input_port())
    dropouts = [f.index for f in scenario.faults if f.kind == "laser_dropout"]
    from pydrake.geometry import RenderLabel
    valid = [int(RenderLabel(int(plate.index())))]
    laser = builder.AddNamedSystem("laser.sensor", LaserRangeSensor(valid, scenario.laser.min_range_m, scenario.laser.max_range_m,
                                                                     scenario.laser.noise_sigma_mm * 1e-3, scenario.laser.no_return,
                                                                     scenario.random_seed, dropouts))
    builder.Connect(beam.depth_image_32F_output_port(), laser.GetInputPort("depth_image"))
    builder.Connect(beam.label_image_output_port(), laser.GetInputPort("label_image"))
    builder.ExportInput(laser.GetInputPort("trigger"), "laser.trigger")
    builder.ExportOutput(laser.get_output_port(), "laser.distance")

    # --- simulation-only truth
    builder.ExportOutput(plant.get_state_output_port(), "sim.plant_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "sim.body_poses")
    builder.ExportOutput(scene_graph.get_query_output_port(), "sim.query_object")

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration, publish_period=0.05, prefix="cell"))
    diagram = builder.Build()
    diagram.set_name("screwcell_station")
    return diagram


def _beam_camera(min_range, max_range) -> DepthRenderCamera:
    n = LASER_IMAGE_SIZE
    f = (n / 2) / math.tan(LASER_FOV_RAD / 2)
    info = CameraInfo(n, n, f, f, (n - 1) / 2, (n - 1) / 2)
    core = RenderCameraCore("vtk", info, ClippingRange(0.005, 2.0), RigidTransform())
    return DepthRenderCamera(core, DepthRange(0.006, 1.9))


def MakeControllerPlant(scenario: Scenario | None = None) -> MultibodyPlant:
    """The controller's own plant: the *nominal* arm and tool only (what it believes)."""
    plant = MultibodyPlant(0.0)
    add_arm_and_tool(plant, UR5E_DH, name="arm")
    plant.Finalize()
    return plant
