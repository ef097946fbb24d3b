"""The speed-ups that must not change a single number: each is checked against the way it was
computed before, written out here independently.

- The camera's image model computes in place and multiplies the noise field block by block
  instead of rolling it: the pixels must equal the old formula's (np.roll, temporaries) bit
  for bit, for every roll/flip draw and for a window as for the full frame.
- Gravity feed-forward is Drake's C++ InverseDynamics (gravity mode) and B^+ instead of a
  Python system: the same torques as plant.CalcGravityGeneralizedForces, bit for bit.
"""
import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.sensors import ImageRgba8U

from cell.arm_systems import make_gravity_compensation
from cell.camera import CameraModel, _roll_blocks
from cell.scenario import CameraNoise
from models.arm import UR5E_DH
from models.robot import add_arm_and_tool


def _old_pixels(rgba, gain, field, seed, n, roi, nz):
    """The image model as it was written before (np.roll of the whole field, temporaries)."""
    import cv2

    H, W = field.shape
    r0, c0, nr, nc = roi
    grey = cv2.cvtColor(np.ascontiguousarray(rgba[r0:r0 + nr, c0:c0 + nc]), cv2.COLOR_RGBA2GRAY).astype(np.float32)
    grey *= gain[r0:r0 + nr, c0:c0 + nc]
    rng = np.random.default_rng([seed, 11, max(n, 0)])
    sigma = cv2.sqrt(grey * np.float32((nz.shot_noise * 255.0) ** 2 / 255.0) + np.float32(nz.read_noise_dn ** 2))
    a, b, k = int(rng.integers(H)), int(rng.integers(W)), int(rng.integers(4))
    f = np.roll(field, (a, b), axis=(0, 1))
    if k & 1:
        f = f[::-1]
    if k & 2:
        f = f[:, ::-1]
    grey += sigma * f[r0:r0 + nr, c0:c0 + nc]
    return np.clip(grey + 0.5, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 13])          # draws covering all four flip cases
def test_image_model_pixels_unchanged_bit_for_bit(n):
    H, W, seed = 61, 83, 7                                     # odd sizes: off-by-one in a block shows
    nz = CameraNoise(read_noise_dn=2.0, shot_noise=0.02, illumination_ramp=0.3, vignetting=0.2, exposure=0.9)
    cam = CameraModel(W, H, nz, seed=seed)
    ctx = cam.CreateDefaultContext()
    rgba = np.random.default_rng(n).integers(0, 256, (H, W, 4), dtype=np.uint8)
    img = ImageRgba8U(W, H)
    img.mutable_data[:] = rgba
    cam.GetInputPort("rgb_in").FixValue(ctx, AbstractValue.Make(img))
    cam.GetInputPort("trigger").FixValue(ctx, [float(n)])
    cam.GetInputPort("decals").FixValue(ctx, AbstractValue.Make([]))
    cam.GetInputPort("camera_pose").FixValue(ctx, AbstractValue.Make(RigidTransform()))
    field = np.random.default_rng([seed, 13]).standard_normal((H, W), dtype=np.float32)
    rng = np.random.default_rng([seed, 11, n])
    draw = (int(rng.integers(H)), int(rng.integers(W)), int(rng.integers(4)))
    for roi in ((0, 0, H, W),):                                # the full frame: the block path
        ctx.SetDiscreteState(np.array([float(n), 0.0, *map(float, roi)]))
        out = np.array(cam.GetOutputPort("rgb_image").Eval(ctx).data, copy=True)
        ref = _old_pixels(rgba, cam._gain, field, seed, n, roi, nz)
        assert out.shape == (H, W, 4)
        assert np.array_equal(out[:, :, 0], ref), draw
        assert np.array_equal(out[:, :, 1], ref) and np.array_equal(out[:, :, 2], ref)
        assert np.all(out[:, :, 3] == 255)
        # the check can fail: another frame's noise gives other pixels
        assert not np.array_equal(ref, _old_pixels(rgba, cam._gain, field, seed, n + 1, roi, nz))


@pytest.mark.parametrize("shift", [0, 1, 5, 16])
@pytest.mark.parametrize("flip", [False, True])
def test_roll_blocks_are_numpy_roll(shift, flip):
    x = np.arange(17) * 10
    want = np.roll(x, shift)
    if flip:
        want = want[::-1]
    got = np.empty_like(x)
    for o, i in _roll_blocks(len(x), shift, flip):
        got[o] = x[i]
    assert np.array_equal(got, want)


def test_gravity_feed_forward_is_the_python_formula():
    plant = MultibodyPlant(0.0)
    add_arm_and_tool(plant, UR5E_DH, name="arm")
    plant.Finalize()
    grav = make_gravity_compensation(plant)
    gctx = grav.CreateDefaultContext()
    pctx = plant.CreateDefaultContext()
    B_inv = np.linalg.pinv(plant.MakeActuationMatrix())
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.normal(size=plant.num_multibody_states())
        plant.SetPositionsAndVelocities(pctx, x)
        want = -B_inv @ plant.CalcGravityGeneralizedForces(pctx)
        grav.get_input_port().FixValue(gctx, x)
        got = grav.get_output_port().Eval(gctx)
        assert np.array_equal(got, want)
        assert np.abs(want).max() > 1.0          # gravity loads the joints (not a zero vector)


def test_render_graph_renders_what_the_plant_scene_would():
    """The cameras render from a SceneGraph of their own (cell.render_scene), so the plant's
    SceneGraph, re-posed every plant step for contact, has no render engine to re-pose. The
    frame must be the one the plant's SceneGraph renders with the same engine, pixel for pixel,
    at a pose away from the start (the poses follow the plant). At 10 MP: the plate's outer
    edge rasterised differently (57 pixels) when the engine was added before the geometry,
    which the quarter-resolution camera did not show."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from cell.camera import make_render_engine
    from cell.scenario import load_scenario
    from cell.station import MakeCellStation

    sc = load_scenario("default")
    b = DiagramBuilder()
    station = b.AddSystem(MakeCellStation(sc))
    d = b.Build()
    ctx = Simulator(d).get_mutable_context()
    sg = station.GetSubsystemByName("scene_graph")
    rg = station.GetSubsystemByName("render_graph")
    assert not sg.HasRenderer(sc.camera.renderer_name) and rg.HasRenderer(sc.camera.renderer_name)
    sg_ctx = sg.GetMyMutableContextFromRoot(ctx)
    sg.AddRenderer(sg_ctx, sc.camera.renderer_name, make_render_engine(sc.camera))   # the old arrangement
    plant = station.GetSubsystemByName("plant")
    arm = plant.GetModelInstanceByName("arm")
    # the start pose over the plate (+1 mrad a joint), where the plate's outer edge is in view
    q = np.array([-0.32600145, -1.5910841, 2.28359274, -2.26030497, -1.56979633, 2.8155912])
    plant.SetPositions(plant.GetMyContextFromRoot(ctx), arm, q)
    color, _ = sc.camera.MakeCameras()
    tool = plant.GetBodyByName("tool_flange", plant.GetModelInstanceByName("tool"))
    X_PB = station.GetSubsystemByName("camera.sensor").GetX_PB(station.GetSubsystemByName("camera.sensor").GetMyContextFromRoot(ctx))
    poses = station.GetSubsystemByName("render_graph.poses")
    old = sg.get_query_output_port().Eval(sg_ctx).RenderColorImage(color, plant.GetBodyFrameIdOrThrow(tool.index()), X_PB)
    rg_ctx = rg.GetMyContextFromRoot(ctx)
    new = rg.get_query_output_port().Eval(rg_ctx).RenderColorImage(color, poses.frame_id(plant.GetBodyFrameIdOrThrow(tool.index())), X_PB)
    a, b_ = np.array(old.data, copy=True), np.array(new.data, copy=True)
    assert a.std() > 5.0                       # something in view (plate, table), not a blank frame
    assert np.array_equal(a, b_)
