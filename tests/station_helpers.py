"""Test-side helpers: a plain Drake IK on the nominal controller plant, and a settled sim."""
import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator

Q_HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


def tool_down_ik(plant, frame_name, p_W, R_WF, q_seed=Q_HOME):
    """Joint angles that put ``frame_name`` at p_W with its Z along -Z_F and X along X_F."""
    ik = InverseKinematics(plant)
    frame = plant.GetFrameByName(frame_name)
    ik.AddPositionConstraint(frame, [0, 0, 0], plant.world_frame(), p_W, p_W)
    ik.AddOrientationConstraint(frame, RotationMatrix(), plant.world_frame(),
                                R_WF @ RotationMatrix.MakeXRotation(np.pi), 0.0)
    prog = ik.get_mutable_prog()
    q = ik.q()
    seed = np.append(q_seed, 0.0)
    prog.AddQuadraticErrorCost(np.eye(7), seed, q)
    prog.AddBoundingBoxConstraint(0, 0, q[6])
    result = Solve(prog, seed)
    assert result.is_success(), "IK failed"
    return result.GetSolution(q)[:6]


def settle(station, q, slide=0.0, duration=0.6, frame=1, reading=1, simulator=None):
    """Command ``q``, start the true arm there, and advance until it has settled."""
    if simulator is None:
        simulator = Simulator(station)
        ctx = simulator.get_mutable_context()
        plant = station.GetSubsystemByName("plant")
        plant.SetPositions(plant.GetMyContextFromRoot(ctx), plant.GetModelInstanceByName("arm"), q)
    ctx = simulator.get_mutable_context()
    station.GetInputPort("arm.position_commanded").FixValue(ctx, q)
    station.GetInputPort("slide.extend").FixValue(ctx, [slide])
    station.GetInputPort("camera.trigger").FixValue(ctx, [frame])
    station.GetInputPort("laser.trigger").FixValue(ctx, [reading])
    station.GetInputPort("driver.spindle_command").FixValue(ctx, [0.0])
    simulator.AdvanceTo(ctx.get_time() + duration)
    return simulator
