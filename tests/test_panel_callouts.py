"""Callouts ``panel import`` read wrong in the second test round (tester's drawings in
/work/fuzz/round2/dw, rebuilt here in tmp_path). Each drawing's expectation is what it says by
hand: a dowel or fit callout marks a plain hole, an inch or fine thread is no screwcell size,
and the ISO table of ``models/screw_sizes.py`` (M3 bore 2.5 mm = M2.5 thread)."""

import ezdxf
import pytest
from ezdxf.math import Vec2
from ezdxf.render import mleader

from models.errors import InputError
from models.panel_import import import_panel


def _doc(version="R2010", units=4):
    doc = ezdxf.new(version)
    doc.header["$INSUNITS"] = units
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (160, 0), (160, 80), (0, 80)], close=True)
    return doc, msp


from drawing_files import _holes, _save  # noqa: E402 (shared with the other drawing tests)


def _dowels_and_m4(msp):
    """Two 2.5 mm circles (the M3 bore, or a 2.5 mm dowel hole) and one 3.3 mm M4 bore."""
    msp.add_circle((40, 40), 1.25)
    msp.add_circle((80, 40), 1.25)
    msp.add_circle((120, 40), 1.65)


ONLY_M4 = [(120.0, 40.0, "M4")]


# 1. callouts in MULTILEADER, DIMENSION, ATTRIB, LEADER+MTEXT and AutoCAD's \U+2205
def _mleader(msp, text, arrow=(41, 41), at=(50, 50)):
    ml = msp.add_multileader_mtext("Standard")
    ml.set_content(text)
    ml.add_leader_line(mleader.ConnectionSide.left, [Vec2(*arrow)])
    ml.build(insert=Vec2(*at))


@pytest.mark.parametrize("how", ["mleader", "dimension", "mtext_u2205", "text_u2205", "text_u2205_r2000"])
def test_dowel_callouts_in_every_entity_are_read(how, tmp_path):
    doc, msp = _doc("R2000" if how.endswith("r2000") else "R2018")
    _dowels_and_m4(msp)
    if how == "mleader":
        _mleader(msp, "2x \u00d82.5 H7")
    elif how == "dimension":
        msp.add_diameter_dim(center=(40, 40), radius=1.25, angle=45, text="2x <> H7", dimstyle="EZ_RADIUS").render()
    elif how == "mtext_u2205":
        msp.add_mtext("2x \\U+22052.5 H7", dxfattribs={"char_height": 2.5, "insert": (43, 43)})
    else:
        msp.add_text("2x \\U+22052.5 H7", dxfattribs={"height": 2.5}).set_placement((43, 43))
    res = import_panel(_save(doc, tmp_path))
    assert _holes(res) == ONLY_M4                 # old: M3 x2 + M4 -- the two dowel holes screwed
    assert any("plain hole" in n for n in res.notes)


@pytest.mark.parametrize("how", ["mleader", "attrib", "leader"])
def test_m2_5_callouts_in_mleader_attrib_and_leader_are_read(how, tmp_path):
    doc, msp = _doc()
    msp.add_circle((40, 40), 1.25)                # 2.5 mm: the M2.5 thread (and the M3 bore)
    if how == "mleader":
        _mleader(msp, "M2.5")
    elif how == "attrib":
        blk = doc.blocks.new("TAPHOLE")
        blk.add_attdef("THREAD", (2, 2), dxfattribs={"height": 2})
        msp.add_blockref("TAPHOLE", (40, 40)).add_attrib("THREAD", "M2.5", (42, 42), dxfattribs={"height": 2})
    else:                                         # the text 12.7 mm from the circle, the arrow on it
        msp.add_leader([(41, 41), (48, 48), (52, 48)])
        msp.add_mtext("M2.5x0.45-6H", dxfattribs={"char_height": 2.5, "insert": (52, 49)})
    assert _holes(import_panel(_save(doc, tmp_path))) == [(40.0, 40.0, "M2.5")]     # old: M3


# 2. fit, ream, dowel and "N HOLES" callouts without a diameter sign
@pytest.mark.parametrize("text", ["2x 2.5 H7", "2x 2,5H7", "2x 2.5 REAM", "2 HOLES DIA 2.5 H7", "2x 2.5 m6"])
def test_fit_callouts_without_a_diameter_sign_mark_plain_holes(text, tmp_path):
    doc, msp = _doc()
    _dowels_and_m4(msp)
    msp.add_text(text, dxfattribs={"height": 2.5}).set_placement((43, 43))
    assert _holes(import_panel(_save(doc, tmp_path))) == ONLY_M4      # old: M3 x2 (or x1) + M4


def test_one_dowel_callout_beside_two_bore_sized_circles_is_refused(tmp_path):
    doc, msp = _doc()
    _dowels_and_m4(msp)
    msp.add_text("DOWEL PIN 2.5 m6", dxfattribs={"height": 2.5}).set_placement((43, 43))
    with pytest.raises(InputError, match="DOWEL PIN 2.5 m6.*the drawing does not say"):
        import_panel(_save(doc, tmp_path))        # old: M3 x2 + M4; which other 2.5 is a dowel is unsaid


# 3. inch threads are no metric size
@pytest.mark.parametrize("text, d_in", [("4x #8-32 UNC", 0.164), ("4x #3-56 UNF", 0.082), ("4x #6-40 UNF", 0.113)])
def test_inch_thread_callouts_are_never_metric(text, d_in, tmp_path):
    doc, msp = _doc()
    for xy in ((20, 20), (60, 20), (20, 60), (60, 60)):
        msp.add_circle(xy, d_in * 25.4 / 2)       # 4.166 mm ~ M5 bore, 2.083 ~ M2.5, 2.870 ~ M3.5
    msp.add_circle((120, 40), 1.25)               # a real M3 bore, so the drawing has a hole
    msp.add_text(text, dxfattribs={"height": 2.5}).set_placement((23, 23))
    res = import_panel(_save(doc, tmp_path))
    assert _holes(res) == [(120.0, 40.0, "M3")]   # old: four M5 / M2.5 / M3.5 holes
    assert any("inch" in n and text in n for n in res.notes)


# 4. a fine pitch is not the screw's coarse thread
@pytest.mark.parametrize("text, r", [("4x M4x0.5", 2.0), ("4x M3x0.35", 1.5), ("4x M5x0.5", 2.1)])
def test_fine_pitch_callouts_are_left_out(text, r, tmp_path):
    doc, msp = _doc()
    for xy in ((20, 20), (60, 20), (20, 60), (60, 60)):
        msp.add_circle(xy, r)
    msp.add_text(text, dxfattribs={"height": 2.5}).set_placement((23, 23))
    with pytest.raises(InputError, match="fine thread"):
        import_panel(_save(doc, tmp_path))        # old: four coarse-thread holes of that size


def test_coarse_pitch_callout_still_works(tmp_path):
    doc, msp = _doc()
    for xy in ((20, 20), (60, 20), (20, 60), (60, 60)):
        msp.add_circle(xy, 1.5)
    msp.add_text("4x M3x0.5-6H", dxfattribs={"height": 2.5}).set_placement((23, 23))
    assert [h[2] for h in _holes(import_panel(_save(doc, tmp_path)))] == ["M3"] * 4


# 5. a callout a little out of reach, and one that is nowhere near
def test_callout_just_out_of_reach_takes_its_circle(tmp_path):
    doc, msp = _doc()
    msp.add_circle((40, 40), 1.25)
    msp.add_text("M2.5", dxfattribs={"height": 2.5}).set_placement((50, 50))   # 14.1 mm > 12.5 mm reach
    assert _holes(import_panel(_save(doc, tmp_path))) == [(40.0, 40.0, "M2.5")]     # old: M3


def test_ambiguous_circle_with_a_stray_callout_of_the_other_size_is_refused(tmp_path):
    doc, msp = _doc()
    msp.add_circle((40, 40), 1.25)                # M3 bore or M2.5 thread
    msp.add_text("M2.5", dxfattribs={"height": 2.5}).set_placement((120, 60))   # 85 mm away
    with pytest.raises(InputError, match="M3 tap-drill bore and also the M2.5 thread"):
        import_panel(_save(doc, tmp_path))        # old: M3, the callout "ignored"


# 6. count forms other than "Nx"
@pytest.mark.parametrize("text", ["4-M3", "M3 (4x)", "M3 - 4 PLCS", "4 HOLES M3"])
def test_other_count_forms(text, tmp_path):
    doc, msp = _doc()
    for xy in ((20, 20), (60, 20), (20, 60), (60, 60)):
        msp.add_circle(xy, 1.5)                   # 3.0 mm: the M3 thread, no bore: only a callout makes it a hole
    msp.add_text(text, dxfattribs={"height": 2.5}).set_placement((23, 23))
    assert [h[2] for h in _holes(import_panel(_save(doc, tmp_path)))] == ["M3"] * 4    # old: 1 of 4


# 7. a scale and a part number are no callouts
def test_scale_and_part_number_are_no_callouts(tmp_path):
    doc, msp = _doc()
    msp.add_circle((40, 40), 1.25)
    msp.add_circle((100, 40), 1.25)
    msp.add_text("M1:1", dxfattribs={"height": 2}).set_placement((43, 42))
    assert _holes(import_panel(_save(doc, tmp_path))) == [(40.0, 40.0, "M3"), (100.0, 40.0, "M3")]   # old: one
    doc, msp = _doc()
    msp.add_circle((20, 20), 1.25)
    msp.add_text("Part M4-2231", dxfattribs={"height": 2}).set_placement((24, 21))
    msp.add_text("DRAWING NO 4711-M3", dxfattribs={"height": 2}).set_placement((100, 5))
    assert _holes(import_panel(_save(doc, tmp_path, "t.dxf"))) == [(20.0, 20.0, "M3")]   # old: refused, "says M4"


# 8. the tolerance's edge
def test_shop_tap_drill_2_1_is_m2_5(tmp_path):
    doc, msp = _doc()
    msp.add_circle((40, 40), 1.05)                # 2.1 mm: 0.05000000000000027 from the 2.05 bore
    assert _holes(import_panel(_save(doc, tmp_path))) == [(40.0, 40.0, "M2.5")]     # old: no tapped holes
    msp.add_text("M2.5", dxfattribs={"height": 2}).set_placement((43, 42))
    assert _holes(import_panel(_save(doc, tmp_path, "c.dxf"))) == [(40.0, 40.0, "M2.5")]  # old: "a clearance hole?"


# 9. two callouts in one MTEXT
def test_two_callouts_in_one_mtext(tmp_path):
    doc, msp = _doc()
    msp.add_circle((20, 20), 1.25)
    msp.add_circle((30, 20), 1.25)
    msp.add_circle((20, 30), 1.65)
    msp.add_circle((30, 30), 1.65)
    msp.add_mtext("2x M3\\P2x M4", dxfattribs={"char_height": 2.5, "insert": (24, 26)})
    assert _holes(import_panel(_save(doc, tmp_path))) == [(20.0, 20.0, "M3"), (20.0, 30.0, "M4"),
                                                         (30.0, 20.0, "M3"), (30.0, 30.0, "M4")]   # old: refused


def test_mtext_detail_lines_do_not_become_plain_callouts(tmp_path):
    doc, msp = _doc()
    msp.add_circle((20, 20), 1.25)
    msp.add_circle((20, 20), 3.15)
    msp.add_mtext("M3\\P%%c6.3 x 90%%d CSK", dxfattribs={"char_height": 2.5, "insert": (24, 24)})
    assert _holes(import_panel(_save(doc, tmp_path))) == [(20.0, 20.0, "M3")]


# 10. many holes against many cut-outs (the check now looks only at cut-outs near each hole: its
# speed is in the commit and docs/panel-import.md, not asserted here; what is tested is that the
# index still finds the one cut-out a countersink crosses among 250)
def _many(tmp_path, extra=None):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (760, 0), (760, 610), (0, 610)], close=True)
    for i in range(50):
        for j in range(40):
            x, y = 10 + 15 * i, 10 + 15 * j
            msp.add_circle((x, y), 1.25)
            if j % 4 == 0 and i % 2 == 0:         # 250 small cut-outs between the holes
                msp.add_lwpolyline([(x + 5, y + 5), (x + 10, y + 5), (x + 10, y + 10), (x + 5, y + 10)], close=True)
    if extra:
        msp.add_circle(extra, 1.25)
    return _save(doc, tmp_path, "many_extra.dxf" if extra else "many.dxf")


def test_many_holes_and_cutouts(tmp_path):
    assert len(import_panel(_many(tmp_path)).panel.holes) == 2000
    # one more M3 bore beside a cut-out among the 250: its 6.3 mm countersink crosses it
    with pytest.raises(InputError, match="countersink crosses an inner closed contour"):
        import_panel(_many(tmp_path, extra=(379.0, 312.5)))
