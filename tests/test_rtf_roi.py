"""Region-of-interest read-out of the cell camera: a window is the full frame's crop, pixel for
pixel (render, gain map, noise field, decals), and reads out faster by the rows it reads.

Independent expectation: the same frame number rendered full-frame and cropped with numpy.
The renderer rasterises triangle edges of a shifted-principal-point window with its own
rounding, so a handful of edge pixels may differ by a few DN (measured: <= 3 DN on <= 20 of
2.5 million pixels at 10 MP); the bound below is that, not a loose one.
"""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from cell.diagram import MakeCellDiagram, start_simulator
from cell.scenario import load_scenario


@pytest.fixture(scope="module")
def cam():
    sc = load_scenario("fast")
    cell = MakeCellDiagram(sc)
    sim = start_simulator(cell)
    ctx = sim.get_mutable_context()
    model = cell.station.GetSubsystemByName("camera.model")
    mctx = model.GetMyMutableContextFromRoot(ctx)
    # decals: a mark in view, so the compositing is checked in window coordinates too
    X_WC = model.GetInputPort("camera_pose").Eval(mctx)
    mark = X_WC @ np.array([0.004, -0.003, 0.2])
    model.GetInputPort("decals").FixValue(mctx, [mark])
    return sc, model, mctx


def _frame(model, mctx, n, roi):
    mctx.SetDiscreteState(np.array([float(n), 0.0, *map(float, roi)]))
    return np.array(model.GetOutputPort("rgb_image").Eval(mctx).data, copy=True)


@pytest.mark.parametrize("roi", [(171, 229, 343, 458), (300, 400, 120, 90), (0, 0, 200, 300), (500, 700, 187, 216)])
def test_window_is_the_full_frame_crop(cam, roi):
    sc, model, mctx = cam
    full = _frame(model, mctx, 3, (0, 0, sc.camera.height, sc.camera.width))
    assert full.shape == (sc.camera.height, sc.camera.width, 4)
    win = _frame(model, mctx, 3, roi)
    r0, c0, nr, nc = roi
    crop = full[r0:r0 + nr, c0:c0 + nc, 0].astype(int)
    assert win.shape == (nr, nc, 4)
    assert crop.std() > 2.0                     # a window with something in it (noise at least)
    d = np.abs(win[:, :, 0].astype(int) - crop)
    assert d.max() <= 4 and np.count_nonzero(d) <= max(3, 1e-4 * d.size), (d.max(), np.count_nonzero(d))
    # another frame number draws other noise: the comparison can fail
    other = _frame(model, mctx, 4, roi)
    assert np.count_nonzero(other[:, :, 0].astype(int) - crop) > 0.2 * d.size


def test_window_clipped_to_the_sensor(cam):
    sc, model, _ = cam
    H, W = sc.camera.height, sc.camera.width
    assert model.window((0, 0, 0, 0)) == (0, 0, H, W)
    assert model.window((H - 10, W - 20, 100, 100)) == (H - 10, W - 20, 10, 20)
    assert model.window((-5, -7, 50, 60)) == (0, 0, 50, 60)


def test_a_window_reads_out_faster_by_its_rows():
    """Rolling read-out: a quarter of the rows, a quarter of the frame period. Run in the
    station with triggers: the second frame comes after the window's period, not the full one."""
    sc = load_scenario("fast")
    sc.camera.fps = 10.0
    from cell.station import MakeCellStation

    station = MakeCellStation(sc)
    sim = Simulator(station)
    ctx = sim.get_mutable_context()
    for name, v in (("arm.position_commanded", np.zeros(6)), ("slide.extend", [0.0]), ("laser.trigger", [0.0]),
                    ("driver.spindle_command", [0.0])):
        station.GetInputPort(name).FixValue(ctx, v)
    H = sc.camera.height
    roi = [10.0, 20.0, H // 4, 300.0]
    station.GetInputPort("camera.roi_commanded").FixValue(ctx, roi)
    station.GetInputPort("camera.trigger").FixValue(ctx, [1.0])
    sim.AdvanceTo(0.004)
    assert station.GetOutputPort("camera.frame_number").Eval(ctx)[0] == 1
    assert list(station.GetOutputPort("camera.roi").Eval(ctx)) == roi
    station.GetInputPort("camera.trigger").FixValue(ctx, [2.0])
    period = 0.1 * (H // 4) / H
    sim.AdvanceTo(period - 0.004)
    assert station.GetOutputPort("camera.frame_number").Eval(ctx)[0] == 1     # still reading out
    sim.AdvanceTo(period + 0.006)
    assert station.GetOutputPort("camera.frame_number").Eval(ctx)[0] == 2     # long before the 0.1 s of a full frame
    img = station.GetOutputPort("camera.rgb_image").Eval(ctx)
    assert (img.height(), img.width()) == (H // 4, 300)
    # a full frame after it: the window's period, then the next full frame waits the full one
    station.GetInputPort("camera.roi_commanded").FixValue(ctx, [0.0, 0.0, 0.0, 0.0])
    station.GetInputPort("camera.trigger").FixValue(ctx, [3.0])
    sim.AdvanceTo(2 * period + 0.01)
    assert station.GetOutputPort("camera.frame_number").Eval(ctx)[0] == 3
    station.GetInputPort("camera.trigger").FixValue(ctx, [4.0])
    sim.AdvanceTo(2 * period + 0.05)
    assert station.GetOutputPort("camera.frame_number").Eval(ctx)[0] == 3
