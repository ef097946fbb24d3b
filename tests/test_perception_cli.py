"""Robustness of ``screwcell calibrate`` and ``screwcell detect`` on bad or unusual input
(fuzz findings, area perception): every bad input is one line naming the file and the field,
never a traceback or a silent wrong answer. Inputs are generated here, in tmp_path."""
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from cell.cli import main
from perception.holes import detect_holes
from perception.synthetic import FAST_MM_PER_PX, FAST_SHAPE, render_holes

ROOT = Path(__file__).resolve().parent.parent

# Paper Table 1: Row (px), Column (px), X (mm), Y (mm).
from paper_table1 import TABLE1  # noqa: E402 (the paper's Table 1, one copy)
HEADER = "row_px,col_px,x_mm,y_mm"
LAYOUT = [(150.0, 200.0, "M3"), (400.0, 600.0, "M5"), (300.0, 350.0, "M2"), (520.0, 250.0, "M4")]


def _csv(tmp_path, rows, name="t.csv", header=HEADER):
    p = tmp_path / name
    p.write_text(header + "\n" + "".join(",".join(repr(float(x)) for x in r) + "\n" for r in rows))
    return str(p)


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, (n, err)
    return err


def _lsq(rows):
    D = np.column_stack([rows[:, :2], np.ones(len(rows))])
    return np.linalg.lstsq(D, rows[:, 2:], rcond=None)[0].T


# --------------------------------------------------------------------------- 1. outliers at small N

def test_five_points_with_a_bad_one_reject_nothing_and_say_so(tmp_path, capsys):
    """The tester's case: Table 1 rows 1-5 with row 3's x_mm +0.3 mm. LMedS at N = 5 rejected a
    good point and reported rms 0.0028 mm; the honest answer is the fit on all five points (a
    plain least squares, computed here independently) and a warning."""
    rows = TABLE1[:5].copy()
    rows[3, 2] += 0.3
    path = _csv(tmp_path, rows)
    assert main(["calibrate", "nine-point", path, "--json"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["outliers"] == [] and out["outliers_checked"] is False
    assert np.allclose(out["matrix"], _lsq(rows), atol=1e-9)
    assert out["max_mm"] > 0.05                                  # the bad point shows, not a perfect fit
    assert any("too few points to tell an outlier" in w for w in out["warnings"])
    assert "too few points to tell an outlier" in cap.err
    assert main(["calibrate", "nine-point", path]) == 0
    text = capsys.readouterr().out
    assert "from 5 of 5 points" in text and "outliers: not checked" in text and "outliers: none" not in text


def test_four_points_say_outliers_cannot_be_checked(tmp_path, capsys):
    rows = TABLE1[[0, 2, 6, 8]].copy()
    rows[3, 2] += 0.5
    assert main(["calibrate", "nine-point", _csv(tmp_path, rows)]) == 0
    text = capsys.readouterr().out
    assert "N < 5: outliers cannot be checked" in text and "outliers: none" not in text


def test_six_or_more_points_still_reject_a_planted_outlier(tmp_path, capsys):
    rows = TABLE1.copy()
    rows[4, 2] += 0.25
    assert main(["calibrate", "nine-point", _csv(tmp_path, rows), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["outliers"] == [4] and out["outliers_checked"] is True
    assert np.allclose(out["matrix"], _lsq(np.delete(rows, 4, 0)), atol=1e-9)


@pytest.mark.parametrize("thr", ["-1", "nan", "inf", "0"])
def test_outlier_threshold_must_be_finite_and_positive(tmp_path, capsys, thr):
    assert main(["calibrate", "nine-point", _csv(tmp_path, TABLE1), f"--outlier-threshold-mm={thr}"]) == 2
    _one_line_error(capsys, "--outlier-threshold-mm", "> 0")


def test_a_rejection_leaving_three_points_is_not_made(tmp_path, capsys):
    """A tiny threshold makes RANSAC keep a minimal 3-point set, an exact fit shown as perfect."""
    assert main(["calibrate", "nine-point", _csv(tmp_path, TABLE1), "--outlier-threshold-mm", "1e-9", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["outliers"] == [] and np.allclose(out["matrix"], _lsq(TABLE1), atol=1e-9)
    assert any("no redundancy" in w for w in out["warnings"])


# --------------------------------------------------------------------------- 4. unit mistakes

def test_nine_point_in_metres_or_swapped_columns_is_refused(tmp_path, capsys):
    metres = TABLE1.copy()
    metres[:, 2:] /= 1000.0
    assert main(["calibrate", "nine-point", _csv(tmp_path, metres)]) == 2
    _one_line_error(capsys, "x_mm,y_mm", "mm/px", "metres")
    swapped = TABLE1[:, [2, 3, 0, 1]]
    assert main(["calibrate", "nine-point", _csv(tmp_path, swapped)]) == 2
    _one_line_error(capsys, "x_mm,y_mm", "swapped")


def test_three_point_in_metres_is_refused(tmp_path, capsys):
    p = tmp_path / "p.csv"
    p.write_text("x_mm,y_mm,z_mm\n0.400,-0.020,0.100\n0.450,-0.020,0.100\n0.420,0.030,0.100\n")
    assert main(["calibrate", "three-point", str(p)]) == 2
    _one_line_error(capsys, str(p), "x_mm,y_mm,z_mm", "metres")
    p.write_text("x_mm,y_mm,z_mm\n400,-20,100\n450,-20,100\n420,30,100\n")
    assert main(["calibrate", "three-point", str(p)]) == 0


# --------------------------------------------------------------------------- 9. CSV shape

def test_duplicate_column_name_is_refused(tmp_path, capsys):
    p = tmp_path / "dup.csv"
    p.write_text("id,row_px,col_px,x_mm,y_mm,x_mm\n" + "".join(
        f"{i},{r[0]},{r[1]},{r[2]},{r[3]},{r[2] + 1000}\n" for i, r in enumerate(TABLE1)))
    assert main(["calibrate", "nine-point", str(p)]) == 2
    _one_line_error(capsys, str(p), "x_mm", "2 times")


def test_a_row_with_more_fields_than_the_header_is_refused(tmp_path, capsys):
    lines = [",".join(str(x) for x in r) for r in TABLE1]
    lines[1] = "49.91,1,816.61,374.823,10.873"              # unquoted thousands separator
    p = tmp_path / "thousands.csv"
    p.write_text(HEADER + "\n" + "\n".join(lines) + "\n")
    assert main(["calibrate", "nine-point", str(p)]) == 2
    _one_line_error(capsys, str(p), "row 1", "5 fields", "header's 4")


@pytest.mark.parametrize("text, needle", [
    ('[{"row_px": 1, "col_px": 2, "x_mm": 3, "y_mm": 4}]', "looks like JSON; expected CSV with header " + HEADER),
    ("- {row_px: 1, col_px: 2, x_mm: 3, y_mm: 4}\n", "looks like YAML"),
    ("row_px;col_px;x_mm;y_mm\n1;2;3;4\n", "separated by semicolons"),
    ("row_px\tcol_px\tx_mm\ty_mm\n1\t2\t3\t4\n", "separated by tabs"),
])
def test_a_table_that_is_not_csv_says_what_is_expected(tmp_path, capsys, text, needle):
    p = tmp_path / "table.txt"
    p.write_text(text)
    assert main(["calibrate", "nine-point", str(p)]) == 2
    err = _one_line_error(capsys, needle)
    assert len(err) < 300


# --------------------------------------------------------------------------- 8. outputs

def test_output_never_replaces_an_input_and_needs_force_over_a_file(tmp_path, capsys):
    table = _csv(tmp_path, TABLE1)
    before = Path(table).read_text()
    assert main(["calibrate", "nine-point", table, "-o", table]) == 2
    _one_line_error(capsys, "input")
    assert Path(table).read_text() == before
    out = tmp_path / "cal.json"
    out.write_text("old")
    assert main(["calibrate", "nine-point", table, "-o", str(out)]) == 2
    _one_line_error(capsys, "--force")
    assert main(["calibrate", "nine-point", table, "-o", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["matrix"] and (tmp_path / "cal.json.1").read_text() == "old"
    img = tmp_path / "img.png"
    cv2.imwrite(str(img), np.full((64, 64), 160, np.uint8))
    before = img.read_bytes()
    assert main(["detect", str(img), "-o", str(img)]) == 2
    _one_line_error(capsys, "input")
    assert img.read_bytes() == before


def test_calibrate_into_a_closed_pipe_is_quiet(tmp_path):
    table = _csv(tmp_path, TABLE1)
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-m", "cell.cli", "calibrate", "nine-point", table, "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    p.stdout.close()                                # the reader went away before any output
    err = p.stderr.read().decode()
    p.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


# --------------------------------------------------------------------------- detect: reading

def _frame(layout=LAYOUT):
    img, truth = render_holes(layout, FAST_SHAPE, FAST_MM_PER_PX)
    return img, truth


def _detect_json(capsys, path, *extra):
    assert main(["detect", str(path), "--json", *extra]) == 0
    cap = capsys.readouterr()
    return json.loads(cap.out), cap.err


def test_truncated_jpeg_is_refused(tmp_path, capsys):
    img, _ = _frame()
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    p = tmp_path / "cut.jpg"
    p.write_bytes(buf.tobytes()[: len(buf) // 3])
    assert main(["detect", str(p), "--mm-per-px", str(FAST_MM_PER_PX)]) == 2
    _one_line_error(capsys, str(p), "truncated or corrupt image")
    p.write_bytes(buf.tobytes())                     # the whole file still reads
    out, _ = _detect_json(capsys, p, "--mm-per-px", str(FAST_MM_PER_PX))
    assert len(out["holes"]) == len(LAYOUT)


def test_truncated_png_is_one_line_without_libpng_noise(tmp_path, capsys):
    img, _ = _frame()
    ok, buf = cv2.imencode(".png", img)
    p = tmp_path / "cut.png"
    p.write_bytes(buf.tobytes()[: len(buf) // 2])
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "cell.cli", "detect", str(p)], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "libpng" not in r.stderr.split("image:")[0], r.stderr


def test_a_header_claiming_a_huge_image_is_refused_before_decoding(tmp_path, capsys):
    import struct
    import zlib

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    p = tmp_path / "bomb.png"
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 100000, 100000, 8, 0, 0, 0, 0))
                  + chunk(b"IDAT", zlib.compress(b"\x00" * 1000)) + chunk(b"IEND", b""))
    assert main(["detect", str(p)]) == 2
    _one_line_error(capsys, str(p), "100000x100000")


def test_a_directory_as_the_image_says_so(tmp_path, capsys):
    d = tmp_path / "frames.png"
    d.mkdir()
    assert main(["detect", str(d)]) == 2
    _one_line_error(capsys, "is a directory")


def test_multipage_tiff_says_only_the_first_page_was_read(tmp_path, capsys):
    img, _ = _frame()
    p = tmp_path / "pages.tif"
    assert cv2.imwritemulti(str(p), [img, 255 - img])
    out, err = _detect_json(capsys, p, "--mm-per-px", str(FAST_MM_PER_PX))
    assert any("2 pages" in n and "first" in n for n in out["notes"]) and "2 pages" in err


# --------------------------------------------------------------------------- 3. bit depth

def _key(h):
    keys = ("row_px", "col_px", "bore_px", "countersink_px", "complete", "size", "confidence")
    return tuple(h[k] for k in keys)


def test_8bit_detections_are_the_detectors_own(tmp_path, capsys):
    """The CLI adds keys but must not change a single number of ``detect_holes`` on 8-bit data."""
    img, _ = _frame()
    p = tmp_path / "f.png"
    cv2.imwrite(str(p), img)
    out, _ = _detect_json(capsys, p, "--mm-per-px", str(FAST_MM_PER_PX))
    direct = [h.to_json() for h in detect_holes(img, mm_per_px=FAST_MM_PER_PX)]
    assert [_key(h) for h in out["holes"]] == [_key(h) for h in direct] and len(direct) == len(LAYOUT)


@pytest.mark.parametrize("kind", ["10bit_png", "12bit_png", "float01_tif"])
def test_dim_high_bit_depth_images_are_scaled_by_their_data(tmp_path, capsys, kind):
    """10-bit data in a 16-bit PNG (plate ~660 DN) and a float 0..1 TIFF used to give 0 holes.
    They hold the same picture as the 8-bit frame, so the same holes must be found."""
    img, truth = _frame()
    if kind == "10bit_png":
        data, p = (img.astype(np.uint16) * 4), tmp_path / "f.png"
    elif kind == "12bit_png":
        data, p = (img.astype(np.uint16) * 16), tmp_path / "f.png"
    else:
        data, p = (img.astype(np.float32) / 255.0), tmp_path / "f.tif"
    assert cv2.imwrite(str(p), data)
    out, _ = _detect_json(capsys, p, "--mm-per-px", str(FAST_MM_PER_PX))
    holes = out["holes"]
    assert len(holes) == len(truth)
    for t in truth:
        h = min(holes, key=lambda h: np.hypot(h["row_px"] - t.row_px, h["col_px"] - t.col_px))
        assert np.hypot(h["row_px"] - t.row_px, h["col_px"] - t.col_px) < 0.3 and h["size"] == t.size
    assert out["notes"]                               # the scaling is said


def test_an_image_with_almost_no_range_is_refused(tmp_path, capsys):
    p = tmp_path / "dark.png"
    cv2.imwrite(str(p), (np.arange(100 * 100).reshape(100, 100) % 40).astype(np.uint16))
    assert main(["detect", str(p)]) == 2
    _one_line_error(capsys, "too dark to measure")


# --------------------------------------------------------------------------- 4./7. scale

@pytest.mark.parametrize("mm", ["17.5", "1.75e-5"])
def test_implausible_mm_per_px_is_refused(tmp_path, capsys, mm):
    img, _ = _frame()
    p = tmp_path / "f.png"
    cv2.imwrite(str(p), img)
    assert main(["detect", str(p), "--mm-per-px", mm]) == 2
    _one_line_error(capsys, "--mm-per-px", "mm/px")


def test_a_field_of_view_over_2m_is_refused(tmp_path, capsys):
    p = tmp_path / "f.png"
    cv2.imwrite(str(p), np.full((3000, 4000), 160, np.uint8))
    assert main(["detect", str(p), "--mm-per-px", "0.6"]) == 2          # 2.4 m across
    _one_line_error(capsys, "--mm-per-px", "m across")


@pytest.mark.parametrize("shape", [(1, 1), (2, 2), (3, 500), (7, 7), (200, 5)])
def test_an_image_too_small_for_a_hole_is_zero_holes_said_so(tmp_path, capsys, shape):
    p = tmp_path / "tiny.png"
    cv2.imwrite(str(p), np.full(shape, 128, np.uint8))
    for extra in (["--mm-per-px", "0.0175"], []):
        out, err = _detect_json(capsys, p, *extra)
        assert out["holes"] == [] and any("too small" in n for n in out["notes"])


def test_zero_holes_with_a_guessed_scale_says_so(tmp_path, capsys):
    p = tmp_path / "plate.png"
    cv2.imwrite(str(p), np.full((480, 640), 160, np.uint8))
    assert main(["detect", str(p)]) == 0
    assert "scale guessed" in capsys.readouterr().out


# --------------------------------------------------------------------------- 5./6. trust

def test_a_scale_2x_off_is_flagged_by_the_countersink_ratio(tmp_path, capsys):
    """M5 at half the true scale has the bore of an M2.5 but an M5's countersink/bore ratio
    (10.4/4.2 = 2.48 against M2.5's 5.5/2.05 = 2.68): the named size contradicts the rim."""
    img, _ = render_holes([(340.0, 450.0, "M5")], FAST_SHAPE, FAST_MM_PER_PX)
    p = tmp_path / "m5.png"
    cv2.imwrite(str(p), img)
    out, err = _detect_json(capsys, p, "--mm-per-px", str(FAST_MM_PER_PX))
    assert out["holes"][0]["size"] == "M5" and out["holes"][0]["size_consistent"] is True
    assert not out["holes"][0]["unconfirmed"]
    out, err = _detect_json(capsys, p, "--mm-per-px", str(FAST_MM_PER_PX / 2))
    h = out["holes"][0]
    assert h["size"] == "M2.5" and h["size_consistent"] is False and h["unconfirmed"]
    assert "is --mm-per-px right?" in err


def test_dark_dots_without_a_countersink_are_unconfirmed(tmp_path, capsys):
    img = np.full((600, 800), 170, np.uint8)
    for c in ((200, 300), (400, 500)):
        cv2.circle(img, c, 18, 30, -1, lineType=cv2.LINE_AA)
    p = tmp_path / "dots.png"
    cv2.imwrite(str(p), cv2.GaussianBlur(img, (5, 5), 1.2))
    out, _ = _detect_json(capsys, p, "--mm-per-px", "0.07")
    assert len(out["holes"]) == 2
    assert all(h["unconfirmed"] and "no countersink rim measured" in h["unconfirmed_reasons"] for h in out["holes"])
    assert main(["detect", str(p), "--mm-per-px", "0.07"]) == 0
    text = capsys.readouterr().out
    assert "2 unconfirmed" in text and text.count("unconfirmed: no countersink rim") == 2


def test_downsample_of_a_too_small_image_is_a_value_error_not_an_assertion():
    from perception.pyramid import downsample

    with pytest.raises(ValueError, match="smaller than the coarse search factor"):
        downsample(np.full((3, 500), 128, np.uint8), 8)
    assert downsample(np.full((16, 16), 128, np.uint8), 8).shape == (2, 2)


def test_a_jpeg_with_corrupt_scan_data_is_refused(tmp_path, capsys):
    """End-of-image marker intact, but restart markers where entropy data should be: libjpeg
    says "Corrupt JPEG data" on stderr and returns a frame; that frame must not be measured."""
    img, _ = _frame()
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    d = bytearray(buf.tobytes())
    sos = d.rfind(b"\xff\xda")
    for i in range(sos + 400, sos + 420):
        d[i] = 0xFF if i % 2 == 0 else 0xD3
    p = tmp_path / "bad.jpg"
    p.write_bytes(bytes(d))
    assert main(["detect", str(p)]) == 2
    _one_line_error(capsys, str(p), "truncated or corrupt image")
