"""The whole cell: station (the world) + controller + torque observers + scorer, one Diagram.

``MakeCellDiagram`` is what ``screwcell simulate`` runs. The controller side (controller,
observers, spindle gate) sees only the station's hardware ports and is built from its own
``ControllerConfig`` (``controller_config``: what a cell engineer would enter in the real
controller, derived here from the scenario), never from the Scenario itself, so arm errors,
faults and the seed cannot leak into it. The scorer (``sim.scorer``) alone reads ``sim.`` ports.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from .controller import PERIOD_S, CellController
from .latency import Latency
from .scenario import attitude_mode
from .program import CellProgram
from .scorer import Scorer
from .station import MakeCellStation, camera_intrinsics, sample_truth
from .steps.base import ControllerConfig, FeederConfig

CONTROLLER_SIDE = ("controller", "driver.spindle_gate", "observer.")   # system name prefixes


class SpindleGate(LeafSystem):
    """Routes the spindle command to the torque observer of the screw size being tightened
    (for separate ``TorqueCurveObserver`` systems; the cell uses ``SizedTorqueObservers``)."""

    def __init__(self, sizes):
        super().__init__()
        self._sizes = list(sizes)
        self._cmd = self.DeclareVectorInputPort("spindle_command", 1)
        self._size = self.DeclareAbstractInputPort("screw_size", AbstractValue.Make(""))
        for s in self._sizes:
            self.DeclareVectorOutputPort(f"command.{s}", 1, lambda c, o, s=s: o.SetAtIndex(
                0, self._cmd.Eval(c)[0] if self._size.Eval(c) == s else 0.0))


@dataclass
class Cell:
    diagram: object
    station: object
    controller: CellController
    scorer: Scorer
    program: CellProgram
    truth: object
    config: ControllerConfig = None
    q_start: object = None            # initial arm joint angles (the controller's home pose)
    visualizer: object = None         # set by the run loop when it records
    meshcat: object = None


def controller_config(scenario) -> ControllerConfig:
    """The controller's own configuration, from the scenario's *nominal* fields only: the
    camera's nominal intrinsics and size, the laser's datasheet noise, servo tolerances,
    feeding, calibration modes, the holes to screw and the latency model."""
    intr = camera_intrinsics(scenario)
    sv, sd = scenario.servo, scenario.screwdriver
    return ControllerConfig(
        image_rows=int(scenario.camera.height), image_cols=int(scenario.camera.width), focal_x_px=float(intr.focal_x()),
        laser_noise_sigma_mm=float(scenario.laser.noise_sigma_mm),
        servo_tolerance_mm=sv.tolerance_mm, servo_accept_mm=sv.accept_mm, servo_target_iterations=sv.target_iterations,
        servo_max_iterations=sv.max_iterations, servo_settle_s=sv.settle_s, precise_roi_mm=float(sv.roi_half_mm),
        attitude=attitude_mode(scenario),
        feed=sd.feed, feeders=tuple(FeederConfig(f.size, tuple(f.position_mm)) for f in sd.feeders),
        nine_point=scenario.calibration.nine_point, offset=scenario.calibration.offset,
        fov_margin_mm=scenario.fov_margin_mm, holes=tuple(scenario.holes), max_holes=int(scenario.max_holes),
        latency=copy.deepcopy(getattr(scenario, "latency", None) or Latency()),
        board=copy.deepcopy(getattr(scenario, "board", None)),
        process=scenario.process, sequence=scenario.sequence, slide_speed_m_s=float(sd.slide_speed_m_s),
        camera_fps=float(scenario.camera.fps), repeatability_mm=float(scenario.arm_errors.repeatability_mm))


def start_simulator(cell, simulator_config=None):
    """A Simulator of the cell diagram with the arm at the controller's start pose, the state
    every run, test and bench starts from (``simulator_config`` applied if given); the caller
    adds what it needs (recording, a monitor) and initialises it."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    sim = Simulator(cell.diagram)
    if simulator_config is not None:
        ApplySimulatorConfig(simulator_config, sim)
    ctx = sim.get_mutable_context()
    plant = cell.station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyContextFromRoot(ctx), plant.GetModelInstanceByName("arm"), cell.q_start)
    return sim


def MakeCellDiagram(scenario, meshcat=None, skip_holes=(), saved_calibration=None, templates=None, log=None,
                    steps=None) -> Cell:
    """``steps(program)``, if given, is the generator the controller runs instead of the whole
    program (``program.run``): one step, or a few, against the real station (tests)."""
    from planning.moves import plan_move
    from quality.templates import default_synthetic_templates

    from .torque_observer import SizedTorqueObservers

    truth = sample_truth(scenario)
    panel = truth.panel
    sizes = sorted({h.size for h in panel.holes}, key=lambda s: float(s[1:]))
    templates = templates or default_synthetic_templates(tuple(sizes), seed=scenario.random_seed)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeCellStation(scenario, meshcat=meshcat, truth=truth))
    intr = camera_intrinsics(scenario)
    config = controller_config(scenario)
    program = CellProgram(config, panel, truth.X_WF_nominal, skip_holes=skip_holes, saved_calibration=saved_calibration, log=log)
    q_start = program.home_q()
    controller = builder.AddNamedSystem("controller", CellController(
        (lambda c: steps(program)) if steps is not None else program.run, q_start, (config.image_cols, config.image_rows), sizes, plan_move))
    for name in ("arm.position_measured", "arm.velocity_estimated", "camera.rgb_image", "camera.frame_number", "laser.distance", "slide.position", "driver.done"):
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    for name in ("arm.position_commanded", "slide.extend", "camera.trigger", "laser.trigger", "driver.spindle_command"):
        builder.Connect(controller.GetOutputPort(name), station.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("camera.roi_commanded"), station.GetInputPort("camera.roi_commanded"))
    builder.Connect(station.GetOutputPort("camera.roi"), controller.GetInputPort("camera.roi"))
    # one observer system for every size (the spindle command counts for the size being
    # tightened, as SpindleGate routes it to separate observers)
    obs = builder.AddNamedSystem("observer.torque", SizedTorqueObservers({s: templates[s] for s in sizes}))
    for name in ("torque_Nm", "angle_deg", "controller_step"):
        builder.Connect(station.GetOutputPort(f"driver.{name}"), obs.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("driver.spindle_command"), obs.GetInputPort("spindle_command"))
    builder.Connect(controller.GetOutputPort("driver.screw_size"), obs.GetInputPort("screw_size"))
    for s in sizes:
        builder.Connect(obs.GetOutputPort(f"verdict.{s}"), controller.GetInputPort(f"verdict.{s}"))
    from .board_plant import BoardScorer, is_loose

    loose = is_loose(scenario)
    scorer = builder.AddNamedSystem("sim.scorer", (BoardScorer if loose else Scorer)(
        truth.X_WF_true, truth.hole_xyz_W, PERIOD_S, intr, config.centre_px))
    if loose:                    # the scorer measures against the board where it is now
        builder.Connect(station.GetOutputPort("sim.board_X_WF"), scorer.GetInputPort("plate_X_WF"))
        builder.Connect(station.GetOutputPort("sim.board_pose"), scorer.GetInputPort("board_pose"))
    builder.Connect(station.GetOutputPort("sim.camera_pose"), scorer.GetInputPort("camera_pose"))
    builder.Connect(station.GetOutputPort("sim.bit_hole"), scorer.GetInputPort("bit_hole"))
    builder.Connect(controller.GetOutputPort("camera.trigger"), scorer.GetInputPort("camera_trigger"))
    builder.Connect(controller.GetOutputPort("driver.spindle_command"), scorer.GetInputPort("spindle_command"))
    builder.Connect(controller.GetOutputPort("controller.events"), scorer.GetInputPort("events"))
    builder.ExportOutput(scorer.GetOutputPort("scored_events"), "sim.scored_events")
    builder.ExportOutput(controller.GetOutputPort("controller.events"), "controller.events")
    builder.ExportOutput(controller.GetOutputPort("controller.mode"), "controller.mode")
    diagram = builder.Build()
    diagram.set_name("screwcell")
    return Cell(diagram, station, controller, scorer, program, truth, config, q_start)
