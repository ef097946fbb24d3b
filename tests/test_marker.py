"""Marker centre finding against exactly drawn synthetic markers."""
import numpy as np
import pytest

from perception.marker import MarkerNotFoundError, find_marker_center
from perception.synthetic import FAST_SHAPE, FULL_SHAPE, Conditions, render_holes, render_marker

HARD = dict(texture_dn=6.0, noise_dn=4.0, ramp=0.4, vignetting=0.3)


@pytest.mark.parametrize("shape, mm_per_px, cond", [
    (FAST_SHAPE, 0.07, Conditions(seed=1)),
    (FAST_SHAPE, 0.07, Conditions(blur_px=1.2, seed=2, **HARD)),
    (FAST_SHAPE, 0.07, Conditions(exposure=0.35, seed=3, **HARD)),
    (FULL_SHAPE, 0.0175, Conditions(blur_px=2.0, seed=4, **HARD)),
    (FULL_SHAPE, 0.07, Conditions(seed=5, colour=True, **HARD)),
])
def test_marker_centre_subpixel(shape, mm_per_px, cond):
    rng = np.random.default_rng(cond.seed)
    errs = []
    for _ in range(2):
        centre = (rng.uniform(0.25, 0.75) * shape[0], rng.uniform(0.25, 0.75) * shape[1])
        img, truth = render_marker(centre, shape, mm_per_px, cond, square_angle_deg=rng.uniform(0, 90))
        got = find_marker_center(img)
        errs.append(np.hypot(got[0] - truth[0], got[1] - truth[1]))
    assert max(errs) < 0.1, errs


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
        assert np.hypot(got[0] - truth[0], got[1] - truth[1]) < 0.1


def test_no_marker_raises():
    img, _ = render_holes([], FAST_SHAPE, 0.07, Conditions(seed=3, **HARD))
    with pytest.raises(MarkerNotFoundError):
        find_marker_center(img)
    with pytest.raises(MarkerNotFoundError):
        find_marker_center(np.zeros(FAST_SHAPE, np.uint8))
