"""``calibrate nine-point`` on a mirrored table (second test round, area perception2): a fit whose
2x2 part has a negative determinant maps the plate as its mirror image, so servoing on it moves
the wrong way. The station's camera, like the paper's Table 1 (u = Row, v = Column), gives a
positive determinant (Eq. 5 with positive scales: det = Sx Sy cos(theta) > 0), so only a
negative one is warned about. Inputs are generated here, in tmp_path."""
import json

import numpy as np
import pytest

from cell.cli import main

# Paper Table 1: Row (px), Column (px), X (mm), Y (mm).
from paper_table1 import TABLE1  # noqa: E402 (the paper's Table 1, one copy)
W, H = 3664, 2748     # the station camera's frame


def _csv(tmp_path, rows, name="t.csv"):
    p = tmp_path / name
    p.write_text("row_px,col_px,x_mm,y_mm\n" + "".join(",".join(repr(float(x)) for x in r) + "\n" for r in rows))
    return str(p)


def _det_by_hand(rows):
    D = np.column_stack([rows[:, :2], np.ones(len(rows))])
    A = np.linalg.lstsq(D, rows[:, 2:], rcond=None)[0].T
    return A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]


def _swap(rows):
    return rows[:, [1, 0, 2, 3]]


def _mirror_col(rows):
    out = rows.copy()
    out[:, 1] = (W - 1) - out[:, 1]
    return out


def _rot180(rows):
    out = rows.copy()
    out[:, 0] = (H - 1) - out[:, 0]
    out[:, 1] = (W - 1) - out[:, 1]
    return out


def test_table1_itself_is_not_a_mirror(tmp_path, capsys):
    assert _det_by_hand(TABLE1) > 0
    path = _csv(tmp_path, TABLE1)
    assert main(["calibrate", "nine-point", path, "--json"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["mirrored"] is False
    assert not any("mirror" in w for w in out["warnings"]) and "mirror" not in cap.err
    assert main(["calibrate", "nine-point", path]) == 0
    assert "mirror" not in capsys.readouterr().out


@pytest.mark.parametrize("make", [_swap, _mirror_col], ids=["row_col_swapped", "mirror_col"])
def test_a_mirrored_table_is_warned_about_in_text_and_json(tmp_path, capsys, make):
    rows = make(TABLE1)
    assert _det_by_hand(rows) < 0                     # the hand calculation: a mirror image
    path = _csv(tmp_path, rows)
    assert main(["calibrate", "nine-point", path]) == 0
    text = capsys.readouterr().out
    assert "warning: the fit is a mirror image" in text and "swapped" in text
    assert main(["calibrate", "nine-point", path, "--json"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["mirrored"] is True
    assert any("mirror image" in w for w in out["warnings"])
    assert "mirror image" in cap.err                  # --json also says it on stderr


def test_a_camera_turned_180_deg_is_a_rotation_not_a_mirror(tmp_path, capsys):
    rows = _rot180(TABLE1)
    assert _det_by_hand(rows) > 0
    assert main(["calibrate", "nine-point", _csv(tmp_path, rows), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mirrored"] is False and not any("mirror" in w for w in out["warnings"])
