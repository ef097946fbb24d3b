"""The plant's time step is chosen for what the cell needs: where the arm comes to rest, how
long it takes to settle into the controller's "in position and still" window (that is cycle
time), and its tracking along a move. SAP solves the actuators' PD gains implicitly, so a
larger step stays stable -- but implicit Euler damps the PD's slow mode by ln(1 + l h)/(l h)
and the held set-point lags a step, so the motion is not the same. Measured against a 1 ms
reference (this move, max joint lag as mm at the 0.7 m lever; settle after the trajectory):

    step    lag J1 / J6 mm   settle s
    1 ms    1.08 / 2.81      0.16
    2 ms    1.33 / 4.34      0.18   <- the cell's (a UR joint servo runs at 500 Hz too)
    4 ms    1.91 / 7.44      0.18
    10 ms   3.83 / 16.9      0.26   (+0.08 s a move: +5 % cycle time on `fast`)

The cell keeps 2 ms: the rest pose is exact at any step (gravity feed-forward + implicit PD),
but settling, and so the simulated cycle time, is within one controller tick of the fine step
only up to 4 ms. This test holds the cell's step to that.
"""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from cell.scenario import load_scenario
from cell.station import MakeCellStation, REPEATABILITY_LEVER_M
from planning.moves import plan_move

Q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
Q1 = Q0 + np.array([0.15, -0.1, 0.12, 0.08, -0.1, 0.6])   # a photo-to-photo size move, J6 included


def _move(time_step):
    sc = load_scenario("fast")
    sc.arm_errors.repeatability_mm = 0.0          # the same set-point in both runs
    sc.plant_config.time_step = time_step
    traj, duration = plan_move(Q0, Q1)
    b = DiagramBuilder()
    station = b.AddSystem(MakeCellStation(sc))
    src = b.AddSystem(TrajectorySource(traj))
    b.Connect(src.get_output_port(), station.GetInputPort("arm.position_commanded"))
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    sctx = station.GetMyContextFromRoot(ctx)
    for name, v in (("slide.extend", [0.0]), ("laser.trigger", [0.0]), ("driver.spindle_command", [0.0]), ("camera.trigger", [0.0])):
        station.GetInputPort(name).FixValue(sctx, v)
    plant = station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyContextFromRoot(ctx), plant.GetModelInstanceByName("arm"), Q0)
    ts = np.arange(0.02, duration + 0.6, 0.02)      # the controller's 50 Hz view
    q, v = [], []
    for t in ts:
        sim.AdvanceTo(t)
        q.append(station.GetOutputPort("arm.position_measured").Eval(sctx).copy())
        v.append(station.GetOutputPort("arm.velocity_estimated").Eval(sctx).copy())
    q_cmd = np.array([traj.value(min(t, duration)).ravel() for t in ts])
    q, v = np.array(q), np.array(v)
    settled = np.flatnonzero((np.abs(q - Q1).max(axis=1) <= 2e-4) & (np.abs(v).max(axis=1) < 2e-4) & (ts > duration))
    return {"track": np.abs(q - q_cmd).max(axis=0), "rest": q[-1], "settle_s": ts[settled[0]] - duration if len(settled) else np.inf}


@pytest.fixture(scope="module")
def reference():
    return _move(0.001)


def test_cell_time_step_tracks_settles_and_rests_as_the_fine_step(reference):
    cell = _move(load_scenario("fast").plant_config.time_step)
    rep_rad = 0.02e-3 / REPEATABILITY_LEVER_M
    # where it rests: exact, whatever the step (far inside the repeatability)
    assert np.abs(cell["rest"] - Q1).max() <= 0.1 * rep_rad and np.abs(reference["rest"] - Q1).max() <= 0.1 * rep_rad
    # settling into the controller's window: within one controller tick (20 ms) of the fine step
    assert abs(cell["settle_s"] - reference["settle_s"]) <= 0.02 + 1e-9, (cell["settle_s"], reference["settle_s"])
    # tracking along the move: the PD's own lag, not a numerical one (at most 1.6x the fine step's)
    assert np.all(cell["track"] <= 1.6 * reference["track"]), (cell["track"], reference["track"])
