"""The whole cell: station (the world) + controller + torque observers + scorer, one Diagram.

``MakeCellDiagram`` is what ``screwcell simulate`` runs. The controller side (controller,
observers) sees only the station's hardware ports; the scorer reads the ``sim.`` ports.
"""
from __future__ import annotations

from dataclasses import dataclass

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from .controller import PERIOD_S, CellController
from .program import CellProgram
from .scorer import Scorer
from .station import MakeCellStation, camera_intrinsics, sample_truth


class SpindleGate(LeafSystem):
    """Routes the spindle command to the torque observer of the screw size being tightened."""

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
    visualizer: object = None


def MakeCellDiagram(scenario, meshcat=None, skip_holes=(), saved_calibration=None, templates=None, log=None) -> Cell:
    from planning.moves import plan_move
    from quality.templates import default_synthetic_templates

    from .torque_observer import TorqueCurveObserver

    truth = sample_truth(scenario)
    panel = truth.panel
    sizes = sorted({h.size for h in panel.holes}, key=lambda s: float(s[1:]))
    templates = templates or default_synthetic_templates(tuple(sizes), seed=scenario.random_seed)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeCellStation(scenario, meshcat=meshcat, truth=truth))
    intr = camera_intrinsics(scenario)
    program = CellProgram(scenario, panel, truth.X_WF_nominal, (scenario.camera.height, scenario.camera.width),
                          intr.focal_x(), skip_holes=skip_holes, saved_calibration=saved_calibration, log=log)
    solver = program.solver(truth.X_WF_nominal)
    q_start = solver.camera((panel.width_mm / 2, panel.height_mm / 2)).q
    controller = builder.AddNamedSystem("controller", CellController(
        program.run, q_start, (scenario.camera.width, scenario.camera.height), sizes, plan_move))
    for name in ("arm.position_measured", "arm.velocity_estimated", "camera.rgb_image", "camera.frame_number", "laser.distance", "slide.position", "driver.done"):
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    for name in ("arm.position_commanded", "slide.extend", "camera.trigger", "laser.trigger", "driver.spindle_command"):
        builder.Connect(controller.GetOutputPort(name), station.GetInputPort(name))
    gate = builder.AddNamedSystem("driver.spindle_gate", SpindleGate(sizes))
    builder.Connect(controller.GetOutputPort("driver.spindle_command"), gate.GetInputPort("spindle_command"))
    builder.Connect(controller.GetOutputPort("driver.screw_size"), gate.GetInputPort("screw_size"))
    for s in sizes:
        obs = builder.AddNamedSystem(f"observer.{s}", TorqueCurveObserver(templates[s]))
        builder.Connect(station.GetOutputPort("driver.torque_Nm"), obs.GetInputPort("torque_Nm"))
        builder.Connect(station.GetOutputPort("driver.angle_deg"), obs.GetInputPort("angle_deg"))
        builder.Connect(station.GetOutputPort("driver.controller_step"), obs.GetInputPort("controller_step"))
        builder.Connect(gate.GetOutputPort(f"command.{s}"), obs.GetInputPort("spindle_command"))
        builder.Connect(obs.GetOutputPort("verdict"), controller.GetInputPort(f"verdict.{s}"))
    scorer = builder.AddNamedSystem("sim.scorer", Scorer(truth.X_WF_true, truth.hole_xyz_W, PERIOD_S, intr, program.centre))
    builder.Connect(controller.GetOutputPort("controller.probe"), scorer.GetInputPort("probe"))
    builder.Connect(station.GetOutputPort("sim.camera_pose"), scorer.GetInputPort("camera_pose"))
    builder.Connect(station.GetOutputPort("sim.bit_hole"), scorer.GetInputPort("bit_hole"))
    diagram = builder.Build()
    diagram.set_name("screwcell")
    return Cell(diagram, station, controller, scorer, program, truth)
