"""Marker centre finding against exactly drawn synthetic markers."""
import numpy as np
import pytest

from perception.marker import MarkerNotFoundError, find_marker_center
from perception.synthetic import FAST_SHAPE, FULL_SHAPE, Conditions, render_holes, render_marker

HARD = dict(texture_dn=6.0, noise_dn=4.0, ramp=0.4, vignetting=0.3)


# The last value of each case is the worst centre error (px) measured on those two frames at
# commit cc107af; the test allows 1.5x it (the spec limit 0.1 px stays the outer bound).
@pytest.mark.parametrize("shape, mm_per_px, cond, measured_px", [
    (FAST_SHAPE, 0.07, Conditions(seed=1), 0.0046),
    (FAST_SHAPE, 0.07, Conditions(blur_px=1.2, seed=2, **HARD), 0.0166),
    (FAST_SHAPE, 0.07, Conditions(exposure=0.35, seed=3, **HARD), 0.0124),
    (FULL_SHAPE, 0.0175, Conditions(blur_px=2.0, seed=4, **HARD), 0.0363),
    (FULL_SHAPE, 0.07, Conditions(seed=5, colour=True, **HARD), 0.0068),
])
def test_marker_centre_subpixel(shape, mm_per_px, cond, measured_px):
    rng = np.random.default_rng(cond.seed)
    errs = []
    for _ in range(2):
        centre = (rng.uniform(0.25, 0.75) * shape[0], rng.uniform(0.25, 0.75) * shape[1])
        img, truth = render_marker(centre, shape, mm_per_px, cond, square_angle_deg=rng.uniform(0, 90))
        got = find_marker_center(img)
        errs.append(np.hypot(got[0] - truth[0], got[1] - truth[1]))
    assert max(errs) < min(1.5 * measured_px, 0.1), errs


def test_marker_among_holes_and_scale_given():
    cond = Conditions(seed=7, **HARD)
    img, truth = render_marker((300.25, 420.6), FAST_SHAPE, 0.07, cond)
    holes_img, _ = render_holes([(120.0, 150.0, "M5"), (560.0, 760.0, "M4")], FAST_SHAPE, 0.07, cond)
    # paste two holes (away from the marker) into the marker image
    mixed = img.copy()
    mixed[60:180, 90:210] = holes_img[60:180, 90:210]
    mixed[500:620, 700:820] = holes_img[500:620, 700:820]
    for s in (None, 0.07):
        got = find_marker_center(mixed, mm_per_px=s)
        assert np.hypot(got[0] - truth[0], got[1] - truth[1]) < 0.0085   # measured 0.0056 px


def test_no_marker_raises():
    img, _ = render_holes([], FAST_SHAPE, 0.07, Conditions(seed=3, **HARD))
    with pytest.raises(MarkerNotFoundError):
        find_marker_center(img)
    with pytest.raises(MarkerNotFoundError):
        find_marker_center(np.zeros(FAST_SHAPE, np.uint8))


def test_find_dot_center_is_exact_on_a_supersampled_dot_under_a_light_ramp():
    """A pressed mark (0.8 mm dot) drawn at 8x supersampling on a background with a strong
    brightness ramp and noise: the centre must be found to a few hundredths of a pixel."""
    import cv2
    import numpy as np

    from perception.marker import find_dot_center

    rng = np.random.default_rng(3)
    errs = []
    for trial in range(12):
        H, W, S = 120, 140, 8
        r_true, c_true = 60 + rng.uniform(-5, 5), 70 + rng.uniform(-5, 5)
        radius = rng.uniform(5.0, 23.0)
        hi = np.full((H * S, W * S), 255, np.uint8)
        cv2.circle(hi, (int(round(((c_true + 0.5) * S - 0.5) * 16)), int(round(((r_true + 0.5) * S - 0.5) * 16))),
                   int(round(radius * S * 16)), 0, -1,
                   lineType=cv2.LINE_8, shift=4)
        cover = 1.0 - cv2.resize(hi, (W, H), interpolation=cv2.INTER_AREA).astype(float) / 255.0
        rows, cols = np.mgrid[0:H, 0:W]
        bg = 200.0 * (1.0 - 0.004 * cols + 0.002 * rows)          # ~40 % ramp over 100 px
        img = bg * (1 - cover) + 12.0 * cover + rng.normal(0, 1.5, (H, W))
        r, c = find_dot_center(np.clip(img, 0, 255).astype(np.uint8), radius)
        errs.append(np.hypot(r - r_true, c - c_true))
    assert max(errs) < 0.043, errs     # measured 0.028 px at commit cc107af (1.5x)
