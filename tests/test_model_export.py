"""`screwcell model export`: the directives load offline and the parsed cell is the cell."""
import os

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from cell.model_export import DIRECTIVES, load_cell
from cell.scenario import load_scenario
from cell.station import coupon_layout_F, sample_truth
from models.arm import fk_flange
from models.end_effector import tool_frame_offsets


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from cell.cli import main

    out = {}
    for kind in ("nominal", "true"):
        d = tmp_path_factory.mktemp(kind)
        args = ["model", "export", "--out", str(d), "--scenario", "fast"] + (["--true"] if kind == "true" else [])
        assert main(args) == 0
        out[kind] = d
    return out


def _parse(folder):
    before = os.environ.get("DRAKE_ALLOW_NETWORK")
    plant = MultibodyPlant(0.0)
    load_cell(folder, plant)      # package map populated from the folder; nothing remote
    plant.Finalize()
    assert os.environ.get("DRAKE_ALLOW_NETWORK") == before   # the parser's allowance is undone
    return plant


@pytest.mark.parametrize("kind", ["nominal", "true"])
def test_parsed_cell_matches_the_dh_kinematics_and_placement(exported, kind):
    scenario = load_scenario("fast")
    truth = sample_truth(scenario)
    true = kind == "true"
    dh = truth.dh_true if true else truth.dh_nominal
    offsets = tool_frame_offsets(truth.tool_errors_m if true else None)
    X_WF = truth.X_WF_true if true else truth.X_WF_nominal
    folder = exported[kind]
    assert (folder / DIRECTIVES).is_file() and (folder / "package.xml").is_file()
    plant = _parse(folder)
    assert plant.num_positions() == 7 and plant.num_actuators() == 7   # six joints and the slide
    ctx = plant.CreateDefaultContext()
    arm = plant.GetModelInstanceByName("arm")
    rng = np.random.default_rng(17)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        plant.SetPositions(ctx, arm, q)
        T_flange = fk_flange(dh, q)
        X = plant.CalcRelativeTransform(ctx, plant.world_frame(), plant.GetFrameByName("flange", arm))
        assert np.abs(X.GetAsMatrix4() - T_flange).max() < 1e-8
        for name in ("camera_optical", "laser_beam", "driver_axis"):
            X = plant.CalcRelativeTransform(ctx, plant.world_frame(), plant.GetFrameByName(name))
            assert np.abs(X.GetAsMatrix4() - T_flange @ offsets[name]).max() < 1e-8, name
    X_plate = plant.CalcRelativeTransform(ctx, plant.world_frame(), plant.GetFrameByName("plate"))
    assert np.abs(X_plate.GetAsMatrix4() - X_WF.GetAsMatrix4()).max() < 1e-9
    c = plant.CalcRelativeTransform(ctx, plant.world_frame(), plant.GetFrameByName("coupon")).translation()
    assert np.allclose(c, truth.X_WF_nominal @ np.r_[coupon_layout_F(truth.panel)["centre"] * 1e-3, 0.0], atol=1e-9)
    f = plant.CalcRelativeTransform(ctx, plant.world_frame(), plant.GetFrameByName("coupon_far")).translation()
    far_F = np.array([truth.panel.width_mm + 45.0, truth.panel.height_mm / 2])      # x = width + 45 mm, mid height
    assert np.allclose(f, truth.X_WF_nominal @ np.r_[far_F * 1e-3, 0.0], atol=1e-9)
    if not true:   # the nominal cell has no error: its arm is the drawing's
        assert dh == truth.dh_nominal and dh != truth.dh_true


def test_export_refuses_to_overwrite_without_force(exported):
    from cell.cli import main

    assert main(["model", "export", "--out", str(exported["nominal"]), "--scenario", "fast"]) == 2


def test_station_from_directives_is_the_api_built_cell():
    """The station parses the true cell's exported files; built instead with the
    MultibodyPlant API from the same tables, it renders the same frame (to a grey level) and
    puts the camera and the laser at the same place (to the URDF's printed precision)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from cell.station import MakeCellStation, MakeControllerPlant
    from models.end_effector import WORKING_DISTANCE
    from station_helpers import settle, tool_down_ik

    scenario = load_scenario("faults")          # an occluded and a missing hole: covers and fewer bores
    truth = sample_truth(scenario)
    cplant = MakeControllerPlant()
    p = truth.X_WF_nominal @ np.array([0.120, 0.100, 0.0]) + [0, 0, WORKING_DISTANCE]
    q = tool_down_ik(cplant, "camera_optical", p, truth.X_WF_nominal.rotation())
    got = []
    for from_directives in (True, False):
        station = MakeCellStation(scenario, truth=truth, from_directives=from_directives)
        sim = settle(station, q)
        ctx = sim.get_context()
        plant = station.GetSubsystemByName("plant")
        X = plant.CalcRelativeTransform(plant.GetMyContextFromRoot(ctx), plant.world_frame(), plant.GetFrameByName("camera_optical"))
        img = np.array(station.GetOutputPort("sim.camera_rgb_clean").Eval(ctx).data, copy=True).astype(int)
        got.append((img, X.GetAsMatrix4(), station.GetOutputPort("laser.distance").Eval(ctx)[0]))
    (img_d, X_d, r_d), (img_a, X_a, r_a) = got
    assert np.abs(img_d - img_a).max() <= 1 and (img_d != img_a).mean() < 1e-4
    assert np.abs(X_d - X_a).max() < 1e-9
    assert abs(r_d - r_a) < 1e-9
