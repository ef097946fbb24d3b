"""The cell station: scenarios build and run, ports exist, sensors agree with the truth."""
import math

import cv2
import numpy as np
import pytest

from cell.scenario import load_scenario, scenario_names
from cell.station import MakeCellStation, MakeControllerPlant, camera_intrinsics, project_to_pixel, sample_truth
from models.end_effector import WORKING_DISTANCE
from station_helpers import settle, tool_down_ik

INPUTS = {"arm.position_commanded", "slide.extend", "camera.trigger", "laser.trigger", "driver.spindle_command"}
OUTPUTS = {"arm.position_measured", "arm.velocity_estimated", "slide.position", "camera.rgb_image",
           "laser.distance", "driver.torque_Nm", "driver.angle_deg", "driver.controller_step", "driver.done",
           "sim.plant_state", "sim.body_poses", "sim.query_object", "sim.camera_rgb_clean", "sim.process_status",
           "sim.bit_hole", "sim.lateral_error_mm", "sim.marks"}


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_builds_and_smoke_runs(name):
    scenario = load_scenario(name)
    station = MakeCellStation(scenario)
    assert station.get_name() == "screwcell_station"
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert INPUTS <= inputs and OUTPUTS <= outputs
    for port in inputs | outputs:  # every port is <instance>.<signal>
        assert "." in port
    for sub in ("plant", "scene_graph", "camera.sensor", "camera.model", "laser.sensor", "slide.cylinder"):
        station.GetSubsystemByName(sub)
    sim = settle(station, np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]), duration=0.05)
    assert sim.get_context().get_time() == pytest.approx(0.05)


@pytest.fixture(scope="module")
def fast():
    scenario = load_scenario("fast")
    truth = sample_truth(scenario)
    return scenario, truth, MakeCellStation(scenario, truth=truth), MakeControllerPlant()


def _true_frame(station, sim, name):
    plant = station.GetSubsystemByName("plant")
    pctx = plant.GetMyContextFromRoot(sim.get_context())
    return plant.CalcRelativeTransform(pctx, plant.world_frame(), plant.GetFrameByName(name))


def test_rendered_holes_appear_where_intrinsics_and_true_poses_put_them(fast):
    scenario, truth, station, cplant = fast
    R_WF = truth.X_WF_nominal.rotation()
    intr = camera_intrinsics(scenario)
    checked = 0
    for hole in truth.panel.holes[::7]:
        p_W = truth.X_WF_nominal @ (np.array([hole.x_mm, hole.y_mm, 0.0]) * 1e-3)
        q = tool_down_ik(cplant, "camera_optical", p_W + [0, 0, WORKING_DISTANCE], R_WF)
        sim = settle(station, q)
        X_WC = _true_frame(station, sim, "camera_optical")
        img = station.GetOutputPort("sim.camera_rgb_clean").Eval(sim.get_context()).data[:, :, 0].astype(np.uint8)
        for other in truth.panel.holes:
            p_C = X_WC.inverse() @ truth.hole_xyz_W[other.id]
            row, col = project_to_pixel(intr, p_C)
            r_px = intr.focal_x() * other.countersink_mm * 1e-3 / p_C[2] / 2
            if not (r_px + 2 < col < img.shape[1] - r_px - 2 and r_px + 2 < row < img.shape[0] - r_px - 2):
                continue
            # Independent check: centroid of the thresholded hole (chamfer + bore, darker than the
            # face). Its outline is the countersink rim, which lies in the working face, so its
            # centroid is the hole centre's projection; the bore alone is deeper and would shift
            # off-axis (parallax, the paper's Figs. 8-9).
            r0, c0 = int(row - r_px - 3), int(col - r_px - 3)
            win = img[r0:int(row + r_px + 4), c0:int(col + r_px + 4)]
            rr, cc = np.mgrid[0:win.shape[0], 0:win.shape[1]]
            outside = np.hypot(rr + r0 - row, cc + c0 - col) > r_px + 1.5
            face = np.median(win[outside])
            mask = (win < 0.93 * face).astype(np.uint8)  # the chamfer is <= 0.83 of the face up to 30 mm off-axis
            n, lab, stats, cents = cv2.connectedComponentsWithStats(mask)
            k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            c_row, c_col = cents[k][1] + r0, cents[k][0] + c0
            assert math.hypot(c_row - row, c_col - col) < 1.0, (other.id, c_row, row, c_col, col)
            # and the hole's size matches the countersink
            d_px = 2 * math.sqrt(stats[k, cv2.CC_STAT_AREA] / math.pi)
            assert abs(d_px - 2 * r_px) < 1.5
            checked += 1
    assert checked >= 4


def _range_to_plane(X_WL, p0_W, n_W):
    """Distance along the beam (the laser frame's +Z) from its origin to a plane."""
    beam = X_WL.rotation().col(2)
    return float(np.dot(np.asarray(p0_W) - X_WL.translation(), n_W) / np.dot(beam, n_W))


def _mean_reading(station, sim, n=20, first=1):
    readings = []
    for k in range(first, first + n):
        station.GetInputPort("laser.trigger").FixValue(sim.get_mutable_context(), [k])
        readings.append(station.GetOutputPort("laser.distance").Eval(sim.get_context())[0])
    return np.array(readings)


def test_laser_reads_true_distance_on_the_plate(fast):
    scenario, truth, station, cplant = fast
    R_WF = truth.X_WF_nominal.rotation()
    sigma = scenario.laser.noise_sigma_mm * 1e-3
    # on the plate, between holes
    p_W = truth.X_WF_nominal @ np.array([0.050, 0.070, 0.0])
    q = tool_down_ik(cplant, "laser_beam", p_W + [0, 0, 0.16], R_WF)
    sim = settle(station, q)
    X_WL = _true_frame(station, sim, "laser_beam")
    true_range = _range_to_plane(X_WL, truth.X_WF_true.translation(), truth.X_WF_true.rotation().col(2))
    readings = _mean_reading(station, sim, 40)
    assert abs(readings.mean() - true_range) < 3 * sigma / math.sqrt(len(readings)) + 2e-6
    assert 0.5 * sigma < readings.std() < 1.5 * sigma


def test_laser_sees_fixture_coupon_and_table_at_their_heights(fast):
    """Off the plate the beam ranges on what is there: the fixture block's top (the plate's
    underside level, the plate sits on it), the coupon's face (the nominal working height) and
    the table top (world z = 0), each at the height the cell's drawing gives."""
    from cell.station import coupon_layout_F
    from models.robot import FIXTURE_HEIGHT

    scenario, truth, station, cplant = fast
    R_WF = truth.X_WF_nominal.rotation()
    sigma = scenario.laser.noise_sigma_mm * 1e-3
    T = truth.panel.thickness_mm * 1e-3
    n_F = truth.X_WF_true.rotation().col(2)
    coupon = coupon_layout_F(truth.panel)["centre"] * 1e-3 + np.array([0.006, -0.006])   # clear of the marker disc
    cases = {  # aim point (nominal {F}, m) -> (a point of the surface hit, its normal), world
        "fixture": (np.array([0.2, -0.010, 0.0]), truth.X_WF_true @ np.array([0.0, 0.0, -T]), n_F),
        "coupon": (np.r_[coupon, 0.0], truth.X_WF_nominal.translation(), np.array([0.0, 0.0, 1.0])),
        "table": (np.array([0.2, -0.050, 0.0]), np.zeros(3), np.array([0.0, 0.0, 1.0])),
    }
    got = {}
    for name, (aim_F, p0, n) in cases.items():
        q = tool_down_ik(cplant, "laser_beam", truth.X_WF_nominal @ aim_F + [0, 0, 0.16], R_WF)
        sim = settle(station, q)
        want = _range_to_plane(_true_frame(station, sim, "laser_beam"), p0, n)
        r = _mean_reading(station, sim, 10, first=100)
        assert abs(r.mean() - want) < 4 * sigma / math.sqrt(len(r)) + 2e-6, (name, r.mean(), want)
        got[name] = r.mean()
    # and the steps between them are the drawing's: plate thickness, then the fixture height
    assert got["table"] - got["fixture"] == pytest.approx(FIXTURE_HEIGHT, abs=0.2e-3)
    assert got["fixture"] - got["coupon"] == pytest.approx(T, abs=0.5e-3)


def test_laser_gives_no_return_beyond_its_range():
    scenario = load_scenario("fast", text="laser: {max_range_m: 0.175}")
    truth = sample_truth(scenario)
    station = MakeCellStation(scenario, truth=truth)
    cplant = MakeControllerPlant()
    R_WF = truth.X_WF_nominal.rotation()
    for aim_F, expect_return in (((0.05, 0.07), True), ((0.2, -0.05), False)):   # plate at 0.16 m; table at 0.188 m
        p = truth.X_WF_nominal @ np.array([aim_F[0], aim_F[1], 0.0])
        sim = settle(station, tool_down_ik(cplant, "laser_beam", p + [0, 0, 0.16], R_WF))
        r = station.GetOutputPort("laser.distance").Eval(sim.get_context())[0]
        assert (r != scenario.laser.no_return) == expect_return, (aim_F, r)


def test_laser_into_a_bore_reads_its_floor(fast):
    scenario, truth, station, cplant = fast
    hole = max(truth.panel.holes, key=lambda h: h.bore_mm)
    # aim the true beam at the true hole centre: correct the nominal aim by the measured miss
    p_W = truth.hole_xyz_W[hole.id].copy()
    R_WF = truth.X_WF_nominal.rotation()
    aim = p_W.copy()
    for _ in range(3):
        q = tool_down_ik(cplant, "laser_beam", aim + [0, 0, 0.16], R_WF)
        sim = settle(station, q)
        X_WL = _true_frame(station, sim, "laser_beam")
        miss = X_WL.translation()[:2] - p_W[:2]
        aim[:2] -= miss
    assert np.linalg.norm(miss) < 0.2e-3
    # the render mesh's bore floor sits 0.2 mm above the plate's underside (models/plate_mesh.py)
    floor = truth.X_WF_true @ np.array([0.0, 0.0, -(truth.panel.thickness_mm - 0.2) * 1e-3])
    want = _range_to_plane(X_WL, floor, truth.X_WF_true.rotation().col(2))
    r = _mean_reading(station, sim, 10, first=200)
    sigma = scenario.laser.noise_sigma_mm * 1e-3
    assert abs(r.mean() - want) < 4 * sigma / math.sqrt(len(r)) + 2e-6


def test_arm_tracks_a_joint_set_point(fast):
    scenario, truth, station, cplant = fast
    q0 = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    sim = settle(station, q0, duration=0.2)
    q1 = q0 + np.array([0.05, -0.04, 0.03, 0.05, -0.05, 0.1])
    sim = settle(station, q1, duration=1.5, simulator=sim)
    q_meas = station.GetOutputPort("arm.position_measured").Eval(sim.get_context())
    # repeatability scatter is ~1e-5 rad; tracking must be that good once settled
    assert np.max(np.abs(q_meas - q1)) < 1e-4
    settle(station, q1, slide=1.0, duration=0.5, simulator=sim)
    assert station.GetOutputPort("slide.position").Eval(sim.get_context())[0] == pytest.approx(0.03, abs=2e-4)


def test_absolute_error_is_millimetres_and_repeatability_is_microns():
    scenario = load_scenario("default")
    truth = sample_truth(scenario)
    station = MakeCellStation(scenario, truth=truth)
    cplant = MakeControllerPlant()
    R_WF = truth.X_WF_nominal.rotation()
    p_W = truth.X_WF_nominal @ np.array([0.25, 0.1, 0.0]) + [0, 0, WORKING_DISTANCE]
    q = tool_down_ik(cplant, "camera_optical", p_W, R_WF)
    sim = settle(station, q)
    err = np.linalg.norm(_true_frame(station, sim, "camera_optical").translation() - p_W)
    assert 1e-3 <= err <= 5e-3, err
    q_away = q + np.array([0.2, 0.1, -0.1, 0.1, 0.1, 0.1])
    positions = []
    for _ in range(20):
        settle(station, q_away, duration=0.3, simulator=sim)
        settle(station, q, duration=0.8, simulator=sim)
        positions.append(_true_frame(station, sim, "camera_optical").translation())
    positions = np.array(positions)
    scatter = np.linalg.norm(positions - positions.mean(axis=0), axis=1).max()
    assert 1e-7 < scatter <= 0.02e-3, scatter


# ---------------------------------------------------------------------------- CameraConfig honoured
def _clean_frame(scenario, truth, cplant, p_F=(0.05, 0.05)):
    station = MakeCellStation(scenario, truth=truth)
    p_W = truth.X_WF_nominal @ np.array([p_F[0], p_F[1], 0.0]) + [0, 0, WORKING_DISTANCE]
    sim = settle(station, tool_down_ik(cplant, "camera_optical", p_W, truth.X_WF_nominal.rotation()))
    img = station.GetOutputPort("sim.camera_rgb_clean").Eval(sim.get_context()).data
    return station, sim, np.array(img, copy=True)


def test_camera_X_PB_moves_the_image_by_the_pinhole_shift(fast):
    """Shift the camera body 1 mm along its X (image columns) on its mount: every point of the
    plate moves by -f dx / Z pixels, Z the true optical centre's distance to the plate."""
    scenario, truth, station, cplant = fast
    dx = 1.0e-3
    shifted = load_scenario("fast", text=f"camera: {{X_PB: {{translation: [{dx}, 0, 0]}}}}")
    truth_s = sample_truth(shifted)
    assert np.allclose(truth_s.X_PB_camera.translation(), [dx, 0, 0])
    st0, sim0, img0 = _clean_frame(scenario, truth, cplant)
    st1, sim1, img1 = _clean_frame(shifted, truth_s, cplant)
    (shift_col, shift_row), _ = cv2.phaseCorrelate(img0[:, :, 0].astype(np.float32), img1[:, :, 0].astype(np.float32))
    X_WC = _true_frame(st0, sim0, "camera_optical")
    Z = float(np.dot(X_WC.translation() - truth.X_WF_true.translation(), truth.X_WF_true.rotation().col(2)))
    f = camera_intrinsics(scenario).focal_x()
    assert shift_col == pytest.approx(-f * dx / Z, abs=0.3), (shift_col, -f * dx / Z)
    assert abs(shift_row) < 0.3
    # the truth port follows the moved camera: the drawing's frame shifted by dx along its X
    X_cam = st1.GetOutputPort("sim.camera_pose").Eval(sim1.get_context())
    X_mount = _true_frame(st1, sim1, "camera_optical")
    assert np.allclose((X_mount.inverse() @ X_cam).translation(), [dx, 0, 0], atol=1e-9)


def test_camera_clipping_background_and_renderer_name_are_honoured(fast):
    """With the far clipping plane nearer than the plate (0.15 m) the frame shows only the
    background colour, through a renderer registered under the scenario's renderer_name (the
    laser uses it too and still ranges)."""
    scenario, truth, station, cplant = fast
    sc = load_scenario("fast", text="camera: {renderer_name: cell_vtk, clipping_far: 0.12, z_far: 0.11, "
                                    "background: {rgba: [1.0, 0.0, 0.0, 1.0]}}")
    st, sim, img = _clean_frame(sc, sample_truth(sc), cplant)
    assert (img[:, :, 0] == 255).all() and (img[:, :, 1] == 0).all() and (img[:, :, 2] == 0).all()
    assert st.GetSubsystemByName("render_graph").HasRenderer("cell_vtk")
    assert st.GetOutputPort("laser.distance").Eval(sim.get_context())[0] > 0
    # the default far plane sees the plate: a bright aluminium face, no background red
    _, _, img0 = _clean_frame(scenario, truth, cplant)
    assert np.median(img0[:, :, 0]) > 120 and np.median(img0[:, :, 1]) > 120


def test_camera_depth_and_label_ports_on_request(fast):
    scenario, truth, station, cplant = fast
    sc = load_scenario("fast", text="camera: {depth: true, label: true}")
    st, sim, _ = _clean_frame(sc, sample_truth(sc), cplant)
    depth = st.GetOutputPort("camera.depth_image_32F").Eval(sim.get_context()).data
    X_WC = _true_frame(st, sim, "camera_optical")
    sctruth = sample_truth(sc)
    Z = float(np.dot(X_WC.translation() - sctruth.X_WF_true.translation(), sctruth.X_WF_true.rotation().col(2)))
    assert np.median(depth) == pytest.approx(Z, abs=0.5e-3)
    assert st.GetOutputPort("camera.label_image").Eval(sim.get_context()).data.shape[:2] == depth.shape[:2]
    assert not any(station.get_output_port(i).get_name().startswith("camera.depth") for i in range(station.num_output_ports()))


def test_camera_fps_holds_a_trigger_until_the_frame_period_has_passed(fast):
    """camera.fps = 8: a trigger 10 ms after an exposure waits until 125 ms have passed;
    camera.frame_number says which frame rgb_image holds."""
    scenario, truth, station, cplant = fast
    assert scenario.camera.fps == 8.0
    sim = settle(station, np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]), duration=0.2)   # > one frame period
    ctx = sim.get_mutable_context()
    frame_no = station.GetOutputPort("camera.frame_number")
    assert frame_no.Eval(ctx)[0] == 1
    station.GetInputPort("camera.trigger").FixValue(ctx, [2])
    t2 = ctx.get_time()
    sim.AdvanceTo(t2 + 0.010)
    assert frame_no.Eval(ctx)[0] == 2                 # the camera was idle: exposed at once
    station.GetInputPort("camera.trigger").FixValue(ctx, [3])
    t = ctx.get_time()
    while frame_no.Eval(ctx)[0] == 2:
        t = ctx.get_time()
        sim.AdvanceTo(t + 0.001)
    step = scenario.plant_config.time_step
    assert t2 + 1 / 8.0 - step <= ctx.get_time() <= t2 + 1 / 8.0 + 2 * step
    # the image follows the frame number (frame 3's noise, not frame 2's)
    img3 = np.array(station.GetOutputPort("camera.rgb_image").Eval(ctx).data[:, :, 0], copy=True)
    station.GetInputPort("camera.trigger").FixValue(ctx, [4])
    sim.AdvanceTo(ctx.get_time() + 0.004)
    assert frame_no.Eval(ctx)[0] == 3
    assert (np.asarray(station.GetOutputPort("camera.rgb_image").Eval(ctx).data[:, :, 0]) == img3).all()
