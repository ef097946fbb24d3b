"""Calibration maths (paper 2.2) and the ``calibrate`` CLI, against the paper's Table 1 / Eq. 8,
hand calculations, a simulated moving-camera rig and OpenCV."""
import json

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from cell.cli import main
from models.errors import InputError
from perception.calibration import (compose_affine, decompose_affine, eq10_displacement,
                                    image_centre, nine_point_affine, pixel_displacement_to_mm,
                                    three_point_frame, three_point_frame_lsq)

# Paper Table 1: Row (px), Column (px), X (mm), Y (mm) -- u = Row, v = Column.
from paper_table1 import TABLE1  # noqa: E402 (the paper's Table 1, one copy)
# Paper Eq. 8 exactly as printed.
EQ8_PRINTED = [["0.0173557", "0.000326546", "373.364"],
               ["-0.000293878", "-0.0175115", "-20.923"]]


def _sig(x, printed):
    """x rounded to as many significant digits as the printed number has."""
    digits = len(printed.lstrip("-").replace(".", "").lstrip("0"))
    return f"{x:.{digits}g}"


def test_table1_reproduces_eq8_except_sign_of_a22():
    res = nine_point_affine(TABLE1[:, :2], TABLE1[:, 2:])
    got = [[_sig(res.matrix[i, j], EQ8_PRINTED[i][j]) for j in range(3)] for i in range(2)]
    # Five of six entries agree with the print digit for digit ...
    for i, j in [(0, 0), (0, 1), (0, 2), (1, 0), (1, 2)]:
        assert got[i][j] == EQ8_PRINTED[i][j], (i, j, got[i][j])
    # ... a22 agrees in every printed digit but has the opposite sign.
    assert got[1][1] == "0.0175115"
    assert res.rms_mm < 5e-4 and res.max_mm < 6e-4
    assert res.outliers == []


def test_printed_eq8_sign_is_a_typo_not_a_different_fit():
    """The printed a22 < 0 cannot come from Table 1 with any fit: Y rises with Column in the table
    (-19.8 mm at col 67 to +42.0 mm at col 3592), so dY/dColumn must be positive. With the printed
    sign the Y residuals are tens of mm; flipping only that sign leaves only rounding residuals."""
    printed = np.array([[float(s) for s in row] for row in EQ8_PRINTED])
    uv1 = np.column_stack([TABLE1[:, :2], np.ones(9)])
    dy_printed = uv1 @ printed[1] - TABLE1[:, 3]
    assert np.abs(dy_printed).max() > 100.0
    fixed = printed.copy()
    fixed[1, 1] = -fixed[1, 1]
    err = np.hypot(*(uv1 @ fixed.T - TABLE1[:, 2:]).T)
    assert err.max() < 2e-3          # rounding of the printed digits (a23 to 1e-3 mm) only
    # And a single transposition (u = Column) does not explain the print either.
    swapped = nine_point_affine(TABLE1[:, 1::-1], TABLE1[:, 2:]).matrix
    assert not np.allclose(swapped[:, :2], printed[:, :2], rtol=1e-3)


def test_lsq_matches_opencv_on_clean_table1():
    res = nine_point_affine(TABLE1[:, :2], TABLE1[:, 2:])
    M, inl = cv2.estimateAffine2D(np.ascontiguousarray(TABLE1[:, :2]),
                                    np.ascontiguousarray(TABLE1[:, 2:]), method=cv2.LMEDS)
    assert np.allclose(M[:, :2], res.matrix[:, :2], rtol=1e-3)
    assert np.allclose(M[:, 2], res.matrix[:, 2], atol=5e-3)


def test_decomposition_recovers_eq5_factors():
    A = compose_affine(0.0175, 0.0171, -12.5, 0.8, 101.0, -7.25)
    # Hand check of Eq. 5 for the linear part: first column = Sx (cos a, sin a).
    a = np.radians(-12.5)
    assert np.allclose(A[:, 0], 0.0175 * np.array([np.cos(a), np.sin(a)]))
    d = decompose_affine(A)
    assert d.scale_x == pytest.approx(0.0175) and d.scale_y == pytest.approx(0.0171)
    assert d.rotation_deg == pytest.approx(-12.5) and d.shear_deg == pytest.approx(0.8)
    assert (d.tx_mm, d.ty_mm) == (101.0, -7.25)
    mirrored = compose_affine(0.02, -0.02, 30.0, -2.0, 0.0, 0.0)
    dm = decompose_affine(mirrored)
    assert dm.scale_y == pytest.approx(-0.02) and dm.rotation_deg == pytest.approx(30.0)
    assert dm.shear_deg == pytest.approx(-2.0)
    assert np.allclose(compose_affine(**decompose_affine(TABLE1[:2, :3]).as_dict()), TABLE1[:2, :3])


def _rig(K, marker, flange_positions, centre):
    """Moving camera over a fixed marker: the marker's pixel is centre + K (marker - flange)."""
    return np.array([centre + K @ (marker - P) for P in flange_positions])


def test_eq10_sends_a_seen_feature_to_the_image_centre():
    rng = np.random.default_rng(3)
    rot = np.radians(0.7)
    K = np.array([[np.cos(rot), -np.sin(rot)], [np.sin(rot), np.cos(rot)]]) @ np.diag([57.1, 56.9])
    size = (2748, 3664)
    centre = np.array(image_centre(size))
    assert tuple(centre) == (1373.5, 1831.5)
    marker = np.array([412.0, 15.0])
    grid = np.array([[x, y] for x in (-20, 0, 20) for y in (-28, 0, 28)], float) + marker
    pix = _rig(K, marker, grid, centre)
    cal = nine_point_affine(pix, grid)
    assert cal.max_mm < 1e-9
    assert np.allclose(cal.matrix[:, :2], -np.linalg.inv(K))
    for _ in range(5):
        hole = marker + rng.uniform(-25, 25, 2)
        flange = marker + rng.uniform(-10, 10, 2)
        u, v = centre + K @ (hole - flange)
        step = eq10_displacement(cal.matrix, u, v, size)
        assert np.allclose(centre + K @ (hole - (flange + step)), centre, atol=1e-7)


def test_pixel_displacement_hand_calculation():
    A = np.array([[0.02, 0.0, 5.0], [0.0, -0.01, 7.0]])
    assert np.allclose(pixel_displacement_to_mm(A, (10, 20)), [0.2, -0.2])
    # 100 x 200 image: centre (49.5, 99.5); feature at (39.5, 119.5) -> offset (10, -20).
    assert np.allclose(eq10_displacement(A, 39.5, 119.5, (100, 200)), [0.2, 0.2])
    assert np.allclose(eq10_displacement(A, 39.5, 119.5, (100, 200), centre=(50, 100)), [0.21, 0.195])


def test_planted_outlier_is_reported_and_removed():
    bad = TABLE1.copy()
    bad[6, 3] += 0.25                      # 0.25 mm error in one recorded flange Y
    res = nine_point_affine(bad[:, :2], bad[:, 2:])
    assert res.outliers == [6]
    clean = nine_point_affine(np.delete(TABLE1, 6, 0)[:, :2], np.delete(TABLE1, 6, 0)[:, 2:])
    assert np.allclose(res.inlier_matrix, clean.matrix)
    # A pixel-side outlier (marker found 8 px off) is caught too.
    bad2 = TABLE1.copy()
    bad2[2, 1] += 8.0
    assert nine_point_affine(bad2[:, :2], bad2[:, 2:]).outliers == [2]


@pytest.mark.parametrize("pixels, points, needle", [
    (TABLE1[:2, :2], TABLE1[:2, 2:], "at least 3"),
    ([[0, 0], [10, 10], [20, 20], [30, 30]], [[0, 0], [1, 0], [0, 1], [1, 1]], "condition number"),
    ([[0, 0], [10, 0], [10, 0], [0, 10]], [[0, 0], [1, 0], [2, 0], [0, 1]], "duplicate"),
    ([[0, 0], [10, 0], [0, 10]], [[0, 0], [1, 1], [2, 2]], "condition number"),
    ([[0, 0], [10, 0], [0, np.nan]], [[0, 0], [1, 0], [0, 1]], "not finite"),
])
def test_nine_point_rejects_degenerate_input(pixels, points, needle):
    with pytest.raises(InputError, match=needle):
        nine_point_affine(pixels, points)


def _random_frame(rng):
    rpy = RollPitchYaw(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi))
    return RigidTransform(rpy, rng.uniform(-500, 500, 3))


def test_three_point_frame_hand_and_round_trip():
    X = three_point_frame([10, 20, 30], [110, 20, 30], [40, 80, 30])
    assert np.allclose(X.GetAsMatrix4(), [[1, 0, 0, 10], [0, 1, 0, 20], [0, 0, 1, 30], [0, 0, 0, 1]])
    # c on the -Y side flips Z (Z = ab x ac), as Eq. 2 says.
    X2 = three_point_frame([0, 0, 0], [1, 0, 0], [0, -1, 0])
    assert np.allclose(X2.rotation().matrix(), np.diag([1, -1, -1]))
    rng = np.random.default_rng(7)
    for _ in range(5):
        X_BF = _random_frame(rng)
        pts = [X_BF @ np.array(p, float) for p in ([0, 0, 0], [600, 0, 0], [350, 400, 0])]
        got = three_point_frame(*pts)
        assert np.allclose(got.GetAsMatrix4(), X_BF.GetAsMatrix4(), atol=1e-9)


def test_lsq_frame_equals_three_point_for_three_and_beats_it_with_noise():
    rng = np.random.default_rng(11)
    a, b, c = rng.uniform(-100, 100, (3, 3))
    assert np.allclose(three_point_frame_lsq([a, b, c]).GetAsMatrix4(),
                       three_point_frame(a, b, c).GetAsMatrix4())
    err3, errn = [], []
    for _ in range(30):
        X_BF = _random_frame(rng)
        edge = [[0, 0, 0], [300, 0, 0], [600, 0, 0]]
        plane = [[100, 400, 0], [500, 400, 0], [300, 200, 0], [50, 250, 0], [550, 250, 0]]
        P = np.array([X_BF @ np.array(p, float) for p in edge + plane])
        noisy = P + rng.normal(0, 0.05, P.shape)
        three = three_point_frame(noisy[0], noisy[2], noisy[3])
        lsq = three_point_frame_lsq(noisy, n_edge=3)
        exact = three_point_frame_lsq(P, n_edge=3)
        assert np.allclose(exact.GetAsMatrix4(), X_BF.GetAsMatrix4(), atol=1e-9)
        ang = lambda X: np.degrees(np.arccos(np.clip(
            (np.trace(X.rotation().matrix().T @ X_BF.rotation().matrix()) - 1) / 2, -1, 1)))
        err3.append(ang(three))
        errn.append(ang(lsq))
    assert np.mean(errn) < np.mean(err3)


@pytest.mark.parametrize("pts", [
    [[0, 0, 0], [100, 0, 0], [200, 0.0, 1e-9]],        # collinear
    [[0, 0, 0], [1e-9, 0, 0], [0, 100, 0]],            # a and b coincide
])
def test_three_point_degenerate_names_condition_number(pts):
    with pytest.raises(InputError, match="condition number"):
        three_point_frame(*pts)
    with pytest.raises(InputError, match="condition number|duplicate"):
        three_point_frame_lsq(pts)


# --------------------------------------------------------------------------- CLI

def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _table_csv(tmp_path, rows=TABLE1, header="row_px,col_px,x_mm,y_mm"):
    return _write(tmp_path, "t.csv", header + "\n" + "\n".join(",".join(f"{x}" for x in r) for r in rows) + "\n")


def test_cli_nine_point_json(tmp_path, capsys):
    rc = main(["calibrate", "nine-point", _table_csv(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("matrix", "rms_mm", "max_mm", "residuals_mm", "decomposition", "outliers"):
        assert k in out
    assert set(out["decomposition"]) >= {"scale_x", "scale_y", "rotation_deg", "shear_deg", "tx_mm", "ty_mm"}
    assert f"{out['matrix'][0][0]:.6g}" == "0.0173557"
    assert len(out["residuals_mm"]) == 9 and out["outliers"] == []


def test_cli_nine_point_text_and_outlier(tmp_path, capsys):
    bad = TABLE1.copy()
    bad[4, 2] -= 0.4
    assert main(["calibrate", "nine-point", _table_csv(tmp_path, bad)]) == 0
    out = capsys.readouterr().out
    assert "outliers (row indices): [4]" in out and "rotation" in out


@pytest.mark.parametrize("text, needle", [
    ("row_px,col_px,x_mm\n1,2,3\n", "header: missing column(s) y_mm"),
    ("row_px,col_px,x_mm,y_mm\n1,2,3,4\n5,6,nan,8\n7,1,2,2\n", "x_mm (row 1): must be finite"),
    ("row_px,col_px,x_mm,y_mm\n1,2,3,4\n5,6,x,8\n7,1,2,2\n", "x_mm (row 1): expected a number"),
    ("row_px,col_px,x_mm,y_mm\n1,2,3,4\n1,2,5,8\n7,1,2,2\n", "row_px,col_px: duplicate"),
    ("row_px,col_px,x_mm,y_mm\n0,0,3,4\n10,10,5,8\n20,20,2,2\n", "row_px,col_px: pixels are collinear"),
    ("row_px,col_px,x_mm,y_mm\n0,0,3,4\n10,10,5,8\n", "at least 3"),
    ("", "header: empty file"),
])
def test_cli_nine_point_bad_input_is_one_line(tmp_path, capsys, text, needle):
    path = _write(tmp_path, "bad.csv", text)
    assert main(["calibrate", "nine-point", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"screwcell: error: {path}: ")
    assert needle in err


def test_cli_missing_file(tmp_path, capsys):
    assert main(["calibrate", "three-point", str(tmp_path / "nope.csv")]) == 2
    assert "nope.csv: file:" in capsys.readouterr().err


def test_cli_three_point(tmp_path, capsys):
    X_BF = RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(30.0)), [400.0, -50.0, 12.0])
    pts = [X_BF @ np.array(p, float) for p in ([0, 0, 0], [500, 0, 0], [250, 300, 0])]
    path = _write(tmp_path, "p.csv", "x_mm,y_mm,z_mm\n" + "\n".join(",".join(repr(float(x)) for x in p) for p in pts))
    assert main(["calibrate", "three-point", path, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.allclose(out["matrix"], X_BF.GetAsMatrix4())
    assert np.allclose(out["rpy_deg"], [0, 0, 30]) and np.allclose(out["xyz_mm"], [400, -50, 12])
    assert main(["calibrate", "three-point", path]) == 0
    assert "rpy 0.00000 -0.00000 30.00000" in capsys.readouterr().out.replace("-0.00000 0", "0.00000 0")


@pytest.mark.parametrize("text, needle", [
    ("x_mm,y_mm,z_mm\n0,0,0\n100,0,0\n200,0,0\n", "condition number"),
    ("x_mm,y_mm,z_mm\n0,0,0\n100,0,0\n100,0,0\n", "duplicate"),
    ("x_mm,y_mm,z_mm\n0,0,0\n100,0,0\n", "at least 3"),
    ("x_mm,y_mm\n0,0\n", "missing column(s) z_mm"),
    ("x_mm,y_mm,z_mm\n0,0,0\n100,0,inf\n0,50,0\n", "z_mm (row 1): must be finite"),
])
def test_cli_three_point_bad_input(tmp_path, capsys, text, needle):
    path = _write(tmp_path, "bad.csv", text)
    assert main(["calibrate", "three-point", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and path in err and needle in err


# --------------------------------------------------------------------------- issue 11 fixes

def test_nine_point_returns_the_refit_and_both_residuals(tmp_path, capsys):
    bad = TABLE1.copy()
    bad[4, 2] -= 0.4                       # one recorded flange X 0.4 mm off
    res = nine_point_affine(bad[:, :2], bad[:, 2:])
    clean = nine_point_affine(np.delete(TABLE1, 4, 0)[:, :2], np.delete(TABLE1, 4, 0)[:, 2:])
    assert res.outliers == [4]
    assert np.allclose(res.matrix, clean.matrix) and np.allclose(res.inlier_matrix, res.matrix)
    assert np.allclose(res.all_points_matrix, nine_point_affine(bad[:, :2], bad[:, 2:] * 1.0, outlier_threshold_mm=10).matrix)
    assert res.rms_mm == pytest.approx(clean.rms_mm) and res.residuals_mm[4] > 0.35
    assert res.all_points_rms_mm > 10 * res.rms_mm
    assert main(["calibrate", "nine-point", _table_csv(tmp_path, bad), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.allclose(out["matrix"], clean.matrix) and out["all_points"]["rms_mm"] > 0.1
    assert main(["calibrate", "nine-point", _table_csv(tmp_path, bad)]) == 0
    text = capsys.readouterr().out
    assert "from 8 of 9 points" in text and "fit with every point, outliers included (not used)" in text
    assert "0.3996" in text.split("fit with every point")[0]        # the outlier's residual under the refit


def _pts_csv(tmp_path, rows, header="x_mm,y_mm,z_mm"):
    return _write(tmp_path, "pts.csv", header + "\n" + "\n".join(",".join(str(float(v)) for v in r) for r in rows) + "\n")


@pytest.mark.parametrize("rows, extra, needle", [
    # b probed on the Y edge instead of the X edge: the frame would come out flipped
    ([[0, 0, 0], [0, 100, 0], [250, 150, 0]], [], "flipped"),
    # a and b swapped: c on the wrong side of the a-b line
    ([[500, 0, 0], [0, 0, 0], [250, 300, 0]], [], "flipped"),
    # least squares: the middle edge point 100 mm off the edge line
    ([[0, 0, 0], [250, 100, 0], [500, 0, 0], [250, 300, 0]], ["--edge-points", "3"], "not on one line"),
    # a plane point 100 mm off the plane
    ([[0, 0, 0], [500, 0, 0], [250, 300, 0], [100, 150, 100]], [], "not on one plane"),
])
def test_three_point_refuses_points_off_their_lines(tmp_path, capsys, rows, extra, needle):
    X_BF = RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(20.0)), [400.0, -50.0, 12.0])
    P = [X_BF @ np.array(r, float) for r in rows]
    path = _pts_csv(tmp_path, P)
    assert main(["calibrate", "three-point", path] + extra) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"screwcell: error: {path}: ") and needle in err, err


def test_three_point_checks_against_drawing_positions(tmp_path, capsys):
    X_BF = RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(-35.0)), [-550.0, 250.0, 28.0])
    nominal = [[5, 5], [495, 5], [250, 195]]
    good = [X_BF @ np.array([x, y, 0.0]) for x, y in nominal]
    rows = [list(p) + n for p, n in zip(good, nominal)]
    path = _pts_csv(tmp_path, rows, "x_mm,y_mm,z_mm,x_F_mm,y_F_mm")
    assert main(["calibrate", "three-point", path, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["checked_against_drawing"] and np.allclose(out["rpy_deg"], [0, 0, -35])
    # c probed 100 mm short of its line (y_F 95 instead of 195): refused, naming c
    off = [X_BF @ np.array([x, y, 0.0]) for x, y in ([5, 5], [495, 5], [250, 95])]
    path = _pts_csv(tmp_path, [list(p) + n for p, n in zip(off, nominal)], "x_mm,y_mm,z_mm,x_F_mm,y_F_mm")
    assert main(["calibrate", "three-point", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "points (c)" in err and "100.00 mm off the line it is meant for" in err
    # within the tolerance (2 mm of arm error): accepted
    near = [X_BF @ np.array([x, y, 0.0]) for x, y in ([5, 5], [495, 6], [250, 196.5])]
    path = _pts_csv(tmp_path, [list(p) + n for p, n in zip(near, nominal)], "x_mm,y_mm,z_mm,x_F_mm,y_F_mm")
    assert main(["calibrate", "three-point", path]) == 0


def test_a_shallow_graze_at_an_edge_does_not_tilt_the_frame(monkeypatch):
    """Three-point framing of a flat plate lying level in the prior frame, whose x = 400 mm edge
    probe grazes 0.4 mm below the face over the last 0.3 mm of the face (a graze shallow enough to
    pass for the face's slow drift). The frame's plane is the levelled one: its normal stays on
    the true normal and its height on the face, whatever the edge heights (seed 1 of `default`:
    a 0.94 mm graze at that edge tilted the frame 0.22 deg, 1 % of image scale at x = 450 mm).
    Through the edge point the plane would tilt 0.4 mm / 400 mm = 0.057 deg."""
    import math

    from cell.steps import framing
    from step_helpers import drive, fast_program

    b = fast_program()
    W, H, T = b.panel.width_mm, b.panel.height_mm, b.panel.thickness_mm

    def z_of(x, y):
        if 0.0 <= x <= W and 0.0 <= y <= H:
            return -0.4 if (x > 300.0 and y < 0.3) else 0.0
        return -T                                   # the fixture, a plate thickness down

    def laser_at(b_, X, p_F_mm, q):
        p = X.GetAsMatrix4() @ np.r_[np.asarray(p_F_mm, float) * 1e-3, 0.0, 1.0]
        return np.array([p[0], p[1], z_of(p[0] * 1e3, p[1] * 1e3) * 1e-3]), q
        yield

    monkeypatch.setattr(framing, "laser_at", laser_at)
    drive(framing.three_point_framing(b, None))
    X = b.k.X_WF
    tilt = math.degrees(math.acos(min(1.0, X.rotation().matrix()[2, 2])))
    assert tilt < 1e-3, tilt
    assert abs(X.translation()[2]) < 1e-6
    assert np.allclose(X.translation()[:2], [0.0, 0.0], atol=2e-5)     # the corner, to the bisection
    assert b.k.framing["plane_check_mm"] < 0.01 and b.k.framing["plane_check_n"] >= 3
