"""``detect`` trust flags (second test round, area perception2): a bore between two tap drills
is not confirmed as the nearer size, and a confidence just below the threshold is not shown
rounded up to it. Inputs are generated here, in tmp_path."""
import json
import re

import cv2
import numpy as np

from cell.cli import main
from models.screw_sizes import SCREW_SIZES
from perception.cli import BORE_TOLERANCE, CONFIRM_MIN_CONFIDENCE, _hole_row
from perception.holes import DetectedHole

MM = 0.0175          # the station camera's scale
SHIFT = 4            # cv2 sub-pixel drawing: 1/16 px


def _disc(img, rc, d_mm, level):
    r, c = rc
    cv2.circle(img, (int(round(c * 2 ** SHIFT)), int(round(r * 2 ** SHIFT))), int(round(d_mm / 2 / MM * 2 ** SHIFT)),
               float(level), -1, lineType=cv2.LINE_AA, shift=SHIFT)


def _bores_image(tmp_path, holes):
    """A bright plate with bore/countersink pairs (mm) drawn at MM mm/px, like the tester's
    genbore.py, on a small frame."""
    img = np.full((900, 1800), 165.0, np.float32)
    for (bore, csk), rc in holes:
        _disc(img, rc, csk, 215)
        _disc(img, rc, bore, 22)
    img += np.random.default_rng(3).standard_normal(img.shape).astype(np.float32) * 2
    p = tmp_path / "bores.png"
    cv2.imwrite(str(p), np.clip(img + 0.5, 0, 255).astype(np.uint8))
    return str(p)


def test_a_bore_between_two_tap_drills_is_not_confirmed(tmp_path, capsys):
    # 2.7 mm with an M3.5-like countersink: 6.9 % off M3.5's 2.9 mm; 3.1 mm: 6.1 % off M4's 3.3;
    # a true M3.5 (2.9/8.2) must stay confirmed.
    holes = [((2.7, 7.6), (450.0, 300.0)), ((3.1, 8.8), (450.0, 900.0)), ((2.9, 8.2), (450.0, 1500.0))]
    for (bore, _), _rc in holes[:2]:
        nearest = min(SCREW_SIZES.values(), key=lambda s: abs(s.bore_mm - bore))
        assert abs(bore / nearest.bore_mm - 1) > BORE_TOLERANCE + 0.015       # by hand: 6.9 %, 6.1 %
    path = _bores_image(tmp_path, holes)
    assert main(["detect", path, "--mm-per-px", str(MM), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    found = sorted(out["holes"], key=lambda h: h["col_px"])
    assert len(found) == 3
    for h, ((bore, _), (r, c)) in zip(found, holes):
        assert abs(h["col_px"] - c) < 1 and abs(h["row_px"] - r) < 1
        assert abs(h["bore_px"] * MM - bore) < 0.03            # measured close to what was drawn
    m35, m4, good = found
    assert m35["size"] == "M3.5" and m4["size"] == "M4" and good["size"] == "M3.5"
    for h in (m35, m4):
        assert h["unconfirmed"] is True, h
        assert any(re.match(rf"bore \d\.\d{{3}} mm is \d\.\d % off the {re.escape(h['size'])} tap drill", r)
                   for r in h["unconfirmed_reasons"]), h["unconfirmed_reasons"]
        assert h["bore_consistent"] is False and abs(h["bore_mm"] - h["bore_px"] * MM) < 1e-3
    assert good["unconfirmed"] is False and good["bore_consistent"] is True, good
    assert main(["detect", path, "--mm-per-px", str(MM)]) == 0
    text = capsys.readouterr().out
    assert "off the M3.5 tap drill" in text and "off the M4 tap drill" in text


def test_without_a_scale_no_bore_is_judged(tmp_path, capsys):
    path = _bores_image(tmp_path, [((2.7, 7.6), (450.0, 300.0))])
    assert main(["detect", path, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert all(h["bore_consistent"] is None and not any("tap drill" in r for r in h["unconfirmed_reasons"])
               for h in out["holes"])


def _hole(conf):
    return DetectedHole(row_px=100.0, col_px=100.0, bore_px=2.5 / MM, countersink_px=6.3 / MM, complete=True,
                        size="M3", confidence=conf)


def test_a_confidence_just_below_the_threshold_is_not_shown_as_the_threshold():
    for conf in (0.497, 0.4996, 0.49999):
        reasons = _hole_row(_hole(conf), MM)["unconfirmed_reasons"]
        (text,) = [r for r in reasons if r.startswith("confidence")]
        shown = float(text.split()[1])
        assert shown < CONFIRM_MIN_CONFIDENCE, text
        assert abs(shown - conf) < 0.001, text
    assert _hole_row(_hole(0.5), MM)["unconfirmed"] is False
    assert "confidence 0.42 below 0.5" in _hole_row(_hole(0.42), MM)["unconfirmed_reasons"]
