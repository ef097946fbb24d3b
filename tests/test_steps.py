"""The paper's steps one at a time against the real station, and the controller's ports.

The step runs use the ``ideal`` scenario (perfect arm, tool and placement, fast camera): there
the expected results are known by hand -- the three-point frame is the true plate frame, the
nine-point affine is the true camera geometry, the offset corrections are zero -- so each
step is checked against an independent expectation, not against itself.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from cell.controller import Emit, Move
from cell.diagram import CONTROLLER_SIDE, MakeCellDiagram, start_simulator
from cell.scenario import load_scenario


def run_steps(scenario, steps, limit_s=200.0):
    """Simulate the cell with the controller running ``steps(program)``; returns (cell, events)."""
    cell = MakeCellDiagram(scenario, steps=steps)
    sim = start_simulator(cell)
    ctx = sim.get_mutable_context()
    sim.Initialize()
    events = cell.diagram.GetOutputPort("sim.scored_events")
    while not any(e.get("type") == "done" for e in events.Eval(ctx)):
        assert ctx.get_time() < limit_s, "steps did not finish"
        sim.AdvanceTo(ctx.get_time() + 1.0)
    return cell, list(events.Eval(ctx)), ctx.get_time()


def _done(b):
    yield Emit({"type": "done", "compute_s": b.compute_s})


def test_framing_step_finds_the_true_plate_frame_with_an_ideal_arm():
    from cell.steps.framing import three_point_framing

    def steps(b):
        q = b.home_q()
        yield Move(q)
        yield from three_point_framing(b, q)
        yield Emit({"type": "framing", **b.k.framing})
        yield from _done(b)

    cell, events, _ = run_steps(load_scenario("ideal"), steps)
    from cell.report import calibration_figures

    fe = calibration_figures(cell.truth, load_scenario("ideal"), events)["frame_error"]
    # laser noise 0.035 mm on the heights and 0.01 mm edge bisection: a tenth of a mm at most
    assert fe["origin_mm"] <= 0.1 and fe["angle_deg"] <= 0.02, fe


def test_calibration_positioning_and_screwing_steps_meet_their_targets():
    from cell.report import true_affine
    from cell.steps.nine_point import nine_point_calibration
    from cell.steps.offset import offset_calibration
    from cell.steps.positioning import approximate, precise, subarea_photo
    from cell.steps.screwing import screw

    scenario = load_scenario("ideal")
    hole = None

    def steps(b):
        nonlocal hole
        b.k.X_WF = b.X_WF_prior                 # ideal placement: the prior is the true frame
        yield Move(b.home_q())
        yield from nine_point_calibration(b)
        yield from offset_calibration(b)
        yield Emit({"type": "calibration", "affine": b.k.affine.to_json(), "offset_mm": b.k.offset_mm.tolist(),
                    "offset_flipped_mm": b.k.offset_flipped_mm.tolist(), "offset_check_mm": b.k.offset_check_mm,
                    "q": b.k.cal_q_centre.tolist()})
        hole = b.panel.holes[len(b.panel.holes) // 2]
        view = yield from subarea_photo(b, 0, (hole.x_mm + 3.0, hole.y_mm - 2.0))
        rec = {"type": "hole", "id": hole.id, "size": hole.size, "photo": 0, "iterations": [], "precise_iterations": 0}
        target = yield from approximate(b, view, hole, rec)
        q = yield from precise(b, hole, target, rec)
        yield from screw(b, hole, q, rec)
        yield Emit(rec)
        yield from _done(b)

    cell, events, _ = run_steps(scenario, steps)
    cal = next(e for e in events if e["type"] == "calibration")
    A = np.asarray(cal["affine"]["matrix"])[:, :2]
    A_true = true_affine(cell.truth, scenario, cal["q"])
    scale = math.sqrt(abs(np.linalg.det(A)) / abs(np.linalg.det(A_true))) - 1.0
    assert abs(scale) <= 1e-3, scale                                  # nine-point: the true scale
    assert np.abs(A - A_true).max() <= 2e-3 * np.abs(A_true).max()
    # no repeatability scatter here: every corrected press lands on the servo pixel (what is
    # left of the correction is the press itself, the arm giving a few hundredths under the slide)
    assert cal["offset_check_mm"] <= 0.01, cal
    assert np.hypot(*cal["offset_mm"]) <= 0.1 and np.hypot(*cal["offset_flipped_mm"]) <= 0.1, cal
    rec = next(e for e in events if e["type"] == "hole")
    assert rec["approx_error_mm"] <= 0.3                               # the drawing is the truth
    assert rec["result"] == "ok" and rec["truth"]["screwed_hole_id"] == hole.id
    assert rec["truth"]["bit_error_mm"] <= 0.05
    assert all(t is not None and t <= 0.05 for t in rec["truth"]["iterations_true_mm"][-1:])
    # no arm error, no scatter: the half turn carries the camera's centring to the bit unchanged,
    # up to the marks' sub-pixel centres (0.02 px, 0.0014 mm) and the slide's settling. 0.005 mm
    # of slack: the marks once taken in the retraction's kick put 0.01 mm into every driver pixel
    # (docs/sweep.md, "The mark")
    assert rec["truth"]["bit_error_mm"] <= rec["truth"]["iterations_true_mm"][-1] + 0.005, rec["truth"]


def test_compute_takes_the_latency_models_simulated_time():
    """Five IK stops at 0.4 s each hold the program 5 x 0.4 s (each rounded up to the 50 Hz
    controller tick), against the same steps with the IK free."""
    def steps(b):
        b.k.X_WF = b.X_WF_prior
        q = b.home_q()
        for _ in range(5):
            q = yield from b.camera_q((40.0, 30.0), q)
        yield from _done(b)

    times = {}
    for ik_s in (0.0, 0.4):
        sc = load_scenario("fast")
        sc.latency.ik_s = ik_s
        _, events, _ = run_steps(sc, steps, limit_s=10.0)
        done = next(e for e in events if e["type"] == "done")
        times[ik_s] = done["t_emit"]
        assert done["compute_s"] == pytest.approx(5 * ik_s)
    assert 2.0 <= times[0.4] - times[0.0] <= 2.0 + 5 * 0.02 + 1e-9, times


def test_no_sim_output_reaches_the_controller_side():
    cell = MakeCellDiagram(load_scenario("fast"))
    d = cell.diagram
    station_name = cell.station.get_name()
    for (dst, _), (src, out_idx) in d.connection_map().items():
        src_port = src.get_output_port(out_idx).get_name()
        if src.get_name() == station_name and src_port.startswith("sim."):
            assert dst.get_name().startswith("sim."), (src_port, dst.get_name())
        if dst.get_name().startswith(CONTROLLER_SIDE):
            assert not src.get_name().startswith("sim."), (src.get_name(), dst.get_name())
    inputs = {cell.controller.get_input_port(i).get_name() for i in range(cell.controller.num_input_ports())}
    assert inputs == {"arm.position_measured", "arm.velocity_estimated", "camera.rgb_image", "camera.frame_number", "camera.roi", "laser.distance", "slide.position",
                      "driver.done"} | {f"verdict.{s}" for s in {h.size for h in cell.truth.panel.holes}}
    # the program knows only its ControllerConfig: no Scenario (arm errors, faults, seed) in it
    from cell.scenario import ArmErrors, Fault, Scenario

    seen = set()

    def walk(o, depth=0):
        if id(o) in seen or depth > 4:
            return
        seen.add(id(o))
        assert not isinstance(o, (Scenario, ArmErrors, Fault)), type(o)
        for v in (vars(o).values() if hasattr(o, "__dict__") else o.values() if isinstance(o, dict) else
                  o if isinstance(o, (list, tuple)) else ()):
            walk(v, depth + 1)

    walk(cell.program)


def test_offset_shift_moves_the_frame_in_the_plate_plane_and_keeps_its_orientation():
    """The toolbox's in-plane shift (planning's IK) against the nominal DH FK, in both camera
    orientations of the offset move."""
    from cell.station import sample_truth
    from cell.steps.base import Kinematics, flip_j6

    truth = sample_truth(load_scenario("fast"))
    p = truth.panel
    kin = Kinematics((p.width_mm * 1e-3, p.height_mm * 1e-3, p.thickness_mm * 1e-3))
    X = truth.X_WF_nominal
    R_FW = X.inverse().GetAsMatrix4()
    d = np.array([0.41, -0.27])
    for pt in ((20.0, 20.0), (p.width_mm - 25.0, p.height_mm - 15.0)):
        cam_up = kin.solver(X).camera(pt).q
        cam_down = flip_j6(kin.solver(X).solve("camera_optical", *kin.camera_target_for("driver_axis", pt, 0.0)).q)
        for q_cam in (cam_up, cam_down):
            q0 = flip_j6(q_cam)
            q1 = kin.shift_q(q0, "driver_axis", d, X)
            T0, T1 = R_FW @ kin.tool_pose_W("driver_axis", q0), R_FW @ kin.tool_pose_W("driver_axis", q1)
            assert np.allclose((T1[:3, 3] - T0[:3, 3]) * 1e3, [d[0], d[1], 0.0], atol=1e-6)
            assert np.abs(T1[:3, :3] - T0[:3, :3]).max() < 1e-8
            assert abs(q1[5] - q0[5]) < 0.1                      # joint 6 keeps its winding


def test_eta_counts_only_the_holes_not_the_framing(monkeypatch):
    """Framing and calibration take 100 s, then one hole 20 s: 9 holes left -> 180 s (the old
    rate over the whole run said 1080 s). Before the first hole, the plan's prediction (90 s
    simulated for 10 holes) scaled by the run's real-time factor so far."""
    import io

    import cell.printing as printing

    clock = [0.0]
    monkeypatch.setattr(printing.time, "perf_counter", lambda: clock[0])
    p = printing.Progress(10, stream=io.StringIO())
    clock[0] = 100.0
    p.screwing(predicted_sim_s=90.0, sim_t=50.0)
    clock[0] = 110.0                        # 10 s wall for 5 s simulated: factor 2
    assert p.eta(sim_t=55.0) == pytest.approx(90.0 * 2 - 10.0)
    clock[0] = 120.0
    p.update(done=1)
    assert p.eta() == pytest.approx(180.0)


def test_live_view_binds_the_requested_loopback_port():
    import socket

    from cell.playback import loopback_url, open_meshcat

    with socket.socket() as s:       # a free port on the loopback interface
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    meshcat = open_meshcat(port)
    assert meshcat.port() == port and loopback_url(meshcat) == f"http://127.0.0.1:{port}"
    with socket.socket() as s:       # the port is taken ...
        with pytest.raises(OSError):
            s.bind(("127.0.0.1", port))
    tcp = Path("/proc/net/tcp")
    if tcp.exists():                 # ... by a listener on 127.0.0.1, not on every interface
        listening = [line.split()[1] for line in tcp.read_text().splitlines()[1:]
                     if line.split()[3] == "0A" and int(line.split()[1].split(":")[1], 16) == port]
        assert listening == ["0100007F:%04X" % port], listening


def test_steps_import_only_the_base_and_nothing_reads_the_wall_clock():
    """No circle can form: a step imports the base (and its data, config) and never another step; and nothing the
    simulation runs (program, steps, controller, scorer) imports a clock."""
    import ast

    root = Path(__file__).resolve().parents[1] / "cell"
    # the base and its plain data (config: the controller's config and knowledge, re-exported by base)
    steps = {p.stem for p in (root / "steps").glob("*.py")} - {"__init__", "base", "config"}
    for path in [root / "program.py", root / "controller.py", root / "scorer.py", root / "diagram.py"] + sorted((root / "steps").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [(node.module or "")]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                assert name.split(".")[0] not in ("time", "datetime"), (path.name, name)
                if path.parent.name == "steps":
                    assert name.split(".")[-1] not in steps, (path.name, name)


def test_batch_driver_leg_goes_to_the_verified_stop_half_a_turn_on():
    """A batch's driver leg (process fast): joints 1-5 of the hole's verified camera stop, J6
    half a turn on the way the batch's half turn went, the slide started from the top (its
    stroke 0.3667 s less the 0.0733 s to 4 mm clear, by hand), the camera orientation kept;
    each tightening numbered for the scorer. Driven by hand, no simulation."""
    from types import SimpleNamespace

    from cell.controller import Slide, Tighten
    from cell.diagram import controller_config
    from cell.program import CellProgram
    from cell.station import nominal_plate_pose
    from cell.steps.screwing import screw
    from models.panel import load_panel
    from cell.scenario import panel_path

    sc = load_scenario("ideal", text="process: fast")
    b = CellProgram(controller_config(sc), load_panel(panel_path(sc)), nominal_plate_pose(sc))
    b.k.X_WF = b.X_WF_prior
    hole = b.panel.holes[0]
    q_cam = np.asarray(b.home_q(), float)
    b.q, b.orient = q_cam + [0.02, 0, 0, 0, 0, -math.pi], -1      # the driver over the hole before
    rec = {}
    gen = screw(b, hole, q_cam, rec, leg_sign=-1.0)
    acts, result = [], None
    try:
        while True:
            a = gen.send(result)
            acts.append(a)
            result = SimpleNamespace(label="ok", distances={}, curve=None) if isinstance(a, Tighten) else None
    except StopIteration:
        pass
    move = next(a for a in acts if isinstance(a, Move))
    assert move.label == "driver leg" and move.still
    assert np.allclose(move.q[:5], q_cam[:5]) and move.q[5] == pytest.approx(q_cam[5] - math.pi)   # ideal: no offset
    assert move.slide_at_s == pytest.approx(0.03 / 0.1 + 0.1 / 1.5 - (0.1 / 1.5 + (0.004 - 0.01 / 3.0) / 0.1))
    assert b.orient == -1 and rec["tighten_seq"] == 1 and rec["result"] == "ok"
    assert [type(a) for a in acts[-2:]] == [Tighten, Slide]
