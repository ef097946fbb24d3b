"""Constellation registration (perception.registration): the Figure-1 failure must be impossible.

Synthetic photos of known panels with a known true camera error (translation up to +-5 mm per
axis, rotation up to +-2 deg, a 0.2 % affine scale error), detection noise 0.1-0.5 px, border-cut
holes (centre and size not trusted), a missing hole, a spurious detection and an absent target.
The expectation is the generator's truth: every mapped detection must carry its true id (a
spurious detection no id, an absent target no detection), or the call must refuse.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from models.panel import Hole, load_panel
from models.screw_sizes import SCREW_SIZES
from perception.holes import DetectedHole
from perception.registration import Registration, register_constellation, target_identity_check

ROOT = Path(__file__).resolve().parents[1]
SHAPE = (2748, 3664)          # station camera
S = 0.0175                    # mm per px
CENTRE = np.array([(SHAPE[0] - 1) / 2, (SHAPE[1] - 1) / 2])
BOUND_MM = 7.5                # hard prior bound: +-5 mm per axis is up to 7.07 mm
ROT_DEG = 2.5
SIZES = list(SCREW_SIZES)


def plate_to_px(xy_mm, cam_mm, theta=0.0, scale=1.0):
    """Camera looking down at plate point cam_mm: columns along +X_F, rows along -Y_F (the cell's
    R_FC = RotX(pi)), rotated by theta in the image."""
    d = (np.asarray(xy_mm, float) - cam_mm) * scale / S
    p = np.stack([-d[:, 1], d[:, 0]], axis=1)
    c, s = math.cos(theta), math.sin(theta)
    return p @ np.array([[c, -s], [s, c]]).T + CENTRE


@dataclass
class Trial:
    detections: list
    truth: list            # true hole id per detection (None: spurious)
    holes: list            # drawing (Hole)
    predicted: np.ndarray
    target: str
    target_absent: bool


def make_trial(rng, holes, cam_mm, offset_mm, theta, noise_px, missing=0, spurious=0,
               target_absent=False, scale=1.0, deform=None):
    """Detections as the detector would report them for a camera really at cam_mm + offset
    (``deform``: a 2 x 2 linear error of the prediction's pixel<->mm map, about the centre)."""
    xy = np.array([[h.x_mm, h.y_mm] for h in holes])
    pred = plate_to_px(xy, cam_mm)
    true_px = plate_to_px(xy, cam_mm + offset_mm, theta, scale)
    if deform is not None:
        true_px = (true_px - CENTRE) @ np.asarray(deform, float).T + CENTRE
    H, W = SHAPE
    target = int(np.argmin(np.hypot(*(pred - CENTRE).T)))
    dets, truth = [], []
    in_view = []
    for k, h in enumerate(holes):
        r, c = true_px[k]
        if not (-0.5 <= r <= H - 0.5 and -0.5 <= c <= W - 0.5):
            continue
        rc = 0.5 * h.countersink_mm / S
        complete = r - rc - 1 >= -0.5 and c - rc - 1 >= -0.5 and r + rc + 1 <= H - 0.5 and c + rc + 1 <= W - 0.5
        in_view.append((k, complete))
    drop = set()
    if target_absent:
        drop.add(target)
    comp = [k for k, cpl in in_view if cpl and k not in drop and k != target]
    if missing and comp:
        drop.update(rng.choice(comp, size=min(missing, len(comp)), replace=False).tolist())
    for k, complete in in_view:
        if k in drop:
            continue
        r, c = true_px[k] + rng.normal(0, noise_px, 2)
        size = holes[k].size
        if complete:
            dets.append(DetectedHole(r, c, SCREW_SIZES[size].bore_mm / S, holes[k].countersink_mm / S, True, size,
                                     0.9, r, c, r, c))
        else:   # border-cut: bore centre only, off by up to 0.3 mm, size sometimes wrong
            r, c = np.array([r, c]) + rng.uniform(-0.3, 0.3, 2) / S
            if rng.random() < 0.3:
                size = SIZES[rng.integers(len(SIZES))]
            dets.append(DetectedHole(r, c, SCREW_SIZES[size].bore_mm / S, None, False, size, 0.2, r, c))
        truth.append(holes[k].id)
    for _ in range(spurious):
        for _try in range(100):
            p = rng.uniform([0, 0], [H - 1, W - 1])
            if np.min(np.hypot(*(true_px - p).T)) > 2.0 / S:
                break
        size = SIZES[rng.integers(len(SIZES))]
        rr = 0.5 * SCREW_SIZES[size].countersink_mm / S
        cpl = rr <= p[0] <= H - 1 - rr and rr <= p[1] <= W - 1 - rr
        dets.append(DetectedHole(p[0], p[1], SCREW_SIZES[size].bore_mm / S, 2 * rr if cpl else None, cpl, size, 0.5,
                                 p[0], p[1], p[0] if cpl else float("nan"), p[1] if cpl else float("nan")))
        truth.append(None)
    perm = rng.permutation(len(dets))
    return Trial([dets[i] for i in perm], [truth[i] for i in perm], list(holes), pred,
                 holes[target].id, target_absent or target in drop)


def register(trial: Trial, max_scale: float = 0.0) -> Registration:
    return register_constellation(trial.detections, trial.holes, trial.predicted, S, SHAPE,
                                  max_offset_mm=BOUND_MM, max_rotation_deg=ROT_DEG, max_scale=max_scale)


def wrong(trial: Trial, res: Registration) -> int:
    """Detections of real holes given another hole's id: the Figure-1 failure."""
    if res.refused:
        assert all(m is None for m in res.mapping)
        return 0
    return sum(1 for m, t in zip(res.mapping, trial.truth) if t is not None and m is not None and m != t)


def spurious_named(trial: Trial, res: Registration) -> int:
    """Spurious detections given an id. Geometry cannot tell a perfect-looking false hole of the
    right size, inside the prior bound of an undetected drawing hole, from that hole when it is the
    only hole in the photo; with two or more holes it must never happen."""
    bad = [m for m, t in zip(res.mapping, trial.truth) if t is None and m is not None]
    if bad:
        assert res.n_matched_complete == 1, (bad, res)
        assert not set(bad) & set(trial.truth)      # never at a real, detected hole's expense
    return len(bad)


def all_complete_right(trial: Trial, res: Registration) -> bool:
    """Not refused, no wrong id, and every complete detection of a real hole carries its id (a
    border-cut one may stay unmatched: its centre and size are not trusted)."""
    return (not res.refused and wrong(trial, res) == 0 and spurious_named(trial, res) == 0
            and all(m == t for m, t, d in zip(res.mapping, trial.truth, trial.detections) if d.complete))


# ---- layouts ----------------------------------------------------------------------------

def random_layout(rng, n, area=(150.0, 110.0), gap_mm=3.0, sizes=SIZES):
    """Random mixed-size holes, countersinks at least gap_mm apart (dense-panel rule)."""
    placed = []
    for _ in range(40 * n):
        if len(placed) == n:
            break
        size = sizes[rng.integers(len(sizes))]
        cs = SCREW_SIZES[size].countersink_mm
        x, y = rng.uniform(cs, area[0] - cs), rng.uniform(cs, area[1] - cs)
        if all(math.hypot(x - h.x_mm, y - h.y_mm) >= 0.5 * (cs + h.countersink_mm) + gap_mm for h in placed):
            placed.append(Hole(f"R{len(placed):03d}", x, y, size, cs))
    return placed


def grid_layout(rng, nx, ny, pitch, sizes):
    """A regular grid; sizes drawn at random from ``sizes`` (one size: the degenerate case)."""
    return [Hole(f"G{i:02d}{j:02d}", 10 + i * pitch, 10 + j * pitch, s, SCREW_SIZES[s].countersink_mm)
            for i in range(nx) for j in range(ny) for s in [sizes[rng.integers(len(sizes))]]]


DENSE = list(load_panel(ROOT / "models/panels/dense_panel.yaml").holes)
PAPER = list(load_panel(ROOT / "models/panels/paper_plate.yaml").holes)
_POOL: dict = {}


def layout_pool(kind):
    """A few random layouts per kind, made once (making them is slower than registering)."""
    if kind not in _POOL:
        rng = np.random.default_rng(99)
        if kind == "random_mixed":      # all six sizes, or only two (more same-size neighbours)
            _POOL[kind] = [random_layout(rng, 250, sizes=SIZES if k % 2 else ["M2", "M3"]) for k in range(8)]
        elif kind == "grid_mixed":      # 10 mm grid, three sizes at random
            _POOL[kind] = [grid_layout(rng, 14, 10, 10.0, SIZES[:3]) for _ in range(8)]
    return _POOL[kind]


def random_trial(rng, kind, scale_error=0.002):
    if kind == "dense_panel":
        holes = DENSE
    elif kind == "paper_plate":
        holes = PAPER
    elif kind in ("random_mixed", "grid_mixed"):
        pool = layout_pool(kind)
        holes = pool[rng.integers(len(pool))]
    else:
        raise ValueError(kind)
    # photograph around a random hole (the approximate-positioning view) or a sub-area centre
    xy = np.array([[h.x_mm, h.y_mm] for h in holes])
    cam = xy[rng.integers(len(xy))] + (rng.uniform(-20, 20, 2) if rng.random() < 0.5 else 0.0)
    offset = rng.uniform(-5, 5, 2)
    theta = math.radians(rng.uniform(-2, 2))
    noise = rng.uniform(0.1, 0.5)
    u = rng.random()
    return make_trial(rng, holes, cam, offset, theta, noise, missing=int(u < 0.3), spurious=int(0.2 < u < 0.5),
                      target_absent=0.4 < u < 0.6, scale=1.0 + rng.uniform(-scale_error, scale_error))


# ---- tests ------------------------------------------------------------------------------

def test_exact_photo_maps_every_hole_and_recovers_the_correction():
    rng = np.random.default_rng(1)
    cam = np.array([60.0, 50.0])
    off, th = np.array([3.2, -4.1]), math.radians(1.3)
    tr = make_trial(rng, DENSE, cam, off, th, noise_px=0.0)
    res = register(tr)
    assert not res.refused, res.reason
    assert all_complete_right(tr, res)
    # the correction maps predictions onto the truth: hand-made from the generator's geometry
    xy = np.array([[h.x_mm, h.y_mm] for h in DENSE])
    true_px = plate_to_px(xy, cam + off, th)
    assert np.max(np.hypot(*(res.correct(tr.predicted) - true_px).T)[:200]) < 1e-6
    assert math.isclose(res.rotation_rad, th, abs_tol=1e-9)
    assert res.rms_px < 1e-6
    assert not np.isfinite(res.second_score) or res.margin > 5   # no alternative, or a distant one


def test_target_absent_is_reported_unmatched_not_replaced_by_a_neighbour():
    rng = np.random.default_rng(2)
    for k in range(20):
        cam = np.array([[h.x_mm, h.y_mm] for h in DENSE])[rng.integers(len(DENSE))]
        tr = make_trial(rng, DENSE, cam, rng.uniform(-5, 5, 2), math.radians(rng.uniform(-2, 2)), 0.3,
                        target_absent=True)
        res = register(tr)
        assert wrong(tr, res) == 0
        assert res.detection_for(tr.target) is None
        chk = target_identity_check(res, tr.target, tr.detections, CENTRE)
        assert not chk.ok and chk.detection_index is None
        if not res.refused:
            assert tr.target in res.missing_ids        # it lies wholly in the frame, undetected


def test_figure1_neighbour_nearer_the_centre_is_not_taken_for_the_target():
    # Two M3 holes 8 mm apart; the arm lands 4.5 mm towards the neighbour (within the bound), so the
    # neighbour is nearer the image centre. Other holes of other sizes make the photo unique.
    holes = [Hole("T", 50, 50, "M3", 6.3), Hole("N", 58, 50, "M3", 6.3), Hole("A", 40, 62, "M2", 4.4),
             Hole("B", 66, 38, "M5", 10.4), Hole("C", 35, 40, "M4", 9.4)]
    rng = np.random.default_rng(3)
    tr = make_trial(rng, holes, np.array([50.0, 50.0]), np.array([4.5, 0.0]), 0.0, 0.2)
    res = register(tr)
    assert not res.refused, res.reason
    assert all_complete_right(tr, res)
    k_t = res.detection_for("T")
    nearest = int(np.argmin([math.hypot(d.row_px - CENTRE[0], d.col_px - CENTRE[1]) for d in tr.detections]))
    assert tr.truth[nearest] == "N" and k_t != nearest          # the Figure-1 trap is set
    assert target_identity_check(res, "T", tr.detections, CENTRE).detection_index == k_t
    bad = target_identity_check(res, "T", tr.detections, CENTRE, chosen_index=nearest)
    assert not bad.ok and "not the target" in bad.reason


@pytest.mark.parametrize("pitch", [8.0, 10.0])
def test_regular_same_size_grid_interior_is_refused(pitch):
    # pitch < 2 x bound: shifting by one pitch is inside the bound when the true offset is ~pitch/2
    holes = grid_layout(np.random.default_rng(0), 20, 14, pitch, ["M3"])
    rng = np.random.default_rng(4)
    centre_mm = np.array([10 + 10 * pitch, 10 + 7 * pitch])
    for dx in (0.5 * pitch - 0.3, -(0.5 * pitch - 0.3)):
        tr = make_trial(rng, holes, centre_mm, np.array([dx, 0.4]), math.radians(0.5), 0.2)
        res = register(tr)
        assert res.refused and res.reason.startswith("ambiguous"), res.reason
        assert res.margin < 2.0
        # the alternative is one pitch away (independent: the lattice)
        assert abs(np.hypot(*(res.second_translation_px - res.translation_px)) * S - pitch) < 0.2


def test_regular_same_size_grid_shift_outside_the_bound_is_accepted():
    # true offset small: the lattice neighbours (10 mm away) lie outside the 7.5 mm bound
    holes = grid_layout(np.random.default_rng(0), 20, 14, 10.0, ["M3"])
    rng = np.random.default_rng(5)
    tr = make_trial(rng, holes, np.array([110.0, 80.0]), np.array([1.0, -1.5]), 0.0, 0.2)
    res = register(tr)
    assert not res.refused, res.reason
    assert all_complete_right(tr, res)


def test_regular_same_size_grid_corner_is_resolved_by_the_extent():
    # The photo shows the grid's corner: a one-pitch shift would put detections where the drawing
    # has no hole (and leave drawing holes inside the frame undetected), so it loses clearly.
    pitch = 8.0
    holes = grid_layout(np.random.default_rng(0), 20, 14, pitch, ["M3"])
    rng = np.random.default_rng(6)
    corner_cam = np.array([10 + 1.5 * pitch, 10 + 1.2 * pitch])
    n_ok = 0
    for dx in (0.5 * pitch - 0.3, -(0.5 * pitch - 0.3)):
        tr = make_trial(rng, holes, corner_cam, np.array([dx, 0.3]), 0.0, 0.2)
        res = register(tr)
        assert wrong(tr, res) == 0
        n_ok += not res.refused
    assert n_ok == 2


def test_size_conflict_and_too_few_are_refused():
    rng = np.random.default_rng(7)
    cam = np.array([60.0, 50.0])
    tr = make_trial(rng, DENSE, cam, np.array([1.0, 1.0]), 0.0, 0.2)
    k = next(i for i, d in enumerate(tr.detections) if d.complete)
    d = tr.detections[k]
    d.size = "M5" if d.size != "M5" else "M2"
    res = register(tr)
    assert res.refused and "size conflict" in res.reason
    assert register_constellation([], DENSE, tr.predicted, S, SHAPE).refused
    cut = [DetectedHole(5.0, 5.0, 100.0, None, False, "M3", 0.1)]
    assert "no complete hole" in register_constellation(cut, DENSE, tr.predicted, S, SHAPE).reason


def test_single_hole_on_the_sparse_paper_plate():
    # 50 mm pitch: one hole in view is unambiguous under a 7.5 mm bound
    rng = np.random.default_rng(8)
    h = PAPER[13]
    tr = make_trial(rng, PAPER, np.array([h.x_mm, h.y_mm]), np.array([-4.0, 3.5]), math.radians(-1.5), 0.4)
    res = register(tr)
    assert not res.refused, res.reason
    assert all_complete_right(tr, res) and h.id in res.mapping


KINDS = ("dense_panel", "random_mixed", "grid_mixed", "paper_plate")


def test_thousand_random_trials_never_wrong(record_property):
    rng = np.random.default_rng(2024)
    n_per = 260
    stats = {}
    for kind in KINDS:
        n_wrong = n_spur = n_ref = n_reg = n_target_ok = n_target_cases = 0
        for _ in range(n_per):
            tr = random_trial(rng, kind)
            res = register(tr)
            n_wrong += wrong(tr, res)
            n_spur += spurious_named(tr, res)
            # registrable: at least one complete detection of a real hole (else refusing is the answer)
            registrable = any(d.complete and t is not None for d, t in zip(tr.detections, tr.truth))
            n_reg += registrable
            n_ref += registrable and res.refused
            if tr.target_absent:
                k = res.detection_for(tr.target)
                assert k is None or tr.truth[k] is None and res.n_matched_complete == 1
            elif not res.refused and tr.target in tr.truth:
                n_target_cases += 1
                n_target_ok += res.detection_for(tr.target) == tr.truth.index(tr.target)
        stats[kind] = dict(trials=n_per, wrong=n_wrong, spurious_named=n_spur, registrable=n_reg, refused=n_ref,
                           refusal_rate=round(n_ref / max(n_reg, 1), 4), target_ok=(n_target_ok, n_target_cases))
    record_property("registration_stats", stats)
    print(stats)
    assert all(s["wrong"] == 0 for s in stats.values()), stats
    # non-degenerate layouts: refusals are rare
    assert all(stats[k]["refusal_rate"] <= 0.03 for k in KINDS), stats
    assert all(s["target_ok"][0] == s["target_ok"][1] for s in stats.values()), stats


def test_same_size_grid_refused_exactly_when_a_lattice_shift_fits_the_bound():
    # Interior of a same-size 10 mm grid (pitch < 2 x bound). Independent expectation from the
    # lattice: another correction explains the photo equally iff some lattice vector v != 0 has
    # |true offset + v| <= bound; then the call must refuse, otherwise it must map correctly.
    pitch = 10.0
    holes = grid_layout(np.random.default_rng(0), 26, 18, pitch, ["M3"])
    rng = np.random.default_rng(11)
    lattice = pitch * np.array([(i, j) for i in range(-2, 3) for j in range(-2, 3) if (i, j) != (0, 0)])
    n_amb = n_unique = 0
    for _ in range(120):
        off = rng.uniform(-5, 5, 2)
        d_alt = np.hypot(*(off[None] - lattice).T)
        if np.min(np.abs(d_alt - BOUND_MM)) < 0.25:
            continue                 # too close to the bound's edge to call
        cam = np.array([10 + 15 * pitch, 10 + 11 * pitch]) + rng.uniform(-pitch, pitch, 2)
        tr = make_trial(rng, holes, cam, off, 0.0, 0.2)
        res = register(tr)
        assert wrong(tr, res) == 0
        if np.any(d_alt <= BOUND_MM):
            n_amb += 1
            assert res.refused and res.reason.startswith("ambiguous"), (off, res.reason)
        else:
            n_unique += 1
            assert all_complete_right(tr, res), (off, res.reason)
    assert n_amb > 20 and n_unique > 5


def test_one_missing_one_spurious_and_absent_target_together():
    rng = np.random.default_rng(12)
    n_ref = n = 0
    for layout in (DENSE, layout_pool("random_mixed")[1], layout_pool("grid_mixed")[0]):
        xy = np.array([[h.x_mm, h.y_mm] for h in layout])
        for _ in range(40):
            cam = xy[rng.integers(len(xy))]
            tr = make_trial(rng, layout, cam, rng.uniform(-5, 5, 2), math.radians(rng.uniform(-2, 2)),
                            rng.uniform(0.1, 0.5), missing=1, spurious=1, target_absent=True)
            res = register(tr)
            n += 1
            assert wrong(tr, res) == 0 and spurious_named(tr, res) == 0
            assert res.detection_for(tr.target) is None
            if res.refused:
                n_ref += 1
            else:
                assert all_complete_right(tr, res)
                assert tr.target in res.missing_ids
    assert n_ref <= 0.05 * n, n_ref


def test_bore_only_centres_with_parallax_and_unknown_sizes():
    # No rim measured: the bore centre, 2 mm deep at 150 mm working distance, is pulled toward the
    # image centre by r * 2 / 152 (0.5 mm at the frame corner); no sizes either (no scale given).
    rng = np.random.default_rng(13)
    n_ok = 0
    for _ in range(30):
        cam = np.array([40.0, 40.0]) + rng.uniform(-25, 25, 2)
        tr = make_trial(rng, DENSE, cam, rng.uniform(-5, 5, 2), math.radians(rng.uniform(-2, 2)), 0.3)
        for d in tr.detections:
            v = np.array([d.row_px, d.col_px]) - CENTRE
            d.row_px, d.col_px = CENTRE + v * (1 - 2.0 / 152.0)
            d.countersink_row_px = d.countersink_col_px = float("nan")
        with_sizes = register(tr)
        assert wrong(tr, with_sizes) == 0
        n_ok += all_complete_right(tr, with_sizes)
        for d in tr.detections:
            d.size = None
        assert wrong(tr, register(tr)) == 0
    assert n_ok >= 27


def test_json_and_correct_round_trip():
    rng = np.random.default_rng(14)
    tr = make_trial(rng, DENSE, np.array([100.0, 70.0]), np.array([-2.0, 1.0]), 0.01, 0.2)
    res = register(tr)
    js = res.to_json()
    assert js["refused"] is False and js["mapping"] == res.mapping and js["n_matched"] == res.n_matched
    # corrected predictions of the matched holes sit on their detections (within the noise)
    ids = [h.id for h in DENSE]
    for i, hid in enumerate(res.mapping):
        if hid is not None and tr.detections[i].complete:
            p = res.correct(tr.predicted[ids.index(hid)])[0]
            assert math.hypot(*(p - [tr.detections[i].row_px, tr.detections[i].col_px])) < 2.0


@pytest.mark.parametrize("fraction, accepted", [(0.9, True), (1.1, False)])
def test_rigid_model_tolerates_scale_error_up_to_the_derived_bound(fraction, accepted):
    """A sub-area photo of the paper plate (two holes d = 50 mm apart) seen at the wrong image
    scale, as a camera off its working distance sees it (1 mm low at 150 mm: +0.67 %). After the
    rigid fit each hole is off by eps d / 2; two matches score 2 - 3 (eps d / 2 g)^2 >= min_score
    0.5, so the rigid model holds up to eps = sqrt(2) g / d = 0.99 % for the 0.35 mm gate
    (docs/registration.md, "Scale error"). Beyond it the photo is refused, never mis-mapped."""
    eps = fraction * math.sqrt(2.0) * 0.35 / 50.0
    rng = np.random.default_rng(3)
    tr = make_trial(rng, PAPER, np.array([350.0, 40.0]), np.array([2.0, -1.5]), 0.0, 0.0, scale=1.0 + eps)
    assert sorted(t for t in tr.truth) == ["P106", "P107"]
    res = register(tr)
    assert wrong(tr, res) == 0
    if accepted:
        assert not res.refused, res.reason
        assert res.rms_px * S == pytest.approx(eps * 25.0, rel=0.02)       # eps d / 2, in mm
    else:
        assert res.refused and res.reason.startswith("weak evidence"), res.reason


@pytest.mark.parametrize("eps", [0.02, -0.03, 0.045])
def test_scale_free_registration_maps_a_photo_taken_off_the_working_distance(eps):
    """A dense-panel photo seen 2-4.5 % larger or smaller (the camera 3-7 mm off its 150 mm working
    distance): the rigid model refuses it (the edge holes lie beyond the gate), the model with the
    scale free within 5 % maps every hole right and measures the scale to 0.3 %."""
    rng = np.random.default_rng(11)
    xy = np.array([[h.x_mm, h.y_mm] for h in DENSE])
    cam = xy[len(xy) // 2] + [3.0, -2.0]
    tr = make_trial(rng, DENSE, cam, np.array([2.5, -1.0]), math.radians(0.8), 0.3, scale=1.0 + eps)
    rigid = register(tr)
    assert rigid.refused and wrong(tr, rigid) == 0
    res = register(tr, max_scale=0.05)
    assert not res.refused, res.reason
    assert wrong(tr, res) == 0 and spurious_named(tr, res) == 0
    assert sum(t is not None and res.mapping[i] == t for i, t in enumerate(tr.truth)) >= 8
    assert res.scale == pytest.approx(1.0 + eps, abs=0.003)
    assert res.to_json()["scale"] == pytest.approx(res.scale, abs=1e-4)


def test_scale_free_random_trials_never_wrong():
    """The random trials of every layout kind with the image scale off by up to 4 % and the scale
    free within 5 %: no detection is ever given another hole's id, and refusals stay rare where a
    photo holds three holes or more (the paper plate's photos hold one or two: refused)."""
    rng = np.random.default_rng(77)
    for kind in KINDS:
        n_ref = n_reg = 0
        for _ in range(60):
            tr = random_trial(rng, kind, scale_error=0.04)
            res = register(tr, max_scale=0.05)
            assert wrong(tr, res) == 0, kind
            registrable = any(d.complete and t is not None for d, t in zip(tr.detections, tr.truth))
            n_reg += registrable
            n_ref += registrable and res.refused
        if kind == "paper_plate":
            assert n_ref == n_reg
        else:
            assert n_ref <= 0.1 * n_reg + 1, (kind, n_ref, n_reg)


def test_scale_free_needs_three_matched_holes():
    """Two holes fit any scale: the paper plate's two-hole sub-area photo, seen 1.5 % larger (beyond
    the rigid model's 0.99 %), is refused with the scale free too -- too few holes to check a
    scaled mapping by -- rather than accepted on no evidence."""
    rng = np.random.default_rng(3)
    tr = make_trial(rng, PAPER, np.array([350.0, 40.0]), np.array([2.0, -1.5]), 0.0, 0.0, scale=1.015)
    assert sorted(t for t in tr.truth) == ["P106", "P107"]
    assert register(tr).refused
    res = register(tr, max_scale=0.05)
    assert res.refused and res.reason.startswith("too few matched holes") and wrong(tr, res) == 0


def test_scale_free_registration_takes_an_anisotropic_calibration_error():
    """A nine-point affine off by 3.8 % along the rows, -0.5 % along the columns and 2 % of shear
    (measured on dense40 cell 5051 at 6.2 mm of arm error: its sub-area photos were refused): with
    the prediction's linear map free within 5 % per entry the photo is mapped, every hole right."""
    rng = np.random.default_rng(12)
    xy = np.array([[h.x_mm, h.y_mm] for h in DENSE])
    cam = xy[len(xy) // 3] + [1.0, 2.0]
    K = np.array([[1.038, -0.004], [0.022, 0.995]])
    tr = make_trial(rng, DENSE, cam, np.array([-2.0, 1.5]), math.radians(0.5), 0.3, deform=K)
    assert register(tr).refused
    res = register(tr, max_scale=0.05)
    assert not res.refused, res.reason
    assert wrong(tr, res) == 0 and spurious_named(tr, res) == 0
    c, s_ = math.cos(math.radians(0.5)), math.sin(math.radians(0.5))
    L_true = K @ np.array([[c, -s_], [s_, c]])           # the deform acts after the photo's rotation
    cr, sr = math.cos(res.rotation_rad), math.sin(res.rotation_rad)
    L = np.array([[cr, -sr], [sr, cr]]) @ res.deformation
    assert res.deformation is not None and np.abs(L - L_true).max() < 0.004
    assert "deformation" in res.to_json()
