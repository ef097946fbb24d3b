"""Scenario and run-folder input a cell designer may get wrong: each refused in one line naming
the field, before any work and before any record is touched (found by a review of the config
readers; each case below was accepted, or a traceback, before)."""
import sys
from pathlib import Path

import pytest

from cell.cli import main
from cell.scenario import load_scenario
from models.errors import InputError
from models.panel import load_panel

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("text, field", [
    ("random_seed: 1\nrandom_seed: 2", "random_seed"),
    ("servo: {tolerance_mm: 0.01, accept_mm: 0.015}\nservo: {attitude: none}", "servo"),
    ("servo: {tolerance_mm: 0.01, tolerance_mm: 0.02}", "servo.tolerance_mm"),
])
def test_a_key_given_twice_is_refused(text, field):
    # YAML forbids it; the loader kept the last one, dropping the first block of settings
    with pytest.raises(InputError, match="given twice") as e:
        load_scenario("fast", text=text)
    assert e.value.field == field


def test_a_key_given_twice_in_a_scenario_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("base: fast\nlaser: {noise_sigma_mm: 0.05}\nrandom_seed: 3\nlaser: {min_range_m: 0.05}\n")
    with pytest.raises(InputError, match=r"given twice \(lines 2 and 4\)"):
        load_scenario(str(f))


@pytest.mark.parametrize("text", ["holes: '12'", "holes: P205", "holes: {P205: 1, P204: 0}"])
def test_holes_must_be_a_list(text):
    # a string was read character by character ('12' -> holes '1' and '2'), a mapping by its keys
    with pytest.raises(InputError, match="list of hole ids"):
        load_scenario("fast", text=text)


def test_hole_ids_are_text():
    with pytest.raises(InputError, match="in quotes") as e:
        load_scenario("fast", text="holes: [P205, 12]")
    assert e.value.field == "holes[1]"
    assert load_scenario("fast", text="holes: [P205, P204]").holes == ["P205", "P204"]


@pytest.mark.parametrize("text, field", [
    ("latency: {ik_s: -1}", "latency.ik_s"),
    ("latency: {ik_s: .inf}", "latency.ik_s"),           # plan crashed (OverflowError), simulate hung
    ("plant_config: {time_step: .inf}", "plant_config.time_step"),
    ("plant_config: {time_step: 10}", "plant_config.time_step"),
    ("plate: {max_yaw_error_deg: 720}", "plate.max_yaw_error_deg"),
])
def test_values_no_cell_can_have(text, field):
    with pytest.raises(InputError) as e:
        load_scenario("fast", text=text)
    assert e.value.field == field


def test_holes_are_checked_against_the_panel_being_planned():
    dense = ROOT / "models/panels/dense40.yaml"
    first = load_panel(dense).hole_ids[0]
    assert load_scenario("fast", text=f"holes: [{first}]", panel=str(dense)).holes == [first]
    with pytest.raises(InputError, match="no hole 'P205'"):
        load_scenario("fast", text="holes: [P205]", panel=str(dense))


def test_a_scenario_file_not_in_utf8(tmp_path, capsys):
    f = tmp_path / "latin1.yaml"
    f.write_bytes(b"base: fast\n# noise \xb5m\n")
    assert main(["simulate", "--scenario", str(f), "--out", str(tmp_path / "run")]) == 2
    assert "not UTF-8" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_force_moves_nothing_when_the_input_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text("{}")
    assert main(["simulate", "--scenario", "fast", "--out", str(run), "--force",
                 "--scenario-text", "laser: {noise_sigma_mm: oops}"]) == 2
    assert (run / "run.json").exists() and not (tmp_path / "run.1").exists()


def test_resume_takes_no_scenario_flags(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text("{}")
    for extra in (["--scenario", "dense40"], ["--scenario-text", "{"], ["--max-holes", "5"]):
        assert main(["simulate", "--resume", str(run), *extra]) == 2
        assert "--resume continues the run" in capsys.readouterr().err


def test_out_that_cannot_be_created(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["simulate", "--scenario", "fast", "--out", str(blocker / "run")]) == 2
    err = capsys.readouterr().err
    assert "cannot create the run folder" in err and "Traceback" not in err


def test_a_panel_without_holes_is_not_simulated(tmp_path, capsys):
    p = tmp_path / "empty.yaml"
    p.write_text("panel:\n  name: e\n  width_mm: 100\n  height_mm: 80\n  thickness_mm: 5\n  holes: []\n")
    assert main(["simulate", "--scenario", "fast", "--scenario-text", f"panel: {p}", "--out", str(tmp_path / "r")]) == 2
    assert "no holes to screw" in capsys.readouterr().err


def test_plan_max_holes_and_plan_only_flags(capsys):
    panel = str(ROOT / "models/panels/paper_plate.yaml")
    assert main(["plan", panel, "--scenario", "fast", "--max-holes", "-1"]) == 2      # was 29 of 30 holes
    assert "--max-holes" in capsys.readouterr().err
    assert main(["plan", panel, "--scenario-text", "process: paper"]) == 2             # was ignored
    assert "plan-only feeding choice" in capsys.readouterr().err


def test_a_closed_pipe_ends_quietly(monkeypatch):
    # `screwcell ... | head -1`: the verb's print raises BrokenPipeError once the reader is gone;
    # main ends quietly with 141 (128 + SIGPIPE), as Unix tools do, instead of a traceback
    import cell.plan_cli

    def writes_to_a_closed_pipe(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cell.plan_cli, "run", writes_to_a_closed_pipe)
    monkeypatch.setattr(sys, "stdout", open("/dev/null", "w"))
    assert main(["plan", str(ROOT / "models/panels/paper_plate.yaml")]) == 141


@pytest.mark.parametrize("yaml_text, field", [
    ("feeder: {kind: blow, speed: 3}\n", "feeder.speed"),                         # was accepted and ignored
    ("feeder:\n  kind: presenter\n  positions_mm: {M3: [1, 1], m3: [400, 1]}\n", "feeder.positions_mm.m3"),  # last one won
    ("feeder:\n  kind: presenter\n  positions_mm: {M7: [1, 1]}\n", "feeder.positions_mm.M7"),
    ("feeder: {kind: blow}\ncycle: {a: 1}\n", "cycle"),
])
def test_plan_only_feeding_file(tmp_path, capsys, yaml_text, field):
    from planning.cli import _scenario

    f = tmp_path / "feeding.yaml"
    f.write_text(yaml_text)
    with pytest.raises(InputError) as e:
        _scenario(str(f), load_panel(ROOT / "models/panels/paper_plate.yaml"))
    assert e.value.field == field


def test_scenario_file_names(tmp_path):
    multi = tmp_path / "cells.yaml"
    multi.write_text("a: {random_seed: 1}\nb: {random_seed: 2}\n")
    with pytest.raises(InputError, match="several scenarios .*FILE:NAME"):
        load_scenario(str(multi))
    assert load_scenario(f"{multi}:b").random_seed == 2
    upper = tmp_path / "cell.YAML"
    upper.write_text("base: fast\nrandom_seed: 4\n")
    assert load_scenario(str(upper)).random_seed == 4
    for spec, why in ((f"{tmp_path}/nosuch.yaml:fast", "no such scenario file"), (str(tmp_path), "is a folder")):
        with pytest.raises(InputError, match=why):
            load_scenario(spec)


def test_a_camera_too_large_to_hold():
    with pytest.raises(InputError, match="100 MP") as e:
        load_scenario("fast", text="camera: {width: 100000, height: 100000}")
    assert e.value.field == "camera.width"


@pytest.mark.parametrize("argv, flag", [(["--arm-error-mm", "1e9"], "--arm-error-mm"),
                                        (["--plate-error", "1e9:720"], "--plate-error")])
def test_sweep_levels_no_cell_has(tmp_path, capsys, argv, flag):
    assert main(["sweep", *argv, "--out", str(tmp_path / "s")]) == 2
    assert capsys.readouterr().err.startswith(f"screwcell: error: {flag}")
    assert not (tmp_path / "s").exists()


def test_a_plate_below_the_table_top():
    # the face's z below thickness + fixture: the plan's driver stops put the bit into the table
    with pytest.raises(InputError, match="into the table") as e:
        load_scenario("fast", text="plate: {nominal_xyz_m: [-0.62, 0.16, -0.05]}")
    assert e.value.field == "plate.nominal_xyz_m"
    assert load_scenario("fast", text="plate: {nominal_xyz_m: [-0.55, 0.25, 0.028]}").plate.nominal_xyz_m[2] == 0.028


def test_plan_with_the_cell_out_of_reach_is_one_line(tmp_path, capsys):
    far = tmp_path / "far_cell.yaml"
    far.write_text("base: fast\nplate: {nominal_xyz_m: [-0.95, 0.16, 0.028]}\n")
    assert main(["plan", str(ROOT / "models/panels/paper_plate.yaml"), "--scenario", str(far)]) == 2
    err = capsys.readouterr().err
    assert "plate.nominal_xyz_m: reach:" in err and "Traceback" not in err
