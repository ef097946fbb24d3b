"""Robustness of ``screwcell panel import`` and panel files: each test is a drawing (written
with ezdxf in tmp_path) or a panel file that an earlier version read silently wrong, checked
against what the drawing says by hand (its coordinates, its callouts, the ISO sizes)."""
import ezdxf
import numpy as np
import pytest

from cell.cli import main
from models.errors import InputError
from models.panel import load_panel
from models.panel_import import import_panel


def _doc(units=4):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = units
    return doc, doc.modelspace()


def _rect(msp, x0, y0, w, h, **kw):
    msp.add_lwpolyline([(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)], close=True, dxfattribs=kw)


from drawing_files import _holes, _save  # noqa: E402 (shared with the other drawing tests)


# 1. a callout does not make a circle of any diameter a tapped hole
def test_callout_on_a_drawing_in_the_wrong_units_is_a_units_error(tmp_path):
    doc, msp = _doc(units=5)                       # marked cm, drawn in mm: 40 x 30 plate, 2.0 mm circles
    _rect(msp, 0, 0, 40, 30)
    for xy in ((8, 8), (32, 8), (8, 22), (32, 22)):
        msp.add_circle(xy, 1.0)
    msp.add_text("4x M2", dxfattribs={"height": 1}).set_placement((9, 9))
    with pytest.raises(InputError, match=r"\$INSUNITS.*are the drawing units right"):
        import_panel(_save(doc, tmp_path))        # old: a 400 x 300 mm plate with four M2 holes


def test_clearance_counterbore_and_misfit_callouts_are_no_tapped_holes(tmp_path):
    doc, msp = _doc()
    _rect(msp, 0, 0, 160, 80)
    msp.add_circle((20, 20), 1.25)                                  # a real M3 bore
    for xy in ((100, 20), (140, 20)):
        msp.add_circle(xy, 1.7)                                     # 3.4 mm clearance holes
    msp.add_text("2x %%c3.4 THRU FOR M3", dxfattribs={"height": 2.5}).set_placement((103, 23))
    msp.add_circle((100, 60), 2.25)                                 # 4.5 mm, 8 mm counterbore, for an M4 SHCS
    msp.add_circle((100, 60), 4.0)
    msp.add_mtext("%%c4.5 THRU\\P%%c8 CBORE\\PFOR M4 SHCS").set_location((105, 65))
    for xy in ((20, 60), (50, 60)):                                 # 3.0 mm: neither M4's bore 3.3 nor thread 4.0
        msp.add_circle(xy, 1.5)
    msp.add_mtext("2x M4").set_location((23, 63))
    res = import_panel(_save(doc, tmp_path))
    assert _holes(res) == [(20.0, 20.0, "M3")]
    assert any("neither the M4 tap-drill bore" in n for n in res.notes)
    assert any("plain hole" in n and "FOR M3" in n for n in res.notes)


def test_m2_drawn_at_its_nominal_diameter_is_not_m2_5(tmp_path):
    doc, msp = _doc()
    _rect(msp, 0, 0, 160, 80)
    msp.add_circle((20, 20), 1.25)
    msp.add_circle((80, 40), 1.0)                  # 2.0 mm: 0.04999.. from the 2.05 M2.5 bore, 0 from M2's thread
    path = _save(doc, tmp_path)
    assert _holes(import_panel(path)) == [(20.0, 20.0, "M3")]
    msp.add_text("M2", dxfattribs={"height": 2}).set_placement((82, 42))
    assert _holes(import_panel(_save(doc, tmp_path, "c.dxf"))) == [(20.0, 20.0, "M3"), (80.0, 40.0, "M2")]


# 2. round holes drawn without CIRCLE
def test_polyline_circles_ngons_and_half_arcs_are_holes(tmp_path):
    import math

    doc, msp = _doc()
    _rect(msp, 0, 0, 120, 80)
    msp.add_lwpolyline([(18.75, 20, 1), (21.25, 20, 1)], format="xyb", close=True)      # AutoCAD polyline circle
    msp.add_lwpolyline([(40 + 1.25 * math.cos(math.radians(a)), 20 + 1.25 * math.sin(math.radians(a)))
                        for a in range(0, 360, 10)], close=True)                       # 36-gon
    msp.add_arc((60, 20), 1.25, 0, 180)
    msp.add_arc((60, 20), 1.25, 180, 360)                                                # two half arcs
    p2 = msp.add_polyline2d([(78.75, 20), (81.25, 20)], close=True)
    for v in p2.vertices:
        v.dxf.bulge = 1
    sp = msp.add_spline(fit_points=[(100, 19), (101, 20), (100, 21), (99, 20), (100, 19)])
    sp.closed = True
    res = import_panel(_save(doc, tmp_path))
    assert _holes(res) == [(20.0, 20.0, "M3"), (40.0, 20.0, "M3"), (60.0, 20.0, "M3"), (80.0, 20.0, "M3")]
    assert any("SPLINE" in n for n in res.notes)


# 3. "Nx" never spreads to dowels
def test_nx_callout_does_not_take_dowels(tmp_path):
    doc, msp = _doc()
    _rect(msp, 0, 0, 160, 80)
    for xy in ((20, 20), (60, 20), (20, 60), (60, 60)):
        msp.add_circle(xy, 1.5)
    msp.add_text("4x M3", dxfattribs={"height": 2.5}).set_placement((23, 23))
    for xy in ((120, 20), (140, 60)):
        msp.add_circle(xy, 1.5)
    path_unmarked = _save(doc, tmp_path, "u.dxf")
    msp.add_text("2x %%c3 H7", dxfattribs={"height": 2.5}).set_placement((123, 23))
    res = import_panel(_save(doc, tmp_path))
    assert _holes(res) == sorted([(20.0, 20.0, "M3"), (60.0, 20.0, "M3"), (20.0, 60.0, "M3"), (60.0, 60.0, "M3")])
    with pytest.raises(InputError, match="more 3.000 mm circles than the callouts"):
        import_panel(path_unmarked)              # six circles, "4x": which four is not said


# 4. what CAD does not show is not imported
def test_hidden_layers_invisible_entities_and_frozen_inserts_are_left_out(tmp_path):
    doc, msp = _doc()
    doc.layers.add("OLD").off()
    doc.layers.add("FROZEN").freeze()
    doc.layers.add("CONSTR").dxf.plot = 0
    doc.layers.add("ALT").freeze()
    _rect(msp, 0, 0, 120, 80)
    msp.add_circle((20, 20), 1.25)
    msp.add_circle((40, 20), 1.25, dxfattribs={"layer": "OLD"})
    msp.add_circle((60, 20), 1.25, dxfattribs={"layer": "FROZEN"})
    msp.add_circle((80, 20), 1.25, dxfattribs={"layer": "CONSTR"})
    msp.add_circle((100, 20), 1.25, dxfattribs={"layer": "DEFPOINTS"})
    msp.add_circle((20, 60), 1.25).dxf.invisible = 1
    b = doc.blocks.new("H")
    b.add_circle((0, 0), 1.25)
    msp.add_blockref("H", (60, 60), dxfattribs={"layer": "ALT"})
    path = _save(doc, tmp_path)
    res = import_panel(path)
    assert _holes(res) == [(20.0, 20.0, "M3")]
    assert sum("left out" in n for n in res.notes) >= 5
    assert len(import_panel(path, layers=["0", "OLD"]).panel.holes) == 2      # named: read anyway


# 5. cut-outs: the countersink keeps its distance from inner contours and bores too
@pytest.mark.parametrize("kind", ["rect", "circle"])
def test_countersink_crossing_an_inner_cutout_is_refused(kind, tmp_path):
    doc, msp = _doc()
    _rect(msp, 0, 0, 120, 80)
    msp.add_circle((20, 20), 1.25)
    if kind == "rect":
        _rect(msp, 40, 20, 40, 40)
        msp.add_circle((38, 40), 1.25)          # 2 mm from the window's edge, countersink radius 3.15
    else:
        msp.add_circle((60, 40), 10)            # a 20 mm through bore
        msp.add_circle((60, 51.5), 1.25)        # 1.5 mm from its rim
    with pytest.raises(InputError, match="countersink crosses"):
        import_panel(_save(doc, tmp_path))


# 7. only plan-view circles
def test_circles_out_of_the_plan_view_are_left_out(tmp_path):
    doc, msp = _doc()
    _rect(msp, 0, 0, 120, 80)
    msp.add_circle((20, 20), 1.25)
    msp.add_circle((60, 40), 1.25, dxfattribs={"extrusion": (1, 0, 0)})
    msp.add_circle((80, 40), 1.25, dxfattribs={"extrusion": (0, 1, 1)})
    res = import_panel(_save(doc, tmp_path))
    assert _holes(res) == [(20.0, 20.0, "M3")] and any("plan view" in n for n in res.notes)


# 8. the output never replaces the drawing, nor an existing file without --force
def test_output_over_the_drawing_or_an_existing_file(tmp_path, capsys):
    doc, msp = _doc()
    _rect(msp, 0, 0, 120, 80)
    msp.add_circle((20, 20), 1.25)
    path = _save(doc, tmp_path)
    before = open(path, "rb").read()
    assert main(["panel", "import", path, "-o", path]) == 2
    assert open(path, "rb").read() == before
    out = tmp_path / "p.yaml"
    out.write_text("mine\n")
    assert main(["panel", "import", path, "-o", str(out)]) == 2 and out.read_text() == "mine\n"
    assert "--force" in capsys.readouterr().err
    assert main(["panel", "import", path, "-o", str(out), "--force"]) == 0
    assert (tmp_path / "p.yaml.1").read_text() == "mine\n" and len(load_panel(out).holes) == 1


# 9. far from the origin
def test_plate_a_million_km_from_the_origin(tmp_path):
    doc, msp = _doc()
    x0, y0 = -1e9, 2e9
    _rect(msp, x0, y0, 120, 80)
    msp.add_circle((x0 + 20, y0 + 20), 1.25)
    res = import_panel(_save(doc, tmp_path))
    assert (res.panel.width_mm, res.panel.height_mm) == (120, 80) and _holes(res) == [(20.0, 20.0, "M3")]


# 10. panel files: duplicate keys and booleans
@pytest.mark.parametrize("text, field", [
    ("holes: [{id: H1, x_mm: 60, x_mm: 90, y_mm: 20, size: M3}]", "holes[0].x_mm"),
    ("holes: [{id: H1, x_mm: true, y_mm: 20, size: M3}]", "holes[0].x_mm"),
    ("thickness_mm: true, holes: [{id: H1, x_mm: 20, y_mm: 20, size: M3}]", "panel.thickness_mm"),
    ("holes: [{id: H1, x_mm: 20, y_mm: 20, size: M3, countersink_mm: 60}]", "holes[0].countersink_mm"),
])
def test_panel_file_duplicate_keys_booleans_and_counterbores(text, field, tmp_path):
    p = tmp_path / "p.yaml"
    head = "name: p, width_mm: 120, height_mm: 80" + ("" if "thickness_mm" in text else ", thickness_mm: 5")
    p.write_text(f"panel: {{{head}, {text}}}\n")
    with pytest.raises(InputError) as e:
        load_panel(p)
    assert e.value.field == field


# 11. a counterbore is no countersink
def test_large_concentric_circle_is_refused_as_a_countersink(tmp_path):
    doc, msp = _doc()
    _rect(msp, 0, 0, 120, 80)
    msp.add_circle((60, 20), 1.25)
    msp.add_circle((60, 20), 5.0)
    with pytest.raises(InputError, match="counterbore"):
        import_panel(_save(doc, tmp_path))


# 12. messages
def test_messages_name_the_layer_the_contour_the_units_and_the_round_plate(tmp_path):
    doc, msp = _doc()
    _rect(msp, 0, 0, 200, 100)
    _rect(msp, 100, 20, 60, 50, layer="WIN")
    msp.add_circle((130, 45), 1.25)
    path = _save(doc, tmp_path)
    with pytest.raises(InputError, match="no layer 'NOPE' .*WIN"):
        import_panel(path, layers=["NOPE"])
    with pytest.raises(InputError, match="LWPOLYLINE on layer 'WIN' spanning"):
        import_panel(path)
    doc, msp = _doc(units=21)                      # US survey feet
    _rect(msp, 0, 0, 0.5, 0.25)
    msp.add_circle((0.1, 0.1), 1.25 / 304.8006096)
    res = import_panel(_save(doc, tmp_path, "ft.dxf"))
    assert res.panel.width_mm == pytest.approx(152.4003, abs=1e-3) and _holes(res)[0][2] == "M3"
    doc, msp = _doc(units=6)                       # a mm drawing marked metres
    _rect(msp, 0, 0, 120, 80)
    msp.add_circle((20, 20), 1.25)
    with pytest.raises(InputError, match="in Millimeters it would be 120 x 80 mm.*export again"):
        import_panel(_save(doc, tmp_path, "m.dxf"))
    doc, msp = _doc()
    msp.add_circle((0, 0), 50)
    msp.add_circle((20, 0), 1.25)
    with pytest.raises(InputError, match="circle outline\\) is not supported"):
        import_panel(_save(doc, tmp_path, "round.dxf"))


@pytest.mark.parametrize("rows, field, why", [
    ("id,x_mm,y_mm,size\nC1,30,20,M3\n#C2,90,20,M3\n", "line 3", "starting with '#'"),      # was screwed as hole '#C2'
    ("id,x_mm,y_mm,size,countersnk_mm\nC1,30,20,M3,6.3\n", "header", "unknown column 'countersnk_mm'"),  # was ignored
    ("id,x_mm,y_mm,size\nC1,30,20,M3,extra,more\n", "line 2", "more fields"),                 # were dropped
    ("id,x_mm,y_mm,size,x_mm\nC1,30,20,M3,150\n", "header", "appears twice"),                 # the last one won
])
def test_hole_csv_rows_and_columns(tmp_path, rows, field, why):
    from models.panel import panel_from_csv

    f = tmp_path / "holes.csv"
    f.write_text(rows)
    with pytest.raises(InputError, match=why) as e:
        panel_from_csv(f, 200, 100, 5)
    assert e.value.field == field


def test_overlap_check_finds_the_deepest_pair_on_a_large_panel():
    # the KD-tree check against the plain pairwise minimum on a random panel (independent: numpy n x n)
    from models.panel import Hole, Panel, validate_panel

    rng = np.random.default_rng(3)
    xy = rng.uniform(10, 390, (400, 2))
    holes = tuple(Hole(f"H{i}", float(x), float(y), "M2", 4.4) for i, (x, y) in enumerate(xy))
    rad = np.array([0.5 * h.countersink_mm for h in holes])
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    gap = d - rad[:, None] - rad[None, :]
    np.fill_diagonal(gap, np.inf)
    i, j = np.unravel_index(np.argmin(gap), gap.shape)
    assert gap[i, j] < 0                       # this draw has overlaps
    with pytest.raises(InputError) as e:
        validate_panel(Panel("r", 400, 400, 5, holes), "r")
    assert e.value.field == f"holes[{max(i, j)}] (H{max(i, j)})"
    assert f"'H{min(i, j)}'" in str(e.value)
    far = tuple(Hole(f"G{k}", 10.0 + 12 * (k % 30), 10.0 + 12 * (k // 30), "M2", 4.4) for k in range(900))
    assert validate_panel(Panel("g", 400, 400, 5, far), "g").holes == far
