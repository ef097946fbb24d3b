"""``screwcell panel import`` on DXF drawings written with ezdxf: layers, blocks (rotated,
scaled, nested, MINSERT arrays), units, noise entities, callouts, and every bad drawing as a
one-line error. Expected positions are hand calculations from the coordinates drawn."""
import math
import os

import ezdxf
import numpy as np
import pytest

from cell.cli import main
from models.errors import InputError
from models.panel import load_panel
from models.panel_import import import_panel
from models.screw_sizes import SCREW_SIZES


def _doc(units=4):
    doc = ezdxf.new("R2010")
    doc.units = units
    doc.header["$INSUNITS"] = units
    return doc


def _rect(msp, x0, y0, w, h, layer="0"):
    msp.add_lwpolyline([(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)], close=True,
                       dxfattribs={"layer": layer})


def _hole(msp, x, y, size, csk=True, layer="0", k=1.0):
    s = SCREW_SIZES[size]
    msp.add_circle((x, y), s.bore_mm / 2 / k, dxfattribs={"layer": layer})
    if csk:
        msp.add_circle((x, y), s.countersink_mm / 2 / k, dxfattribs={"layer": layer})


def _noise(msp, doc):
    msp.add_text("RADAR MOUNT PLATE", dxfattribs={"height": 5}).set_placement((10, -30))
    msp.add_mtext("Material: AlMg3\nAll dims in mm").set_location((150, -30))
    dim = msp.add_linear_dim(base=(0, -15), p1=(0, 0), p2=(300, 0))
    dim.render()
    for dx, dy in ((-3, 0), (0, -3)):          # a centre mark: two short crossing lines
        msp.add_line((100 + dx, 40 + dy), (100 - dx, 40 - dy))
    msp.add_line((0, -50), (300, -50))         # a stray construction line


def _save(doc, tmp_path, name="d.dxf"):
    p = tmp_path / name
    doc.saveas(p)
    return str(p)


def _by_pos(panel):
    return {(round(h.x_mm, 3), round(h.y_mm, 3)): h for h in panel.holes}


def test_plain_drawing_with_noise_and_left_out_circles(tmp_path, capsys):
    doc = _doc()
    msp = doc.modelspace()
    _rect(msp, 0, 0, 300, 150)
    holes = {(20, 20): "M3", (100, 40): "M2", (150, 75): "M4", (280, 130): "M5", (200, 30): "M2.5", (60, 110): "M3.5"}
    for (x, y), s in holes.items():
        _hole(msp, x, y, s)
    msp.add_circle((250, 75), 3.4 / 2)          # M3 clearance hole
    msp.add_circle((40, 75), 6.0 / 2)           # dowel
    _noise(msp, doc)
    path = _save(doc, tmp_path)
    out = tmp_path / "p.yaml"
    assert main(["panel", "import", path, "-o", str(out), "--thickness-mm", "6"]) == 0
    cap = capsys.readouterr()
    assert "3.400 mm" in cap.err and "6.000 mm" in cap.err and "left out" in cap.err
    panel = load_panel(out)
    assert (panel.width_mm, panel.height_mm, panel.thickness_mm) == (300, 150, 6)
    got = _by_pos(panel)
    assert set(got) == set(holes)
    for xy, s in holes.items():
        assert got[xy].size == s and got[xy].countersink_mm == pytest.approx(SCREW_SIZES[s].countersink_mm)
    assert oct(os.stat(out).st_mode & 0o777) == oct(0o644 & ~_umask())


def _umask():
    old = os.umask(0)
    os.umask(old)
    return old


def test_vertical_outline_is_turned_and_said(tmp_path, capsys):
    doc = _doc()
    msp = doc.modelspace()
    x0, y0 = 1000.0, 500.0
    _rect(msp, x0, y0, 150, 300)
    pts = [(1020.0, 530.0, "M3"), (1100.0, 760.0, "M4")]
    for x, y, s in pts:
        _hole(msp, x, y, s, csk=False)
    res = import_panel(_save(doc, tmp_path))
    assert any("vertical" in n for n in res.notes)
    assert (res.panel.width_mm, res.panel.height_mm) == (300, 150)
    got = _by_pos(res.panel)
    # turned -90 deg: (x, y) -> (y - y0, x0 + 150 - x)
    for x, y, s in pts:
        assert got[(y - y0, x0 + 150 - x)].size == s


def test_inch_drawing_comes_in_in_mm(tmp_path):
    doc = _doc(units=1)
    msp = doc.modelspace()
    _rect(msp, 0, 0, 10, 6)
    _hole(msp, 1, 1, "M3", k=25.4)
    _hole(msp, 9, 5, "M5", k=25.4)
    res = import_panel(_save(doc, tmp_path))
    assert res.panel.width_mm == pytest.approx(254.0) and res.panel.height_mm == pytest.approx(152.4)
    got = _by_pos(res.panel)
    assert got[(25.4, 25.4)].size == "M3" and got[(228.6, 127.0)].size == "M5"
    assert got[(25.4, 25.4)].countersink_mm == pytest.approx(6.3)


def test_blocks_rotated_scaled_nested_and_arrays(tmp_path):
    doc = _doc()
    msp = doc.modelspace()
    _rect(msp, 0, 0, 400, 200, layer="OUTLINE")
    m4 = doc.blocks.new("HOLE_M4")
    m4.add_circle((0, 0), 3.3 / 2)
    m4.add_circle((0, 0), 9.4 / 2)
    half = doc.blocks.new("HALF_M3")          # drawn at half size, inserted at scale 2
    half.add_circle((5, 0), 2.5 / 4)          # off-centre: the insert's rotation moves it
    pair = doc.blocks.new("PAIR")             # nested: two M4 holes 20 mm apart
    pair.add_blockref("HOLE_M4", (0, 0))
    pair.add_blockref("HOLE_M4", (20, 0))
    msp.add_blockref("HALF_M3", (100, 100), dxfattribs={"xscale": 2, "yscale": 2, "rotation": 90, "layer": "HOLES"})
    msp.add_blockref("PAIR", (300, 150), dxfattribs={"rotation": 180, "layer": "HOLES"})
    arr = msp.add_blockref("HOLE_M4", (50, 30), dxfattribs={"layer": "HOLES"})
    arr.grid(size=(2, 3), spacing=(40, 25))   # 2 rows 40 mm apart, 3 columns 25 mm apart
    res = import_panel(_save(doc, tmp_path))
    got = _by_pos(res.panel)
    # HALF_M3: (5, 0) scaled 2 -> (10, 0), turned 90 -> (0, 10), at (100, 100)
    assert got[(100.0, 110.0)].size == "M3"
    # PAIR turned 180 at (300, 150): (0, 0) -> (300, 150), (20, 0) -> (280, 150)
    assert got[(300.0, 150.0)].size == "M4" and got[(280.0, 150.0)].size == "M4"
    array = [(50 + 25 * c, 30 + 40 * r) for r in range(2) for c in range(3)]
    assert all(got[(float(x), float(y))].size == "M4" for x, y in array)
    assert len(res.panel.holes) == 1 + 2 + 6
    assert got[(300.0, 150.0)].countersink_mm == pytest.approx(9.4)


def test_lines_and_arcs_outline_and_callouts(tmp_path):
    doc = _doc()
    msp = doc.modelspace()
    W, H, r = 300.0, 150.0, 10.0
    msp.add_line((r, 0), (W - r, 0))
    msp.add_arc((W - r, r), r, 270, 360)
    msp.add_line((W, r), (W, H - r))
    msp.add_arc((W - r, H - r), r, 0, 90)
    msp.add_line((W - r, H), (r, H))
    msp.add_arc((r, H - r), r, 90, 180)
    msp.add_line((0, H - r), (0, r))
    msp.add_arc((r, r), r, 180, 270)
    for x in (50, 100, 150, 200):              # M3 drawn at its nominal 3.0 mm, one "4x M3" callout
        msp.add_circle((x, 50), 1.5)
    msp.add_text("4x M3", dxfattribs={"height": 2.5}).set_placement((52, 54))
    msp.add_circle((250, 100), 2.0)            # 4.0 mm circle: a size only through its callout
    msp.add_mtext("M4").set_location((254, 104))
    msp.add_circle((250, 20), 2.0)             # the same circle without a callout: left out
    res = import_panel(_save(doc, tmp_path))
    assert (res.panel.width_mm, res.panel.height_mm) == (W, H)
    got = _by_pos(res.panel)
    assert [got[(float(x), 50.0)].size for x in (50, 100, 150, 200)] == ["M3"] * 4
    assert got[(250.0, 100.0)].size == "M4"
    assert (250.0, 20.0) not in got and (250.0, 20.0, 4.0) in [tuple(round(v, 3) for v in c) for c in res.left_out]


def test_layers_pick_the_plate_out_of_a_title_block(tmp_path):
    doc = _doc()
    msp = doc.modelspace()
    _rect(msp, -100, -100, 600, 420, layer="TITLE")    # the sheet frame: larger than the plate
    _rect(msp, 0, 0, 300, 150, layer="OUTLINE")
    _hole(msp, 30, 30, "M3", layer="HOLES")
    msp.add_circle((450, 250), 1.25, dxfattribs={"layer": "TITLE"})   # a 2.5 mm circle in the title block
    path = _save(doc, tmp_path)
    res = import_panel(path, layers=["OUTLINE", "holes"])
    assert (res.panel.width_mm, res.panel.height_mm) == (300, 150) and len(res.panel.holes) == 1
    res2 = import_panel(path, layers=["OUTLINE,HOLES"])
    assert len(res2.panel.holes) == 1


def _bad(kind, tmp_path):
    doc = _doc()
    msp = doc.modelspace()
    if kind != "no_outline":
        _rect(msp, 0, 0, 200, 100)
    if kind == "no_holes":
        msp.add_circle((50, 50), 3.0)
    elif kind == "overlap":
        _hole(msp, 50, 50, "M3")
        _hole(msp, 54, 50, "M3")
    elif kind == "off_outline":
        _hole(msp, 50, 50, "M3")
        _hole(msp, 250, 50, "M3")
    elif kind == "countersink_crosses_edge":
        _hole(msp, 2.0, 50, "M3")
    elif kind == "callout_conflict":
        _hole(msp, 50, 50, "M3")
        msp.add_text("M4", dxfattribs={"height": 2}).set_placement((53, 53))
    else:
        _hole(msp, 50, 50, "M3")
    if kind == "units_missing":
        doc.header["$INSUNITS"] = 0
    if kind == "units_wrong":           # a mm drawing marked as metres (ezdxf's own default)
        doc.header["$INSUNITS"] = 6
    path = _save(doc, tmp_path)
    if kind == "garbage":
        with open(path, "r+b") as f:
            f.seek(200)
            f.write(b"\xff\x00garbage" * 40)
    return path


BAD = {
    "no_outline": "outline: no closed contour",
    "no_holes": "holes: no tapped holes",
    "units_missing": "$INSUNITS: drawing units missing",
    "overlap": "countersink overlaps",
    "off_outline": "lies off the plate outline",
    "countersink_crosses_edge": "crosses the outline",
    "callout_conflict": "callout says M4",
    "garbage": "not a readable DXF",
    "units_wrong": "are the drawing units right? ($INSUNITS says Meters",
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_bad_drawings_are_one_line_errors(kind, tmp_path, capsys):
    path = _bad(kind, tmp_path)
    assert main(["panel", "import", path, "-o", str(tmp_path / "p.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 or all(e.startswith("screwcell: note:") for e in err[:-1])
    assert err[-1].startswith(f"screwcell: error: {path}") and BAD[kind] in err[-1], err[-1]
    assert not (tmp_path / "p.yaml").exists()


def test_units_flag_for_a_unitless_drawing(tmp_path):
    path = _bad("units_missing", tmp_path)
    assert len(import_panel(path, units="mm").panel.holes) == 1
    with pytest.raises(InputError, match="25.4|units"):
        import_panel(_bad("ok", tmp_path), units="inch")      # the drawing says mm


def test_imported_panel_plans_simulates_and_shows(tmp_path, capsys):
    import json

    from cell.scenario import load_scenario, panel_path
    from cell.station import sample_truth

    doc = _doc()
    msp = doc.modelspace()
    _rect(msp, 0, 0, 200, 100)
    for x, y, s in ((30, 30, "M3"), (90, 60, "M4"), (160, 40, "M2.5")):
        _hole(msp, x, y, s)
    out = tmp_path / "imp.yaml"
    assert main(["panel", "import", _save(doc, tmp_path), "--output", str(out), "--name", "imp"]) == 0
    assert "3 holes (M2.5 x1, M3 x1, M4 x1)" in capsys.readouterr().out
    assert main(["plan", str(out), "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert sorted(plan["sequence"]) == ["H1", "H2", "H3"]
    scen = tmp_path / "s.yaml"
    scen.write_text(f"panel: {out}\n")
    sc = load_scenario(str(scen))
    truth = sample_truth(sc, load_panel(panel_path(sc)))
    assert set(truth.hole_xyz_W) == {"H1", "H2", "H3"}
    png = tmp_path / "imp.png"
    assert main(["panel", "show", str(out), "--out", str(png)]) == 0
    assert png.stat().st_size > 5000
    assert math.isclose(load_panel(out).hole("H1").x_mm, 30.0)
    assert np.allclose(load_panel(out).xy(), [[30, 30], [160, 40], [90, 60]])


def test_mirrored_inserts_old_polylines_full_arcs_and_ellipses(tmp_path):
    doc = _doc()
    msp = doc.modelspace()
    msp.add_polyline2d([(0, 0), (300, 0), (300, 150), (0, 150)], close=True)
    b = doc.blocks.new("H")
    b.add_circle((10, 5), 1.25)
    b.add_circle((10, 5), 3.15)
    msp.add_blockref("H", (100, 50), dxfattribs={"xscale": -1})       # mirrored: (10, 5) -> (90, 55)
    msp.add_arc((200, 100), 1.65, 0, 360)                              # a full arc is a circle: M4
    e = doc.blocks.new("E")
    e.add_circle((0, 0), 1.25)
    msp.add_blockref("E", (250, 30), dxfattribs={"xscale": 2, "yscale": 1})   # uneven scale: an ellipse
    c = msp.add_circle((-250, 120), 1.25)                              # OCS with -Z: x mirrored in the world
    c.dxf.extrusion = (0, 0, -1)
    res = import_panel(_save(doc, tmp_path))
    got = _by_pos(res.panel)
    assert set(got) == {(90.0, 55.0), (200.0, 100.0), (250.0, 120.0)}
    assert got[(90.0, 55.0)].countersink_mm == pytest.approx(6.3) and got[(200.0, 100.0)].size == "M4"
    assert any("ellipse" in n for n in res.notes)


def test_loops_survive_dangling_chains_touching_them():
    from models.drawing import chain_loops

    segs = [([(0, 0), (300, 0)], "0"), ([(300, 0), (300, 150)], "0"), ([(300, 150), (0, 150)], "0"),
            ([(0, 150), (0, 0)], "0")]
    tail = [(0.0, 0.0)] + [(-0.1 * i, -1e-4 * i * i) for i in range(1, 2001)]     # 2000 pieces off a corner
    segs += [([tail[i], tail[i + 1]], "0") for i in range(2000)]
    segs += [([(10, 10), (20, 10)], "0"), ([(20, 10), (15, 20)], "0"), ([(15, 20), (10, 10)], "0")]
    segs += [([(50, 50), (60, 60)], "0"), ([(50, 60), (60, 50)], "0")]              # a centre mark
    loops = sorted(chain_loops(segs), key=lambda c: -c.area)
    assert [round(c.area, 6) for c in loops] == [45000.0, 50.0]                  # 300 x 150, and 10 x 10 / 2


def test_a_hole_in_a_cutout_is_off_the_plate(tmp_path, capsys):
    doc = _doc()
    msp = doc.modelspace()
    _rect(msp, 0, 0, 200, 100, layer="OUTLINE")
    _rect(msp, 100, 20, 60, 50, layer="CUTOUT")           # a window through the plate
    _hole(msp, 30, 30, "M3", layer="HOLES")
    _hole(msp, 130, 45, "M3", layer="HOLES")              # inside the window
    path = _save(doc, tmp_path)
    assert main(["panel", "import", path, "-o", str(tmp_path / "p.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "(130.000, 45.000)" in err and "cut-out" in err
    assert len(import_panel(path, layers=["OUTLINE", "HOLES"]).panel.holes) == 2
