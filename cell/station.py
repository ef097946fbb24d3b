"""The cell station: one named Drake Diagram with the true arm, tool, plate, camera and laser.

After RussTedrake/manipulation's ``MakeHardwareStation``: ``MakeCellStation(scenario)`` returns
a Diagram named ``screwcell_station`` whose exported ports are named ``<instance>.<signal>``.
Ports starting with ``sim.`` are simulation-only "cheat" ports (the truth, for scoring and for
the physics of the screwdriver); a controller must never read them.

Inputs:  arm.position_commanded (6), slide.extend (1), camera.trigger (1), laser.trigger (1),
         driver.spindle_command (1: +1 tighten, -1 reverse, 0 off); optional camera.roi_commanded
         (4: row0, col0, rows, cols of the window to read out with the next trigger; unconnected
         or rows 0 = the full frame)
Outputs: arm.position_measured (6), arm.velocity_estimated (6), slide.position (1),
         camera.rgb_image (ImageRgba8U: the window read out), camera.frame_number (1: the frame
         on rgb_image; at most camera.fps full frames a second, a window faster by the rows it
         reads), camera.roi (4: where rgb_image sits in the full frame), laser.distance (1 m, or the no-return value),
         driver.torque_Nm, driver.angle_deg, driver.controller_step, driver.done (1 when the
         nutrunner has shut off); camera.depth_image_32F and camera.label_image when the
         scenario's CameraConfig asks for depth / label
Simulation only: sim.plant_state, sim.body_poses, sim.query_object, sim.camera_rgb_clean,
         sim.process_status (with the true outcome), sim.bit_hole (true hole under the bit and
         the bit's error), sim.lateral_error_mm, sim.marks (marks pressed on the coupon)

The cameras and the laser render from a SceneGraph of their own (``render_graph``, posed from
the plant's body poses only when something renders: ``cell.render_scene``); ``sim.query_object``
is that scene. The plant's ``scene_graph`` keeps contact and Meshcat's illustration.

The *true* world is drawn once from the scenario's seed (``cell.cell_truth.sample_truth``): a perturbed arm
(DH lengths, twists, encoder zeros) and a plate pose off its nominal placement. The nominal
arm and plate pose are what the controller's own plant uses (``MakeControllerPlant``).
The true cell is written as model files (``cell.model_export``, the same files `screwcell model
export --true` writes) and parsed with model directives into the plant; the camera follows
the scenario's CameraConfig field by field (``cell.scenario_checks`` refuses what it cannot).
"""
from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Cylinder, Role, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains, SpatialInertia, UnitInertia
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, StateInterpolatorWithDiscreteDerivative
from pydrake.geometry import Mesh
from pydrake.systems.sensors import RgbdSensor, CameraInfo
from pydrake.geometry import ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera, RenderCameraCore

from models.arm import UR5E_DH, JOINT_NAMES
from models.end_effector import SLIDE_STROKE, LASER_OFFSET
from models.plate_mesh import cached_plate_meshes, write_plate_meshes
from models.robot import RobotInstances, add_arm_and_tool, add_table_and_fixture

from .arm_systems import RepeatabilityNoise, SlideCylinder, make_gravity_compensation
from .camera import CameraModel, make_render_engine
from .laser import LASER_FOV_RAD, LASER_IMAGE_SIZE, LaserRangeSensor
from .scenario import Scenario
from .cell_truth import (CellTruth, _coupon_truth, coupon_layout_F, ledge_box_m, nominal_plate_pose,  # noqa: F401  (re-exported:
                         sample_camera_mount, sample_truth)                            # callers import them from here)

ARM_KP = (6000.0, 6000.0, 4000.0, 800.0, 800.0, 500.0)
ARM_KD = (250.0, 250.0, 160.0, 30.0, 30.0, 20.0)
SLIDE_KP, SLIDE_KD = 20000.0, 400.0
REPEATABILITY_LEVER_M = 0.7   # lever from the joints to the tool, converting mm to joint rad


def _add_coupon(plant, truth: CellTruth):
    """A white calibration coupon on a stand bolted to the table beside the plate, its face at
    the plate's working height, with a printed dark disc (the nine-point marker)."""
    from pydrake.geometry import Box

    lay = coupon_layout_F(truth.panel)
    X_WF = truth.X_WF_nominal
    inst = plant.GetModelInstanceByName("work")
    body = plant.AddRigidBody("coupon", inst, SpatialInertia(0.1, np.zeros(3), UnitInertia.SolidBox(0.04, 0.04, 0.04)))
    c_W = X_WF @ np.r_[lay["centre"] * 1e-3, 0.0]
    plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform(X_WF.rotation(), c_W))
    height = c_W[2]
    half = lay["half"] * 1e-3
    plant.RegisterVisualGeometry(body, RigidTransform([0, 0, -height / 2]), Box(2 * half, 2 * half, height), "coupon_visual",
                                 np.array([0.93, 0.93, 0.91, 1.0]))
    m = (lay["marker"] - lay["centre"]) * 1e-3
    plant.RegisterVisualGeometry(body, RigidTransform([m[0], m[1], 0.00005]), Cylinder(lay["marker_radius"] * 1e-3, 0.0001),
                                 "marker_visual", np.array([0.02, 0.02, 0.02, 1.0]))
    if truth.reference_ledge:                           # the same ledge as cell.model_export writes
        size, centre = ledge_box_m(lay, height)
        plant.RegisterVisualGeometry(body, RigidTransform(centre), Box(*size), "ledge_visual", np.array([0.32, 0.30, 0.28, 1.0]))
    far = plant.AddRigidBody("coupon_far", inst, SpatialInertia(0.1, np.zeros(3), UnitInertia.SolidBox(0.04, 0.04, 0.04)))
    f_W = X_WF @ np.r_[lay["far_centre"] * 1e-3, 0.0]
    plant.WeldFrames(plant.world_frame(), far.body_frame(), RigidTransform(X_WF.rotation(), f_W))
    plant.RegisterVisualGeometry(far, RigidTransform([0, 0, -height / 2]), Box(2 * half, 2 * half, height), "coupon_far_visual",
                                 np.array([0.93, 0.93, 0.91, 1.0]))
    from .truth import Coupon

    return Coupon(centre_W=c_W, half_size_m=half, marker_W=X_WF @ np.r_[lay["marker"] * 1e-3, 0.0],
                  marker_radius_m=lay["marker_radius"] * 1e-3, surface_z=height, far_centre_W=f_W)


def _add_plate_visuals(plant, truth: CellTruth, mesh_dir: str):
    """The plate with its drilled holes (render mesh), the dark bores and covers on occluded
    holes."""
    panel = truth.panel
    drilled_panel = panel.with_holes([h for h in panel.holes if h.id in truth.drilled])
    if mesh_dir is None:
        plate_obj, bores_obj = cached_plate_meshes(drilled_panel)
    else:
        plate_obj, bores_obj = write_plate_meshes(drilled_panel, mesh_dir, name="plate")
    covers = {}
    for h in panel.holes:
        if h.id in truth.occluded:
            X = RigidTransform([h.x_mm * 1e-3, h.y_mm * 1e-3, 0.0002])
            covers[f"cover_{h.id}"] = (X, Cylinder(0.6e-3 * h.countersink_mm + 1e-3, 0.0004), (0.12, 0.35, 0.15, 1.0))
    W, H, T = panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3
    plate = add_table_and_fixture(plant, truth.X_WF_true, W, H, T, plate_visual_mesh=plate_obj, extra_visuals=covers)
    if drilled_panel.holes:
        plant.RegisterVisualGeometry(plate, RigidTransform(), Mesh(bores_obj), "bores_visual", np.array([0.03, 0.03, 0.035, 1.0]))
    return plate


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


def _add_cell_from_directives(plant, scenario, truth: CellTruth, mesh_dir):
    """The true cell's model files (``cell.model_export``: cached, or written into
    ``mesh_dir``) parsed with model directives, as manipulation's MakeHardwareStation does."""
    from .model_export import cached_true_cell, export_cell, load_cell

    folder = cached_true_cell(truth) if mesh_dir is None else export_cell(scenario, mesh_dir, true=True, truth=truth).parent
    load_cell(folder, plant)
    robot = RobotInstances(plant.GetModelInstanceByName("arm"), plant.GetModelInstanceByName("tool"))
    return robot, folder


def _add_cell_by_api(plant, truth: CellTruth, mesh_dir):
    """The same cell built with the MultibodyPlant API from the DH and tool tables (the peer
    construction the directives are tested against)."""
    robot = add_arm_and_tool(plant, truth.dh_true, name="arm", tool_errors_m=truth.tool_errors_m)
    _add_plate_visuals(plant, truth, mesh_dir)
    _add_coupon(plant, truth)
    return robot


def MakeCellStation(scenario: Scenario, meshcat=None, truth: CellTruth | None = None, mesh_dir: str | None = None,
                    from_directives: bool = True):
    """Build the station Diagram for ``scenario``. See the module docstring for its ports.
    The true cell comes from its model files and directives (``from_directives``; False
    builds the same cell with the MultibodyPlant API)."""
    truth = truth or sample_truth(scenario)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name("plant")
    from .board_plant import is_loose

    board = None
    if is_loose(scenario):       # the plate loose on its carrier (cell.board); fixtured as ever otherwise
        from .board_plant import add_loose_board_cell

        robot, folder, board = add_loose_board_cell(plant, truth, scenario.board)
    elif from_directives:
        robot, folder = _add_cell_from_directives(plant, scenario, truth, mesh_dir)
    else:
        robot = _add_cell_by_api(plant, truth, mesh_dir)
    coupon = _coupon_truth(truth)
    for i, jn in enumerate(JOINT_NAMES):
        act = plant.GetJointActuatorByName(f"{jn}_motor", robot.arm)
        act.set_controller_gains(PdControllerGains(p=ARM_KP[i], d=ARM_KD[i]))
    plant.GetJointActuatorByName("slide_cylinder", robot.tool).set_controller_gains(PdControllerGains(p=SLIDE_KP, d=SLIDE_KD))
    plant.Finalize()
    if board is not None:
        from .board_plant import exclude_carrier_contact

        exclude_carrier_contact(plant, scene_graph, board)
    from .scenario_checks import check_camera

    check_camera(scenario.camera, "scenario")     # a scenario built in code gets the same refusals
    renderer = scenario.camera.renderer_name
    # the render engine sits in a SceneGraph of its own, posed only when something renders
    # (cell.render_scene: the plant's SceneGraph re-poses its engines every 2 ms step)
    from .render_scene import add_render_scene

    render_graph, render_poses = add_render_scene(builder, plant, scene_graph, renderer, make_render_engine(scenario.camera))

    # --- arm: position command -> repeatability scatter -> desired state for the PD actuators
    rep_sigma = scenario.arm_errors.repeatability_mm * 1e-3 / (3.0 * REPEATABILITY_LEVER_M)
    noise = builder.AddNamedSystem("arm.repeatability", RepeatabilityNoise(6, rep_sigma, scenario.random_seed))
    interp = builder.AddNamedSystem("arm.desired_state", StateInterpolatorWithDiscreteDerivative(6, scenario.plant_config.time_step, suppress_initial_transient=True))
    add = builder.AddNamedSystem("arm.noisy_setpoint", Adder(2, 6))     # command + offset (noise.position_noisy)
    builder.Connect(noise.GetOutputPort("offset"), add.get_input_port(1))
    builder.Connect(add.get_output_port(), interp.get_input_port())
    builder.Connect(interp.get_output_port(), plant.get_desired_state_input_port(robot.arm))
    builder.ExportInput(noise.get_input_port(), "arm.position_commanded")
    builder.ConnectInput("arm.position_commanded", add.get_input_port(0))

    # --- the true arm's servo integral action (gravity feed-forward from the true model)
    true_copy = MultibodyPlant(0.0)
    if from_directives or board is not None:
        from .model_export import load_cell

        load_cell(folder, true_copy, only=("arm", "tool"))
    else:
        add_arm_and_tool(true_copy, truth.dh_true, name="arm", tool_errors_m=truth.tool_errors_m)
    true_copy.Finalize()
    grav = builder.AddNamedSystem("arm.gravity_compensation", make_gravity_compensation(true_copy))
    # plant state is [arm q(6), slide q(1), arm v(6), slide v(1)] in model order
    if board is None:
        builder.Connect(plant.get_state_output_port(), grav.get_input_port())
    else:                        # the plant state holds the board's coordinates too
        from .board_plant import arm_state_selector

        sel = builder.AddNamedSystem("arm.state_selector", arm_state_selector(plant))
        builder.Connect(plant.get_state_output_port(), sel.get_input_port())
        builder.Connect(sel.get_output_port(), grav.get_input_port())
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

    # --- camera: RgbdSensor from the scenario's CameraConfig + image formation model. The
    # camera body B sits at X_PB in its base frame P (a tool frame, by default the drawing's
    # camera_optical mount with its true mounting error); the colour sensor at X_BC in B.
    tool_body = plant.GetBodyByName("tool_flange", robot.tool)
    tool_fid = render_poses.frame_id(plant.GetBodyFrameIdOrThrow(tool_body.index()))   # in the render graph
    intrinsics = camera_intrinsics(scenario)
    color_cam, depth_cam = scenario.camera.MakeCameras()
    P = plant.GetFrameByName(scenario.camera.X_PB.base_frame)
    X_TB = plant.CalcRelativeTransform(plant.CreateDefaultContext(), tool_body.body_frame(), P) @ truth.X_PB_camera
    X_TC = X_TB @ color_cam.core().sensor_pose_in_camera_body()
    rgbd = builder.AddNamedSystem("camera.sensor", RgbdSensor(tool_fid, X_TB, color_cam, depth_cam))
    builder.Connect(render_graph.get_query_output_port(), rgbd.query_object_input_port())
    dropped = [f.index for f in scenario.faults if f.kind == "dropped_frame"]
    cam = builder.AddNamedSystem("camera.model", CameraModel(scenario.camera.width, scenario.camera.height,
                                                             scenario.camera_noise, scenario.random_seed, dropped,
                                                             intrinsics=intrinsics, fps=scenario.camera.fps,
                                                             render=(color_cam, tool_fid, X_TB)))
    builder.Connect(rgbd.color_image_output_port(), cam.get_input_port(0))
    builder.Connect(render_graph.get_query_output_port(), cam.GetInputPort("query_object"))
    builder.ExportInput(cam.get_input_port(1), "camera.trigger")
    builder.ExportInput(cam.GetInputPort("roi"), "camera.roi_commanded")     # optional: full frame
    builder.ExportOutput(cam.GetOutputPort("rgb_image"), "camera.rgb_image")
    builder.ExportOutput(cam.GetOutputPort("frame_number"), "camera.frame_number")
    builder.ExportOutput(cam.GetOutputPort("roi"), "camera.roi")
    builder.ExportOutput(rgbd.color_image_output_port(), "sim.camera_rgb_clean")
    if scenario.camera.depth:
        builder.ExportOutput(rgbd.depth_image_32F_output_port(), "camera.depth_image_32F")
    if scenario.camera.label:
        builder.ExportOutput(rgbd.label_image_output_port(), "camera.label_image")

    # --- laser: a single-beam depth render along the beam axis; it ranges on whatever the
    # beam hits (plate, bore floor, fixture, coupon, table), within the sensor's range
    depth_cam = _beam_camera(renderer)
    beam = builder.AddNamedSystem("laser.beam", RgbdSensor(tool_fid, RigidTransform(LASER_OFFSET + truth.tool_errors_m["laser_beam"]),
                                                            ColorRenderCamera(depth_cam.core(), False), depth_cam))
    builder.Connect(render_graph.get_query_output_port(), beam.query_object_input_port())
    dropouts = [f.index for f in scenario.faults if f.kind == "laser_dropout"]
    laser = builder.AddNamedSystem("laser.sensor", LaserRangeSensor(scenario.laser.min_range_m, scenario.laser.max_range_m,
                                                                     scenario.laser.noise_sigma_mm * 1e-3, scenario.laser.no_return,
                                                                     scenario.random_seed, dropouts))
    builder.Connect(beam.depth_image_32F_output_port(), laser.GetInputPort("depth_image"))
    builder.ExportInput(laser.GetInputPort("trigger"), "laser.trigger")
    builder.ExportOutput(laser.get_output_port(), "laser.distance")

    # --- the screw-locking device: process model and the truth it needs (what the bit is over)
    from models.end_effector import tool_frame_offsets
    from .screwdriver_process import ScrewdriverProcess
    from .truth import BitTruth

    X_TD = tool_frame_offsets(truth.tool_errors_m)["driver_axis"]
    hole_ids = [h.id for h in truth.panel.holes if h.id in truth.drilled]
    bit_args = ({k: truth.hole_xyz_W[k] for k in hole_ids}, {h.id: h.size for h in truth.panel.holes}, truth.faults,
                coupon, SLIDE_STROKE)
    if board is None:
        bit = builder.AddNamedSystem("sim.bit_truth", BitTruth(*bit_args))
    else:
        from .board_plant import make_board_bit_truth

        bit = make_board_bit_truth(builder, plant, board, truth, bit_args)
    bit_pose = builder.AddNamedSystem("sim.bit_pose", BodyFramePose(int(tool_body.index()), RigidTransform(X_TD)))
    builder.Connect(plant.get_body_poses_output_port(), bit_pose.get_input_port())
    builder.Connect(bit_pose.get_output_port(), bit.GetInputPort("driver_pose"))
    builder.Connect(sdemux.get_output_port(0), bit.GetInputPort("slide_position"))
    process = builder.AddNamedSystem("driver.process", ScrewdriverProcess(seed=scenario.random_seed))
    builder.Connect(bit.GetOutputPort("lateral_error_mm"), process.GetInputPort("lateral_error_mm"))
    builder.Connect(bit.GetOutputPort("screw_case"), process.GetInputPort("screw_case"))
    builder.Connect(process.GetOutputPort("status"), bit.GetInputPort("process_status"))
    builder.ExportInput(process.GetInputPort("spindle_command"), "driver.spindle_command")
    for port in ("torque_Nm", "angle_deg", "controller_step"):
        builder.ExportOutput(process.GetOutputPort(port), f"driver.{port}")
    done = builder.AddNamedSystem("driver.done_signal", NutrunnerDone())
    builder.Connect(process.GetOutputPort("status"), done.get_input_port())
    builder.ExportOutput(done.get_output_port(), "driver.done")
    builder.ExportOutput(process.GetOutputPort("status"), "sim.process_status")
    builder.ExportOutput(bit.GetOutputPort("bit_hole"), "sim.bit_hole")
    builder.ExportOutput(bit.GetOutputPort("lateral_error_mm"), "sim.lateral_error_mm")
    builder.ExportOutput(bit.GetOutputPort("marks"), "sim.marks")
    if board is not None:        # the board's friction and the screwdriver's wrench on it; sim.board_pose
        from .board_plant import connect_loose_board

        connect_loose_board(builder, plant, board, truth, bit, process, sdemux.get_output_port(0), scenario.plant_config.time_step)
    # marks pressed on the coupon appear in later camera frames
    pose = builder.AddNamedSystem("camera.true_pose", BodyFramePose(int(tool_body.index()), X_TC))
    builder.Connect(plant.get_body_poses_output_port(), pose.get_input_port())
    builder.Connect(pose.get_output_port(), cam.GetInputPort("camera_pose"))
    builder.ExportOutput(pose.get_output_port(), "sim.camera_pose")
    builder.Connect(bit.GetOutputPort("marks"), cam.GetInputPort("decals"))

    # --- simulation-only truth
    builder.ExportOutput(plant.get_state_output_port(), "sim.plant_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "sim.body_poses")
    builder.ExportOutput(render_graph.get_query_output_port(), "sim.query_object")   # the scene the cameras see

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration, publish_period=0.05, prefix="cell"))
    diagram = builder.Build()
    diagram.set_name("screwcell_station")
    return diagram


class NutrunnerDone(LeafSystem):
    """The nutrunner's own "cycle complete" signal (1.0 once it has shut off), from its status.
    The status also carries the true outcome; only this flag goes to the controller."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractInputPort("status", AbstractValue.Make(object()))
        self.DeclareVectorOutputPort("done", 1, self._calc)

    def _calc(self, context, out):
        st = self.get_input_port().Eval(context)
        out.SetAtIndex(0, 1.0 if getattr(st, "finished", False) else 0.0)


class BodyFramePose(LeafSystem):
    """World pose of a frame fixed on a body, from the plant's body poses."""

    def __init__(self, body_index: int, X_BF: RigidTransform):
        super().__init__()
        self._i = body_index
        self._X_BF = X_BF
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context, out):
        out.set_value(self.get_input_port().Eval(context)[self._i] @ self._X_BF)


def _beam_camera(renderer: str = "vtk") -> DepthRenderCamera:
    n = LASER_IMAGE_SIZE
    f = (n / 2) / math.tan(LASER_FOV_RAD / 2)
    info = CameraInfo(n, n, f, f, (n - 1) / 2, (n - 1) / 2)
    core = RenderCameraCore(renderer, info, ClippingRange(0.005, 2.0), RigidTransform())
    return DepthRenderCamera(core, DepthRange(0.006, 1.9))


def MakeControllerPlant(scenario: Scenario | None = None) -> MultibodyPlant:
    """The controller's own plant: the *nominal* arm and tool only (what it believes)."""
    plant = MultibodyPlant(0.0)
    add_arm_and_tool(plant, UR5E_DH, name="arm")
    plant.Finalize()
    return plant
