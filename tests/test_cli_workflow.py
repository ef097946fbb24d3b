"""A cell engineer's command line (issue 11): the plan as a robot table (checked against the
arm's forward kinematics), plan --scenario, reach errors, run folders as records, simulate
--json / resume / Ctrl-C, output modes, --version and whole-sentence help."""
import argparse
import csv
import json
import os

import numpy as np
import pytest

from cell.cli import build_parser, main
from models.arm import UR5E_DH, fk_flange
from models.end_effector import WORKING_DISTANCE, tool_frame_offsets
from models.robot import default_plate_pose

PANEL = """panel:
  name: p
  width_mm: 500
  height_mm: 200
  thickness_mm: 5
  holes:
    - {id: A, x_mm: 30, y_mm: 40, size: M3}
    - {id: B, x_mm: 60, y_mm: 40, size: M4}
    - {id: C, x_mm: 250, y_mm: 120, size: M2.5}
    - {id: D, x_mm: 420, y_mm: 160, size: M5}
"""


def _umask():
    old = os.umask(0)
    os.umask(old)
    return old


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    panel = d / "p.yaml"
    panel.write_text(PANEL)
    out, table, png = d / "plan.json", d / "plan.csv", d / "plan.png"
    assert main(["plan", str(panel), "--out", str(out), "--csv", str(table), "--plot", str(png)]) == 0
    return panel, json.loads(out.read_text()), out, table, png


def _tool(q_deg, frame):
    return fk_flange(UR5E_DH, np.radians(q_deg)) @ tool_frame_offsets()[frame]


def test_plan_gives_every_hole_joint_values_that_reach_it(planned):
    _, plan, *_ = planned
    X = default_plate_pose(0.5, 0.2, 0.005).GetAsMatrix4()
    assert [r["order"] for r in plan["holes"]] == [1, 2, 3, 4]
    assert [r["hole_id"] for r in plan["holes"]] == plan["sequence"]
    for r in plan["holes"]:
        p_F = np.array([r["x_F_mm"] * 1e-3, r["y_F_mm"] * 1e-3])
        cam = _tool(r["camera_q_deg"], "camera_optical")[:3, 3]
        drv = _tool(r["driver_q_deg"], "driver_axis")[:3, 3]
        np.testing.assert_allclose(cam, X[:3, :3] @ np.r_[p_F, WORKING_DISTANCE] + X[:3, 3], atol=2e-6)
        np.testing.assert_allclose(drv, X[:3, :3] @ np.r_[p_F, 0.0] + X[:3, 3], atol=2e-6)
        assert r["hole_id"] in plan["photos"][r["photo"]]["holes"]
    for s in plan["photo_stops"]:
        c = np.array([s["center_x_F_mm"], s["center_y_F_mm"]]) * 1e-3
        np.testing.assert_allclose(_tool(s["camera_q_deg"], "camera_optical")[:3, 3],
                                   X[:3, :3] @ np.r_[c, WORKING_DISTANCE] + X[:3, 3], atol=2e-6)
        np.testing.assert_allclose(np.radians(s["camera_q_deg"]), plan["photo_q"][s["photo"]], atol=1e-7)
    assert [s["photo"] for s in plan["photo_stops"]] == plan["photo_order"]
    assert plan["photo_q_unit"] == "rad" and plan["joint_names"][0] == "joint1"


def test_plan_csv_is_the_same_table_and_files_are_0644(planned):
    _, plan, out, table, png = planned
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == len(plan["holes"])
    for r, j in zip(rows, plan["holes"]):
        assert r["hole_id"] == j["hole_id"] and int(r["order"]) == j["order"] and int(r["photo"]) == j["photo"]
        assert [float(r[f"camera_q{i}_deg"]) for i in range(1, 7)] == j["camera_q_deg"]
        assert [float(r[f"driver_q{i}_deg"]) for i in range(1, 7)] == j["driver_q_deg"]
    for f in (out, table, png):
        assert f.stat().st_mode & 0o777 == 0o644 & ~_umask()


def test_plan_scenario_uses_the_cells_plate_pose_and_camera(tmp_path, capsys):
    from cell.scenario import load_scenario
    from cell.station import nominal_plate_pose

    panel = tmp_path / "p.yaml"
    panel.write_text(PANEL)
    scen = tmp_path / "cell.yaml"
    scen.write_text(f"panel: {panel}\nplate: {{nominal_xyz_m: [-0.5, 0.2, 0.03], nominal_yaw_deg: -80.0}}\n"
                    "camera: {name: camera, width: 916, height: 687, focal: !FocalLength {x: 2000.0, y: 2000.0}, "
                    "renderer_name: vtk}\nfov_margin_mm: 2.0\n")
    assert main(["plan", "--scenario", str(scen), "--json"]) == 0      # the panel comes from the scenario
    plan = json.loads(capsys.readouterr().out)
    assert plan["fov_mm"] == pytest.approx([916 * 150 / 2000, 687 * 150 / 2000], abs=1e-4)
    assert plan["margin_mm"] == 2.0 and "yaw -80.0 deg" in plan["plate_pose"]
    X = nominal_plate_pose(load_scenario(str(scen))).GetAsMatrix4()
    r = plan["holes"][0]
    np.testing.assert_allclose(_tool(r["driver_q_deg"], "driver_axis")[:3, 3],
                               X[:3, :3] @ np.array([r["x_F_mm"] * 1e-3, r["y_F_mm"] * 1e-3, 0]) + X[:3, 3], atol=2e-6)
    # a shipped scenario by name, with a presenter feeder
    scen2 = tmp_path / "presenter.yaml"
    scen2.write_text(f"panel: {panel}\nscrewdriver: {{feed: presenter, feeders: [{{size: M3, position_mm: [-40, 20]}}, "
                     "{size: M4, position_mm: [-40, 60]}, {size: M2.5, position_mm: [-40, 100]}]}\n")
    assert main(["plan", "--scenario", str(scen2)]) == 2
    assert "presenter.yaml: screwdriver.feeders: no presenter feeder for M5" in capsys.readouterr().err
    assert main(["plan", "--scenario", "fast", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenario"] == "scenario fast"


def test_unreachable_holes_are_named_in_one_line(tmp_path, capsys):
    panel = tmp_path / "huge.yaml"
    panel.write_text("panel: {name: huge, width_mm: 1600, height_mm: 500, thickness_mm: 5, holes: ["
                     "{id: A1, x_mm: 20, y_mm: 20, size: M3}, {id: A2, x_mm: 800, y_mm: 250, size: M3}, "
                     "{id: A3, x_mm: 1580, y_mm: 20, size: M3}, {id: A4, x_mm: 800, y_mm: 20, size: M4}]}\n")
    assert main(["plan", str(panel)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    # the far corners are 0.94 m from the base axis, beyond the UR5e's 0.85 m reach; the others are not
    X = default_plate_pose(1.6, 0.5, 0.005).GetAsMatrix4()
    far = {h: np.hypot(*(X[:2, :2] @ np.array(p) * 1e-3 + X[:2, 3])) for h, p in
           {"A1": (20, 20), "A2": (800, 250), "A3": (1580, 20), "A4": (800, 20)}.items()}
    assert far["A1"] > 0.85 and far["A3"] > 0.85 and far["A2"] < 0.85 and far["A4"] < 0.85
    assert "2 of 4 holes are out of the arm's reach: A1, A3" in err and "corner a at (-0.550, 0.800" in err
    assert main(["plan", str(panel), "--order-only"]) == 2          # the ruckig move cost needs IK too
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "A1, A3" in err


def test_regular_pitch_photos_are_flagged_as_fig1_risk(tmp_path, capsys):
    from planning.panel_generators import grid_panel

    g = grid_panel(20, 3, pitch_mm=10.0, margin_mm=10.0)   # a regular pitch wider than a photo
    lines = [f"    - {{id: {h.id}, x_mm: {h.x_mm}, y_mm: {h.y_mm}, size: {h.size}}}" for h in g.holes]
    panel = tmp_path / "grid.yaml"
    panel.write_text(f"panel:\n  name: grid\n  width_mm: {g.width_mm}\n  height_mm: {g.height_mm}\n  thickness_mm: 5\n"
                     "  holes:\n" + "\n".join(lines) + "\n")
    assert main(["plan", str(panel), "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["fig1_risk_photos"] and all(plan["photos"][k]["ambiguity"] >= 0.999 for k in plan["fig1_risk_photos"])
    assert all(s["fig1_risk"] == (s["ambiguity"] >= 0.999) for s in plan["photo_stops"])
    assert main(["plan", str(panel)]) == 0
    assert "Fig. 1 risk" in capsys.readouterr().out


# ------------------------------------------------------------------------------ simulate CLI

def _fake_run(d, n_logged, scenario="fast", max_holes=2, report=True):
    d.mkdir(parents=True, exist_ok=True)
    (d / "run.json").write_text(json.dumps({"scenario": scenario, "max_holes": max_holes}))
    ids = ["P100", "P101", "P102"][:n_logged]
    (d / "log.jsonl").write_text("".join(json.dumps({"type": "hole", "hole_id": h}) + "\n" for h in ids))
    if report:
        (d / "report.json").write_text(json.dumps({"summary": {"holes_done": n_logged}}))


@pytest.fixture
def fake_sim(monkeypatch):
    calls = []

    def run_simulation(spec, out, **kw):
        calls.append((spec, out, kw))
        if kw.get("_raise"):
            raise kw["_raise"]
        print("summary text")                      # run_simulation prints its summary on stdout
        os.makedirs(out, exist_ok=True)
        open(os.path.join(out, "run.json"), "w").write("{}")
        return {"summary": {"error": None, "ok": 1}, "holes": []}

    import cell.simulate
    monkeypatch.setattr(cell.simulate, "run_simulation", run_simulation)
    return calls


def test_simulate_refuses_a_folder_holding_a_run(tmp_path, capsys, fake_sim):
    run = tmp_path / "run"
    _fake_run(run, 1)
    before = {f: (run / f).read_bytes() for f in ("run.json", "log.jsonl", "report.json")}
    assert main(["simulate", "--scenario", "fast", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resume" in err and "--force" in err
    assert {f: (run / f).read_bytes() for f in before} == before and not fake_sim
    assert main(["simulate", "--scenario", "fast", "-o", str(run), "--force", "--quiet"]) == 0
    moved = tmp_path / "run.1"
    assert {f: (moved / f).read_bytes() for f in before} == before      # moved aside, byte for byte
    assert main(["simulate", "--scenario", "fast", "--output", str(run), "--force", "--quiet"]) == 0
    assert (tmp_path / "run.2" / "run.json").exists() and (tmp_path / "run.1" / "log.jsonl").exists()
    assert len(fake_sim) == 2


def test_resume_of_a_finished_run_has_nothing_to_do(tmp_path, capsys, fake_sim):
    run = tmp_path / "done"
    _fake_run(run, 2, max_holes=2)
    assert main(["simulate", "--resume", str(run)]) == 0
    assert "nothing to do: all 2 holes" in capsys.readouterr().err and not fake_sim
    part = tmp_path / "part"
    _fake_run(part, 1, max_holes=2)
    assert main(["simulate", "--resume", str(part), "--quiet"]) == 0
    assert fake_sim and fake_sim[0][2]["resume"] is True


def test_simulate_json_keeps_stdout_for_the_report(tmp_path, capsys, fake_sim):
    assert main(["simulate", "--scenario", "fast", "--out", str(tmp_path / "r"), "--json", "--quiet"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["summary"]["ok"] == 1 and "summary text" in cap.err


def test_ctrl_c_prints_the_resume_command(tmp_path, capsys, monkeypatch):
    import cell.simulate

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(cell.simulate, "run_simulation", interrupted)
    out = tmp_path / "r"
    assert main(["simulate", "--scenario", "fast", "--out", str(out), "--no-playback"]) == 130
    assert f"screwcell simulate --resume {out} --no-playback" in capsys.readouterr().err


# ------------------------------------------------------------------------------ the command line itself

def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("screwcell 0.")


def _subparsers(parser):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, p in a.choices.items():
                yield name, p
                yield from ((f"{name} {n}", q) for n, q in _subparsers(p))


OWN = ("panel", "panel import", "panel show", "plan", "calibrate", "calibrate nine-point", "calibrate three-point",
       "detect", "simulate")


def test_help_is_whole_sentences_on_every_flag():
    verbs = dict(_subparsers(build_parser()))
    for name in OWN:
        p = verbs[name]
        for a in p._actions:
            if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            assert a.help and a.help[0].isupper() and a.help.rstrip(")").endswith((".", ")")), (name, a.dest, a.help)


@pytest.mark.parametrize("verb", ["panel import", "panel show", "plan", "calibrate nine-point",
                                  "calibrate three-point", "detect", "simulate"])
def test_every_output_spelling_is_accepted(verb):
    p = dict(_subparsers(build_parser()))[verb]
    flags = {s for a in p._actions for s in a.option_strings}
    assert {"-o", "--out", "--output"} <= flags, verb


def test_detect_holes_without_a_countersink(tmp_path, capsys):
    import cv2

    img = np.full((600, 800), 170, np.uint8)
    for c in ((200, 300), (400, 500)):          # plain bores, no chamfer ring
        cv2.circle(img, c, 18, 30, -1, lineType=cv2.LINE_AA)
    path = tmp_path / "bores.png"
    cv2.imwrite(str(path), cv2.GaussianBlur(img, (5, 5), 1.2))
    assert main(["detect", str(path), "--mm-per-px", "0.07"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()[2:]
    assert len(rows) == 2 and all(r.split()[3] == "-" for r in rows)       # countersink column: not measured
    assert main(["detect", str(path), "--mm-per-px", "0.07", "--json"]) == 0
    assert all(h["countersink_px"] is None for h in json.loads(capsys.readouterr().out)["holes"])


def test_a_panel_that_is_not_utf8_is_one_line(tmp_path, capsys):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(PANEL.replace("name: p", "name: Platte \u00e4").encode("latin-1"))
    assert main(["panel", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path}: byte " in err and "not UTF-8" in err
    path.write_bytes(PANEL.replace("name: p", "name: Platte \u00e4").encode("utf-8"))
    assert main(["panel", "check", str(path)]) == 0
    assert "4 holes (M2.5 x1, M3 x1, M4 x1, M5 x1)" in capsys.readouterr().out
