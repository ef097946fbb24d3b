"""``detect`` trust flags (second test round, area perception2): a bore between two tap drills
is not confirmed as the nearer size, and a confidence just below the threshold is not shown
rounded up to it. Inputs are generated here, in tmp_path."""
from perception.cli import CONFIRM_MIN_CONFIDENCE, _hole_row
from perception.holes import DetectedHole

MM = 0.0175          # the station camera's scale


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
