"""Hole detection against exactly drawn synthetic frames (perception.synthetic): centre error,
size, completeness flags, robustness conditions, and the ``detect`` CLI."""
import json
import zlib

import cv2
import numpy as np
import pytest

from cell.cli import main
from perception.holes import detect_holes
from perception.synthetic import (FAST_MM_PER_PX, FAST_SHAPE, FULL_MM_PER_PX, FULL_SHAPE, Conditions,
                                  random_layout, render_holes)

HARD = dict(texture_dn=6.0, noise_dn=4.0, ramp=0.4, vignetting=0.3)

CONDITIONS = {
    "clean": Conditions(),
    "ramp40_vignette_noise_texture": Conditions(**HARD),
    "ramp40_other_direction": Conditions(ramp_angle_deg=135.0, texture_angle_deg=30.0, **HARD),
    "dark_chamfer": Conditions(chamfer=95.0, **HARD),
    "very_dark_chamfer": Conditions(chamfer=55.0, **HARD),
    "chamfer_like_surface": Conditions(chamfer=175.0, **HARD),
    "blur": Conditions(blur_px=1.0, **HARD),
    "dim": Conditions(exposure=0.3, **HARD),
    "colour": Conditions(colour=True, **HARD),
}


# Centre error (rms px, max px) measured on exactly these frames (seeds below) at commit cc107af
# (bench helper, issue 14); each test allows 1.5x its own measured
# level, so a regression of more than half the measured error fails. The spec limits
# (<= 0.1 px rms, <= 0.3 px max; docs/perception.md) stay as the outer bound.
MEASURED_FAST = {
    "clean": (0.0067, 0.0124),
    "ramp40_vignette_noise_texture": (0.0089, 0.0170),
    "ramp40_other_direction": (0.0116, 0.0218),
    "dark_chamfer": (0.0376, 0.0639),
    "very_dark_chamfer": (0.0642, 0.1649),
    "chamfer_like_surface": (0.0165, 0.0300),
    "blur": (0.0163, 0.0234),
    "dim": (0.0306, 0.0592),
    "colour": (0.0093, 0.0191),
}
MEASURED_FULL = {"ramp40_vignette_noise_texture": (0.0113, 0.0195), "dark_chamfer": (0.0173, 0.0292)}
MARGIN = 1.5


def _within_measured(errs, measured):
    rms, mx = float(np.sqrt(np.mean(errs ** 2))), float(errs.max())
    assert rms <= min(MARGIN * measured[0], 0.1) and mx <= min(MARGIN * measured[1], 0.3), \
        f"rms {rms:.4f} px, max {mx:.4f} px; measured {measured[0]:.4f} / {measured[1]:.4f} px"


def _score(truth, det):
    """Match truth to detections (nearest within half a bore); centre errors of complete holes."""
    errs, sizes_ok, n_complete = [], 0, 0
    matched = set()
    for t in truth:
        cand = [(np.hypot(h.row_px - t.row_px, h.col_px - t.col_px), i) for i, h in enumerate(det)]
        cand = [c for c in cand if c[0] < 0.5 * t.bore_px]
        if t.complete:
            n_complete += 1
            assert cand, f"missed complete hole {t}"
        if not cand:
            continue
        e, i = min(cand)
        matched.add(i)
        h = det[i]
        if t.complete:
            assert h.complete, (t, h)
            errs.append(e)
            sizes_ok += h.size == t.size
        else:
            assert not h.complete, (t, h)
            assert h.confidence < 0.35
    assert len(matched) == len(det), "false detections"
    return np.array(errs), sizes_ok, n_complete


@pytest.mark.parametrize("name", list(CONDITIONS))
def test_fast_camera_conditions(name):
    cond = CONDITIONS[name]
    cond.seed = zlib.crc32(name.encode()) % 1000
    rng = np.random.default_rng(cond.seed)
    layout = random_layout(rng, FAST_SHAPE, FAST_MM_PER_PX, n=14, border_cut=3)
    img, truth = render_holes(layout, FAST_SHAPE, FAST_MM_PER_PX, cond)
    det = detect_holes(img, mm_per_px=FAST_MM_PER_PX)
    errs, sizes_ok, n = _score(truth, det)
    assert n >= 10
    _within_measured(errs, MEASURED_FAST[name])
    assert sizes_ok == n


@pytest.mark.parametrize("name", ["ramp40_vignette_noise_texture", "dark_chamfer"])
def test_full_camera(name):
    cond = CONDITIONS[name]
    cond.seed = 5
    rng = np.random.default_rng(12)
    layout = random_layout(rng, FULL_SHAPE, FULL_MM_PER_PX, n=10, border_cut=2)
    img, truth = render_holes(layout, FULL_SHAPE, FULL_MM_PER_PX, cond)
    det = detect_holes(img, mm_per_px=FULL_MM_PER_PX)
    errs, sizes_ok, n = _score(truth, det)
    assert n >= 8
    _within_measured(errs, MEASURED_FULL[name])
    assert sizes_ok == n


def test_diameters_and_unknown_scale():
    holes = [(200.3, 250.7, "M2"), (400.1, 600.2, "M5"), (300.0, 420.0, "M3")]
    img, truth = render_holes(holes, FAST_SHAPE, FAST_MM_PER_PX, Conditions(**HARD, seed=2))
    det = detect_holes(img)          # scale guessed from the frame width, no size names
    assert len(det) == 3 and all(h.size is None for h in det)
    for t in truth:
        h = min(det, key=lambda h: np.hypot(h.row_px - t.row_px, h.col_px - t.col_px))
        # measured: centres <= 0.011 px, bore -0.33 %, countersink +0.12 % (1.5x allowed)
        assert np.hypot(h.row_px - t.row_px, h.col_px - t.col_px) < 0.016
        # blur of the measurement level shrinks a radius by ~sigma^2/2r: well under 1 %
        assert h.bore_px == pytest.approx(t.bore_px, rel=0.005)
        assert h.countersink_px == pytest.approx(t.countersink_px, rel=0.002)


def test_border_cut_hole_is_flagged():
    H, W = FAST_SHAPE
    holes = [(H / 2, 10.0, "M4"), (5.0, W / 2, "M3"), (H / 2, W / 2, "M3")]
    img, truth = render_holes(holes, FAST_SHAPE, FAST_MM_PER_PX, Conditions(seed=4))
    det = detect_holes(img, mm_per_px=FAST_MM_PER_PX)
    flags = {(round(h.row_px / 50), round(h.col_px / 50)): h.complete for h in det}
    centre = min(det, key=lambda h: np.hypot(h.row_px - H / 2, h.col_px - W / 2))
    assert centre.complete and centre.confidence > 0.5
    assert sum(not h.complete for h in det) == len(det) - 1, flags


def test_empty_and_black_images():
    img, _ = render_holes([], FAST_SHAPE, FAST_MM_PER_PX, Conditions(**HARD))
    assert detect_holes(img) == []
    assert detect_holes(np.zeros(FAST_SHAPE, np.uint8)) == []
    assert detect_holes(np.full(FAST_SHAPE, 255, np.uint8)) == []


def test_against_hough_on_clean_frame():
    """Peer check: cv2.HoughCircles finds the same bores on a clean frame (to its ~1 px)."""
    holes = [(150.0, 200.0, "M4"), (450.0, 650.0, "M3"), (300.0, 450.0, "M5")]
    img, truth = render_holes(holes, FAST_SHAPE, FAST_MM_PER_PX, Conditions())
    det = detect_holes(img, mm_per_px=FAST_MM_PER_PX)
    circles = cv2.HoughCircles(img, cv2.HOUGH_GRADIENT, dp=1, minDist=40, param1=100, param2=20,
                               minRadius=8, maxRadius=40)[0]
    for h in det:
        c = min(circles, key=lambda c: np.hypot(c[1] - h.bore_row_px, c[0] - h.bore_col_px))
        assert np.hypot(c[1] - h.bore_row_px, c[0] - h.bore_col_px) < 1.5


def test_cli_detect_json(tmp_path, capsys):
    img, truth = render_holes([(300.25, 400.5, "M3"), (100.0, 700.0, "M2")], FAST_SHAPE, FAST_MM_PER_PX,
                              Conditions(seed=9, **HARD))
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), img)
    assert main(["detect", str(path), "--mm-per-px", str(FAST_MM_PER_PX), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["holes"]) == 2
    for h in out["holes"]:
        assert set(h) >= {"row_px", "col_px", "bore_px", "countersink_px", "complete", "size", "confidence"}
    m3 = min(out["holes"], key=lambda h: abs(h["row_px"] - 300.25))
    assert m3["size"] == "M3" and abs(m3["col_px"] - 400.5) < 0.01 and abs(m3["row_px"] - 300.25) < 0.01  # measured 0.0054
    assert main(["detect", str(path)]) == 0
    assert "2 hole(s)" in capsys.readouterr().out


def test_cli_detect_bad_image(tmp_path, capsys):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not an image")
    assert main(["detect", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "broken.png: image:" in err
    assert main(["detect", str(tmp_path / "missing.png")]) == 2
    assert "missing.png: image: no such file" in capsys.readouterr().err
