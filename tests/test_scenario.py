"""Scenario files: base: chains, --scenario-text, typed overrides, paths next to the file, and
one-line errors naming the file and the field."""
import shutil

import pytest

from cell.scenario import Scenario, load_scenario
from models import PANELS_DIR
from models.errors import InputError


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _error(spec, text=None) -> InputError:
    with pytest.raises(InputError) as e:
        load_scenario(str(spec), text=text)
    assert "\n" not in str(e.value)
    return e.value


def test_base_shipped_name_then_override_typed(tmp_path):
    fast = load_scenario("fast")
    s = load_scenario(str(_write(tmp_path / "mine.yaml", "base: fast\nlaser: {noise_sigma_mm: 0.05}\nholes: [P101]\n")))
    assert s.laser.noise_sigma_mm == 0.05 and isinstance(s.laser.noise_sigma_mm, float)
    assert s.camera.width == fast.camera.width == 916           # from the base
    assert s.servo.accept_mm == fast.servo.accept_mm == 0.03    # from the base (= the default since fast took it)
    assert s.laser.max_range_m == fast.laser.max_range_m        # untouched sibling of the override
    assert s.holes == ["P101"] and s.base == ""


def test_base_file_chain_resolves_next_to_each_file(tmp_path, monkeypatch):
    _write(tmp_path / "cells" / "a.yaml", "base: fast\nplate: {max_xy_error_mm: 1.5}\nrandom_seed: 4\n")
    b = _write(tmp_path / "cells" / "deeper" / "b.yaml", "base: ../a.yaml\nrandom_seed: 7\n")
    monkeypatch.chdir(tmp_path)          # neither file is relative to the working directory
    s = load_scenario(str(b))
    assert (s.random_seed, s.plate.max_xy_error_mm, s.camera.width) == (7, 1.5, 916)
    # FILE:NAME as a base, and a named scenario in a file of several with its own base
    _write(tmp_path / "many.yaml", "one: {base: fast, random_seed: 11}\ntwo: {base: many.yaml:one, fov_margin_mm: 2.0}\n")
    s2 = load_scenario(str(tmp_path / "many.yaml") + ":two")
    assert (s2.random_seed, s2.fov_margin_mm, s2.camera.width) == (11, 2.0, 916)


def test_unknown_key_in_an_override_names_the_file_and_field(tmp_path):
    f = _write(tmp_path / "typo.yaml", "base: fast\nservo: {tolerence_mm: 0.01}\n")
    e = _error(f)
    assert e.source == str(f) and e.field == "servo.tolerence_mm" and "unknown" in e.message


def test_bad_values_are_one_line_naming_the_field(tmp_path):
    for text, field in (("laser: {min_range_m: abc}", "laser.min_range_m"),
                        ("laser: {min_range_m: 0.4}", "laser.min_range_m"),
                        ("plate: {nominal_xyz_m: [1, 2]}", "plate.nominal_xyz_m"),
                        ("servo: {accept_mm: -1}", "servo.accept_mm"),
                        ("simulator_config: {integration_scheme: rk9}", "simulator_config.integration_scheme"),
                        ("simulator_config: {max_step_size: 0}", "simulator_config.max_step_size"),
                        ("plant_config: {time_step: 0}", "plant_config.time_step"),
                        ("screwdriver: {feeders: [{size: M7}]}", "screwdriver.feeders[0].size"),
                        ("faults: [{kind: dropped_frame}]", "faults[0].index"),
                        ("faults: [{kind: missing_screw, hole_id: NOPE}]", "faults[0].hole_id")):
        f = _write(tmp_path / "bad.yaml", "base: fast\n" + text + "\n")
        e = _error(f)
        assert e.field == field and str(f) in str(e), (text, str(e))


def test_base_errors_name_the_referring_file(tmp_path):
    f = _write(tmp_path / "s.yaml", "base: no_such_scenario\n")
    e = _error(f)
    assert e.source == str(f) and e.field == "base" and "no_such_scenario" in e.message
    a = _write(tmp_path / "a.yaml", "base: b.yaml\n")
    _write(tmp_path / "b.yaml", "base: a.yaml\n")
    e = _error(a)
    assert e.field == "base" and "loops" in e.message
    e = _error(_write(tmp_path / "m.yaml", "base: fast\nlaser: [1\n"))
    assert "malformed YAML" in e.message


def test_scenario_text_overrides_and_errors():
    s = load_scenario("fast", text="laser: {max_range_m: 0.2}\nservo: {accept_mm: 0.05}")
    assert (s.laser.max_range_m, s.servo.accept_mm, s.camera.width) == (0.2, 0.05, 916)
    assert load_scenario("fast").laser.max_range_m == 0.30      # the base is untouched
    e = _error("fast", text="servo: {bogus: 2}")
    assert e.source == "--scenario-text" and e.field == "servo.bogus"
    e = _error("fast", text="base: default")
    assert e.field == "base"
    # an already-loaded Scenario is accepted (and copied)
    s2 = load_scenario(s, text="random_seed: 5")
    assert (s2.random_seed, s.random_seed, s2.laser.max_range_m) == (5, 1, 0.2)
    assert isinstance(load_scenario("default"), Scenario)       # load_scenario(spec) as before


def test_panel_path_resolves_next_to_the_scenario_file(tmp_path, monkeypatch):
    (tmp_path / "cells").mkdir()
    shutil.copy(PANELS_DIR / "paper_plate.yaml", tmp_path / "cells" / "my_plate.yaml")
    f = _write(tmp_path / "cells" / "s.yaml", "base: fast\npanel: my_plate.yaml\n")
    monkeypatch.chdir(tmp_path)
    s = load_scenario(str(f))
    assert s.panel == str((tmp_path / "cells" / "my_plate.yaml").resolve())
    assert load_scenario("fast").panel == "paper_plate"          # a shipped name stays a name
    e = _error(_write(tmp_path / "cells" / "t.yaml", "panel: missing.yaml\n"))
    assert e.field == "panel" and "next to the scenario file" in e.message
    # a base's relative panel stays relative to the base's file, not to the overriding one
    g = _write(tmp_path / "elsewhere" / "u.yaml", "base: ../cells/s.yaml\nrandom_seed: 3\n")
    assert load_scenario(str(g)).panel == s.panel


@pytest.mark.parametrize("text, field", [
    ("camera: {name: cam2}", "camera.name"),
    ("camera: {output_delay: 0.05}", "camera.output_delay"),
    ("camera: {capture_offset: 0.01}", "camera.capture_offset"),
    ("camera: {show_rgb: true}", "camera.show_rgb"),
    ("camera: {rgb: false}", "camera.rgb"),
    ("camera: {lcm_bus: other}", "camera.lcm_bus"),
    ("camera: {fps: 0}", "camera.fps"),
    ("camera: {X_PB: {base_frame: world}}", "camera.X_PB.base_frame"),
    ("camera: {renderer_class: RenderEngineOptix}", "camera.renderer_class"),
    ("camera: {renderer_class: !RenderEngineGltfClientParams {}}", "camera.renderer_class"),
    ("camera: {center_x: 5000}", "camera.center_x"),
    ("camera: {clipping_near: 0.2, clipping_far: 0.1}", "camera.clipping_near"),
    ("camera: {X_BC: {translation: !UniformVector {min: [0, 0, 0], max: [0.001, 0, 0]}}}", "camera.X_BC"),
])
def test_camera_fields_the_station_cannot_honour_are_refused(text, field):
    e = _error("fast", text=text)
    assert e.field == field, str(e)
    assert "scenarios.yaml:fast" in e.source


def test_stochastic_camera_mount_is_drawn_from_the_seed():
    from cell.station import sample_truth

    text = "camera: {X_PB: {translation: !UniformVector {min: [-0.001, -0.001, 0], max: [0.001, 0.001, 0]}}}"
    a = sample_truth(load_scenario("fast", text=text)).X_PB_camera.translation()
    b = sample_truth(load_scenario("fast", text=text)).X_PB_camera.translation()
    c = sample_truth(load_scenario("fast", text=text + "\nrandom_seed: 2")).X_PB_camera.translation()
    assert (a == b).all() and not (a == c).all()
    assert abs(a[0]) <= 0.001 and abs(a[1]) <= 0.001 and a[2] == 0.0 and abs(a[0]) > 0


def test_cli_flags_parse():
    from cell.cli import build_parser, main

    args = build_parser().parse_args(["simulate", "--scenario", "fast", "--scenario-text", "random_seed: 3", "--out", "x"])
    assert args.scenario_text == "random_seed: 3"
    args = build_parser().parse_args(["model", "export", "--out", "d", "--true", "--scenario", "fast"])
    assert args.true and args.out == "d"
    assert main(["model", "export", "--out", "/nonexistent-dir/x", "--scenario", "fast", "--scenario-text", "laser: {bad: 1}"]) == 2


def test_a_dumped_scenario_loads_back_to_itself(tmp_path):
    from pydrake.common.yaml import yaml_dump_typed

    s = load_scenario("faults", text="camera: {X_PB: {translation: [0.001, 0, 0]}}")
    text = yaml_dump_typed(s)
    back = load_scenario(str(_write(tmp_path / "dump.yaml", text)))
    assert yaml_dump_typed(back) == text


def test_a_loaded_scenario_is_named_by_its_label_not_its_repr():
    """`simulate --scenario S --scenario-text T` hands run_simulation a loaded Scenario; the
    report, run.json and error messages name it by what the user typed, never by its repr."""
    from cell.scenario import load_scenario, scenario_label

    assert scenario_label("fast") == "fast"
    s = load_scenario("fast", text="max_holes: 2")
    assert scenario_label(s) == "scenario"
    s.label = "fast + --scenario-text"
    assert scenario_label(s) == "fast + --scenario-text"
    assert scenario_label(load_scenario(s)) == "fast + --scenario-text"     # a copy keeps it
