"""The face's attitude by the laser on the half turn (``servo.attitude: probe``, issue 15,
docs/attitude.md "The half-turn probe, end to end").

- The landing correction by hand: a vertical axis through the pixel's point on a face 150 mm deep,
  the hole's face 2 mm deeper, the pixel's ray 0.06 rad off the optical axis: the bit lands
  2 mm x 0.06 = 0.12 mm short of the hole along X; none over the coupon's own face, whatever the
  axis's tilt.
- The laser's plane: readings answered by a fake laser (the nominal beam at each commanded stop
  to a known tilted face) give that face in the camera frame at the reference stop.
- The field: exact on a quadratic attitude field from 6 holes, linear from 3-5, none from 2 or
  from holes on one line.
- The scenario: ``servo.attitude`` must be none or probe and needs the driver pixel; the stand's
  reference ledge is modelled only with the probe.
- End to end: population cell 1114 (6.1 mm of arm error, `fast`; never tuned on), whose first
  holes were screwed 0.10-0.16 mm off on the driver pixel alone (docs/sweep.md), 2 holes through
  the sweep's runner: both within 0.05 mm, each probed and corrected by 0.1 mm or more.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cell.controller import LaserReading, Move
from cell.steps.attitude import field_at, fit_plane, landing_correction, read_plane
from step_helpers import fast_program


def test_landing_correction_by_hand():
    ref = {"ray": [0.06, 0.0, 1.0], "face": [0.0, 0.0, 0.150], "line": [0.0, 0.0, 1.0]}
    c = landing_correction(ref, np.array([0.0, 0.0, 0.152]))
    np.testing.assert_allclose(c, [0.002 * 0.06, 0.0, 0.0], atol=1e-12)
    tilted = {"ray": [0.03, -0.02, 1.0], "face": [0.02, -0.01, 0.149], "line": [0.05, 0.03, 1.0]}
    np.testing.assert_allclose(landing_correction(tilted, np.array(tilted["face"])), 0.0, atol=1e-12)
    # a deeper face moves the landing along the (tilted) axis: 2 mm x 0.05 against the ray's 2 mm x 0.03
    c = landing_correction({**tilted, "face": [0.0, 0.0, 0.15]}, np.array([0.0, 0.0, 0.152]))
    np.testing.assert_allclose(c[:2], [0.002 * (0.03 - 0.05), 0.002 * (-0.02 - 0.03)], atol=1e-9)


def _drive_with_laser(gen, b, q0, face_point_W, face_normal_W):
    """Run ``gen`` answering each LaserReading with the nominal beam's range at the stop last
    commanded (q0 before any Move) to the plane through ``face_point_W`` with that normal."""
    q = np.asarray(q0, float)
    n = np.asarray(face_normal_W, float) / np.linalg.norm(face_normal_W)
    answer = None
    try:
        while True:
            a = gen.send(answer)
            answer = None
            if isinstance(a, Move):
                q = np.asarray(a.q, float)
            elif isinstance(a, LaserReading):
                T = b.kin.tool_pose_W("laser_beam", q)
                answer = float(n @ (np.asarray(face_point_W) - T[:3, 3]) / (n @ T[:3, 2]))
    except StopIteration as e:
        return e.value


def test_the_laser_plane_is_the_face_seen_from_the_reference_stop():
    b = fast_program()
    q_ref = np.radians([10.0, -100.0, 110.0, -100.0, -90.0, 20.0])
    T_C = b.kin.tool_pose_W("camera_optical", q_ref)
    p_W = T_C[:3, 3] + 0.15 * T_C[:3, 2]                       # a face 150 mm along the optical axis ...
    n_W = -T_C[:3, 2] + np.array([0.03, -0.02, 0.0])           # ... tilted about 2 deg to it
    plane, spots, q_last = _drive_with_laser(read_plane(b, q_ref, (0.0, 90.0, 180.0), "test"), b, q_ref, p_W, n_W)
    # the same plane from the geometry: the face's points in the camera frame, fitted
    R, t = T_C[:3, :3], T_C[:3, 3]
    n_C = R.T @ (n_W / np.linalg.norm(n_W))
    p_C = R.T @ (p_W - t)
    g = -n_C[:2] / n_C[2]
    h = p_C[2] - g @ p_C[:2]
    np.testing.assert_allclose(plane, [g[0], g[1], h], atol=1e-9)
    assert abs(q_last[5] - q_ref[5] - math.pi) < 1e-12 and len(spots) == 3


def test_fit_plane_is_exact_on_three_points():
    P = np.array([[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [-0.01, -0.01, 0.0]])
    P[:, 2] = 0.15 + 0.03 * P[:, 0] - 0.01 * P[:, 1]
    np.testing.assert_allclose(fit_plane(P), [0.03, -0.01, 0.15], atol=1e-12)


def test_the_field_is_quadratic_from_six_holes_linear_from_three_none_below():
    f = lambda x, y: np.array([0.01 + 1e-5 * x - 2e-5 * y, -0.02 + 3e-8 * x * y, 0.15 + 1e-7 * x * x - 4e-6 * y])
    holes = [(25.0, 50.0), (125.0, 50.0), (225.0, 150.0), (325.0, 100.0), (425.0, 150.0), (475.0, 50.0)]
    a, deg = field_at([(p, f(*p)) for p in holes], (300.0, 120.0))
    assert deg == 2
    np.testing.assert_allclose(a, f(300.0, 120.0), atol=1e-12)
    lin = lambda x, y: np.array([1e-5 * x, -2e-5 * y, 0.15 + 1e-6 * (x + y)])
    a, deg = field_at([(p, lin(*p)) for p in holes[:3]], (300.0, 120.0))
    assert deg == 1
    np.testing.assert_allclose(a, lin(300.0, 120.0), atol=1e-12)
    assert field_at([(p, lin(*p)) for p in holes[:2]], (0.0, 0.0)) == (None, None)
    on_a_line = [((x, 100.0), lin(x, 100.0)) for x in (25.0, 125.0, 225.0, 325.0)]
    assert field_at(on_a_line, (300.0, 120.0)) == (None, None)


def test_the_scenario_checks_the_option_and_models_the_ledge_only_with_it():
    from cell.model_export import cell_model_texts
    from cell.scenario import attitude_mode, load_scenario
    from cell.station import sample_truth
    from models.errors import InputError

    with pytest.raises(InputError, match="servo.attitude"):
        load_scenario("fast", text="servo: {attitude: sometimes}")
    with pytest.raises(InputError, match="calibration.offset: pixel"):
        load_scenario("fast", text="servo: {attitude: probe}\ncalibration: {offset: procedure}")
    assert load_scenario("default", text="servo: {attitude: probe}").servo.attitude == "probe"   # process fast too
    # auto (the default): the probe wherever it applies, none where it does not
    assert attitude_mode(load_scenario("fast")) == "probe"
    assert attitude_mode(load_scenario("fast", text="calibration: {offset: procedure}")) == "none"
    assert attitude_mode(load_scenario("unfixtured_fast")) == "none"                 # a loose board
    assert attitude_mode(load_scenario("fast", text="servo: {attitude: none}")) == "none"
    uri = {"plate": "file:///p.obj", "bores": "file:///b.obj"}
    plain = cell_model_texts(sample_truth(load_scenario("fast", text="servo: {attitude: none}")), True, uri)["work.sdf"]
    probe = cell_model_texts(sample_truth(load_scenario("fast", text="servo: {attitude: probe}")), True, uri)["work.sdf"]
    auto = cell_model_texts(sample_truth(load_scenario("fast")), True, uri)["work.sdf"]
    assert "ledge" not in plain and "ledge" in probe and auto == probe


def test_population_cell_1114_probed_on_the_half_turn_within_0p05(tmp_path):
    import json

    from cell import sweep
    from cell.scenario import load_scenario

    base = load_scenario("fast", text="servo: {attitude: probe}")
    cfg = sweep.population_configs(1, 1114, 8.0, (5.0, 2.0))[0]
    out = tmp_path / cfg["name"]
    res = sweep.run_config(base, cfg, out, sweep.working_poses(base), sweep.base_arm_errors(base), 2)
    assert res["error"] is None, res["error"]
    assert res["wrong_hole"] == 0 and (res["ok"], res["planned"]) == (2, 2), res["failure_reasons"]
    assert res["final_error_mm"]["max"] <= 0.05                   # 0.120 / 0.105 mm on the pixel alone
    holes = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    att = [h["attitude"] for h in holes if h.get("type") == "hole"]
    assert [a["source"] for a in att] == ["probe", "probe"]
    assert all(math.hypot(*a["correction_mm"]) >= 0.1 for a in att)


def test_the_nudge_moves_the_driver_by_the_correction_and_nothing_else():
    from cell.steps.attitude import nudge

    b = fast_program()
    b.k.X_WF = b.X_WF_prior
    q = np.radians([10.0, -100.0, 110.0, -100.0, -90.0, 200.0])
    assert np.array_equal(nudge(b, q, "driver_axis", np.zeros(2)), q)          # no correction: the pure half turn
    q2 = nudge(b, q, "driver_axis", np.array([0.12, -0.05]))
    T0, T1 = b.kin.tool_pose_W("driver_axis", q), b.kin.tool_pose_W("driver_axis", q2)
    np.testing.assert_allclose((T1[:3, 3] - T0[:3, 3]) * 1e3, [0.12, -0.05, 0.0], atol=1e-4)   # 0.1 micrometre: the linearisation
    np.testing.assert_allclose(T1[:3, :3], T0[:3, :3], atol=1e-7)
    assert np.abs(q2 - q).max() < 1e-3


def test_a_spot_off_the_face_is_found_and_left_out():
    from perception.face_plane import best_triple, plausible

    face = np.array([0.01, -0.02, 0.150])
    xy = np.array([[-0.055, -0.035], [0.0, -0.09], [0.055, -0.035], [0.0, 0.02]])
    P = np.c_[xy, face[2] + xy @ face[:2]]
    P[1, 2] += 0.006                                       # this spot fell off the plate's edge onto the fixture
    assert plausible(fit_plane(P[:3]), face) is not None   # the three read first: a plane tilted by degrees
    plane, idx = best_triple(P, face)
    assert 1 not in idx
    np.testing.assert_allclose(plane, face, atol=1e-12)


def test_the_consensus_plane_leaves_out_countersinks_and_refuses_two_faces():
    from perception.face_plane import consensus_plane

    face = np.array([0.004, -0.006, 0.150])
    t = np.radians(np.arange(0.0, 181.0, 15.0))
    xy = np.c_[0.055 * np.cos(t) - 0.035, 0.055 * np.sin(t)]          # a half turn's spots, 55 mm about the flange
    P = np.c_[xy, face[2] + xy @ face[:2]]
    rng = np.random.default_rng(3)
    P[:, 2] += rng.normal(0.0, 0.035e-3, len(P))                      # the laser's noise
    deep = [2, 3, 9]
    P[deep, 2] += [0.4e-3, 1.1e-3, 6.0e-3]                            # two countersinks and a bore
    plane, idx = consensus_plane(P, face)
    assert sorted(set(range(len(P))) - set(idx)) == deep
    good = np.delete(P, deep, axis=0)
    depth_err = np.abs(good[:, 2] - (plane[2] + good[:, :2] @ plane[:2])).max()
    assert depth_err < 0.1e-3                                         # the face within the noise at its own spots
    assert consensus_plane(P[[0, 1, 4, 5]], face)[0] is None          # four readings: one more than a plane needs
    Q = good.copy()
    Q[1::2, 2] += 3e-3                                                # every other spot on a face 3 mm lower
    plane, why = consensus_plane(Q, face)
    assert plane is None and "which is the face" in why
