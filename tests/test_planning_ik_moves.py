"""IK stops checked by forward kinematics; ruckig moves within their limits; plan_job / CLI."""
import json

import numpy as np
import pytest

from models.arm import UR5E_DH, UR5E_LIMITS, fk_flange
from models.end_effector import WORKING_DISTANCE, tool_frame_offsets
from models.robot import default_plate_pose
from planning.moves import move_duration, plan_move, ruckig_trajectory, sample_trajectory, scurve_time

PLATE = (0.5, 0.2, 0.005)


@pytest.fixture(scope="module")
def solver():
    from planning.ik import StopIk

    return StopIk(plate_size_m=PLATE)


def _tool_pose(q, frame):
    return fk_flange(UR5E_DH, q) @ tool_frame_offsets()[frame]


@pytest.mark.parametrize("point", [(250.0, 100.0), (5.0, 5.0), (495.0, 195.0), (30.0, 180.0)])
def test_camera_and_driver_stops_by_fk(solver, point):
    X = default_plate_pose(*PLATE).GetAsMatrix4()
    cam = solver.camera(point)
    T = _tool_pose(cam.q, "camera_optical")
    goal = X[:3, :3] @ np.array([point[0] * 1e-3, point[1] * 1e-3, WORKING_DISTANCE]) + X[:3, 3]
    np.testing.assert_allclose(T[:3, 3], goal, atol=1e-6)
    # optical axis along -Z_F (perpendicular to the plate), image columns along X_F
    np.testing.assert_allclose(T[:3, 2], -X[:3, 2], atol=1e-6)
    np.testing.assert_allclose(T[:3, 0], X[:3, 0], atol=1e-6)
    drv = solver.driver(point, cam.q)
    Td = _tool_pose(drv.q, "driver_axis")
    goal_d = X[:3, :3] @ np.array([point[0] * 1e-3, point[1] * 1e-3, 0.0]) + X[:3, 3]
    np.testing.assert_allclose(Td[:3, 3], goal_d, atol=1e-6)
    np.testing.assert_allclose(Td[:3, 2], -X[:3, 2], atol=1e-6)
    # camera -> driver over one hole is a half turn of joint 6 alone
    np.testing.assert_allclose(drv.q[:5], cam.q[:5], atol=1e-6)
    assert abs(abs(drv.q[5] - cam.q[5]) - np.pi) < 1e-6
    for r in (cam, drv):
        assert np.all(r.q >= np.array(UR5E_LIMITS.lower)) and np.all(r.q <= np.array(UR5E_LIMITS.upper))
        assert r.clearance_m >= solver.min_clearance_m


def test_clearance_matches_geometry(solver):
    """At a camera stop the lowest robot geometry is the tool block: the flange is 0.21 m above
    the plate and the block spans 0.01-0.11 m along the flange axis, so its bottom is
    0.21 - 0.11 = 0.10 m above the plate."""
    cam = solver.camera((250.0, 100.0))
    assert cam.clearance_m == pytest.approx(0.10, abs=1e-6)


def test_seeded_stops_stay_on_one_branch(solver):
    q = solver.camera((10.0, 10.0)).q
    for x in np.linspace(10, 490, 12):
        c = solver.camera((x, 100.0), q)
        assert np.max(np.abs(c.q[:5] - q[:5])) < 0.6
        q = c.q


def test_unreachable_point_raises(solver):
    from planning.ik import IkError

    with pytest.raises(IkError):
        solver.camera((5000.0, 100.0))


@pytest.mark.parametrize("seed", range(4))
def test_ruckig_move_respects_limits_and_closed_form(seed):
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-2, 2, 6)
    q1 = q0 + rng.normal(0, [0.8, 0.5, 0.5, 1.0, 0.2, 3.0])
    traj = ruckig_trajectory(q0, q1)
    t, q, qd, qdd = sample_trajectory(traj, 0.001)
    v, a = np.array(UR5E_LIMITS.velocity), np.array(UR5E_LIMITS.acceleration)
    j = np.array(UR5E_LIMITS.jerk)
    assert np.all(np.abs(qd) <= v * (1 + 1e-9))
    assert np.all(np.abs(qdd) <= a * (1 + 1e-9))
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(jerk) <= j * (1 + 1e-6) + 1e-6)
    np.testing.assert_allclose(q[0], q0, atol=1e-12)
    np.testing.assert_allclose(q[-1], q1, atol=1e-9)
    np.testing.assert_allclose(qd[[0, -1]], 0, atol=1e-9)
    # the closed-form duration is ruckig's own minimum time
    assert move_duration(q0, q1) == pytest.approx(traj.duration, rel=1e-9)


def test_scurve_hand_cases():
    # v=1, a=2, j=10, d=10: all limits reached: T = d/v + v/a + a/j = 10 + 0.5 + 0.2
    assert scurve_time(10.0, 1.0, 2.0, 10.0) == pytest.approx(10.7)
    # jerk-only profile: d = 2 j t1^3 -> t1 = (d / 2j)^(1/3), T = 4 t1; d=0.02, j=10 -> t1=0.1
    assert scurve_time(0.02, 1.0, 2.0, 10.0) == pytest.approx(0.4)


def test_drake_trajectory_follows_ruckig():
    q0 = np.zeros(6)
    q1 = np.array([0.4, -0.3, 0.2, 1.0, 0.1, -2.0])
    pp, T = plan_move(q0, q1, t0=2.0)
    traj = ruckig_trajectory(q0, q1)
    assert pp.start_time() == pytest.approx(2.0) and pp.end_time() == pytest.approx(2.0 + T)
    for t in np.linspace(0, T, 157):
        np.testing.assert_allclose(pp.value(2.0 + t).ravel(), traj.at_time(t)[0], atol=1e-5)
    v = np.array(UR5E_LIMITS.velocity)
    d = pp.derivative(1)
    for t in np.linspace(0, T, 301):
        assert np.all(np.abs(d.value(2.0 + t).ravel()) <= v * 1.001)


def test_plan_job_and_cli(tmp_path, capsys):
    from cell.cli import main
    from planning.job import plan_job
    from planning.panel_generators import uniform_panel

    panel = uniform_panel(25, seed=3)
    plan = plan_job(panel)
    assert sorted(plan.sequence) == sorted(panel.hole_ids)
    # each photo's holes are screwed together, in photo_order
    pos = {h: k for k, h in enumerate(plan.sequence)}
    start = 0
    for p in plan.photo_order:
        ids = plan.photos[p].hole_ids
        assert sorted(pos[h] for h in ids) == list(range(start, start + len(ids)))
        start += len(ids)
    assert plan.cycle_time_s <= plan.baseline_cycle_time_s
    X = default_plate_pose(*PLATE).GetAsMatrix4()
    for q, ph in zip(plan.photo_q, plan.photos):
        T = _tool_pose(q, "camera_optical")
        goal = X[:3, :3] @ np.array([ph.center_mm[0] * 1e-3, ph.center_mm[1] * 1e-3, WORKING_DISTANCE]) + X[:3, 3]
        np.testing.assert_allclose(T[:3, 3], goal, atol=1e-6)

    yaml_path = tmp_path / "p.yaml"
    lines = [f"    - {{id: {h.id}, x_mm: {h.x_mm}, y_mm: {h.y_mm}, size: {h.size}}}" for h in panel.holes]
    yaml_path.write_text("panel:\n  name: p\n  width_mm: 500\n  height_mm: 200\n  thickness_mm: 5\n  holes:\n"
                         + "\n".join(lines) + "\n")
    png = tmp_path / "p.png"
    rc = main(["plan", str(yaml_path), "--json", "--plot", str(png), "--scenario", "presenter"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("photos", "sequence", "photo_order", "cycle_time_s", "baseline_cycle_time_s",
                "photos_lower_bound", "optimal"):
        assert key in data
    assert all(set(["center_mm", "holes"]) <= set(p) for p in data["photos"])
    assert data["optimal"] and data["photos_lower_bound"] == len(data["photos"])
    assert png.stat().st_size > 1000
    bad = tmp_path / "s.yaml"
    bad.write_text("feeder: {kind: presenter, positions_mm: {M3: [0, -40]}}\n")
    assert main(["plan", str(yaml_path), "--scenario", str(bad)]) == 2
    assert "no feeder" in capsys.readouterr().err
