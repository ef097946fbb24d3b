"""A panel from a CAD drawing: plate outline, frame {F} and tapped holes (``panel import``).

The outline is the largest closed contour. {F} puts its origin at the outline's lower-left
corner with X along the long edge (the frame the three-point method probes), so a plate drawn
upright or at an angle is turned, and the turn is reported. A circle is a tapped hole when its
diameter is a size's tap-drill bore (``models/screw_sizes.py``) within a tolerance, or when a
thread callout (``M3``, ``4x M4``) sits beside it; a larger concentric circle is the countersink.
Everything else is listed and left out: a clearance hole or dowel must not be screwed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .drawing import Geometry, clean, collect, read_dxf
from .errors import InputError
from .panel import EDGE_CLEARANCE_MM, MAX_COUNTERSINK_OVER_HEAD, Hole, Panel, validate_panel
from .callouts import (CALLOUT, CLEARANCE_FOR, DIAMETER, INCH, LEADING_COUNT, PLAUSIBLE_UNITS,  # noqa: F401
                       _assign_callouts, _callouts, _fits_callout, _near, _size_for_bore, _units_that_fit)
from .screw_sizes import SCREW_SIZES

TAP_TOLERANCE_MM = 0.05     # |drawn bore - tap-drill bore| accepted as that size
CONCENTRIC_MM = 0.01        # circles whose centres are this close are one hole
DEFAULT_THICKNESS_MM = 5.0
MAX_PLATE_MM = 5000.0       # a longer outline is a units mistake (a mm drawing marked as metres) ...
MIN_PLATE_MM = 5.0          # ... and a shorter one too (a mm drawing marked as micrometres)
RECT_FILL = 0.98            # outline area / bounding rectangle below this: "not a rectangle"


@dataclass
class ImportResult:
    panel: Panel
    notes: list = field(default_factory=list)      # what the user must know (stderr)
    rotation_deg: float = 0.0                      # drawing -> {F}
    origin_drawing_mm: tuple = (0.0, 0.0)          # {F} origin in drawing coordinates (mm)
    units: str = ""
    left_out: list = field(default_factory=list)   # (x, y, d) of circles that are no tapped hole


def _clusters(circles):
    """Groups of concentric circles (centres within CONCENTRIC_MM), each sorted by diameter."""
    cells = {}
    groups = []
    for c in sorted(circles, key=lambda c: c.d):
        kx, ky = round(c.x / CONCENTRIC_MM), round(c.y / CONCENTRIC_MM)
        home = None
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for g in cells.get((kx + dx, ky + dy), ()):
                    if math.hypot(groups[g][0].x - c.x, groups[g][0].y - c.y) <= CONCENTRIC_MM:
                        home = g
        if home is None:
            home = len(groups)
            groups.append([])
            cells.setdefault((kx, ky), []).append(home)
        if not any(abs(o.d - c.d) < 1e-6 for o in groups[home]):   # a circle drawn twice is one
            groups[home].append(c)
    return groups


def _min_area_frame(xy):
    """(angle, W, H): the rotation angle (rad) of the outline's minimum-area bounding rectangle,
    chosen so that its long edge lies along X, the smallest such turn."""
    hull = _convex_hull(xy)
    best = None
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        if math.hypot(b[0] - a[0], b[1] - a[1]) <= 1e-6:
            continue                 # a repeated hull point (absolute: allclose's rtol is metres at 1e9 mm)
        ang = math.atan2(b[1] - a[1], b[0] - a[0]) % (math.pi / 2)
        R = _rot(-ang)
        p = hull @ R.T
        w, h = np.ptp(p[:, 0]), np.ptp(p[:, 1])
        if best is None or w * h < best[1] * best[2] * (1 - 1e-9):
            best = (ang, w, h)
    if best is None:
        raise InputError(None, "outline", "the outline has no area (all its points coincide)")
    ang, w, h = best
    if h > w * (1 + 1e-9):
        ang, w, h = ang + math.pi / 2, h, w
    ang = (ang + math.pi / 2) % math.pi - math.pi / 2          # (-90, 90] deg
    if abs(abs(ang) - math.pi / 2) < 1e-9:
        ang = math.pi / 2
    if abs(ang) < 1e-9:
        ang = 0.0
    return ang, float(w), float(h)


def _convex_hull(xy):
    """Andrew's monotone chain, in float64 (OpenCV's hull is float32: micrometres lost far out)."""
    pts = sorted(set(map(tuple, np.asarray(xy, float))))
    if len(pts) < 3:
        return np.array(pts, float)

    def half(points):
        h = []
        for p in points:
            while len(h) >= 2 and ((h[-1][0] - h[-2][0]) * (p[1] - h[-2][1])
                                   - (h[-1][1] - h[-2][1]) * (p[0] - h[-2][0])) <= 0:
                h.pop()
            h.append(p)
        return h[:-1]
    return np.array(half(pts) + half(pts[::-1]), float)


def _rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _inside(poly, p) -> bool:
    x, y = poly[:, 0], poly[:, 1]
    x2, y2 = np.roll(x, -1), np.roll(y, -1)
    cross = (y > p[1]) != (y2 > p[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x + (p[1] - y) * (x2 - x) / (y2 - y)
    return bool(np.count_nonzero(cross & (p[0] < xs)) % 2)


def _edge_distance(poly, p) -> float:
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
    return float(np.min(np.hypot(*(a + ab * t[:, None] - p).T)))


def _contour_label(c) -> str:
    lo, hi = c.xy.min(axis=0), c.xy.max(axis=0)
    return (f"the {c.kind} on layer {c.layer!r} spanning ({lo[0]:.2f}, {lo[1]:.2f}) to ({hi[0]:.2f}, {hi[1]:.2f}) "
            "mm in the drawing")


def _units_fix(W, H, k, units) -> str:
    """How to fix a drawing marked with the wrong units: in which units its outline would be a
    plate, and that --units does not override a drawing's own $INSUNITS."""
    from .drawing import UNIT_MM, _unit_label

    hint = ""
    if W is not None:
        fits = [c for c in PLAUSIBLE_UNITS if abs(UNIT_MM[c] - k) > 1e-9 * k
                and W / k * UNIT_MM[c] <= MAX_PLATE_MM and H / k * UNIT_MM[c] >= MIN_PLATE_MM]
        if fits:
            c = fits[0]
            hint = f"; in {_unit_label(c)} it would be {W / k * UNIT_MM[c]:.6g} x {H / k * UNIT_MM[c]:.6g} mm"
    return (f"{hint}; --units only sets the units of a drawing without them: set the drawing's units in CAD "
            "(INSUNITS) and export again")


def import_panel(path, layers=(), name=None, thickness_mm=None, units=None,
                 tolerance_mm=TAP_TOLERANCE_MM) -> ImportResult:
    """Read a DXF drawing into a validated Panel (see the module docstring)."""
    from pathlib import Path

    src = str(path)
    layers = [s.strip() for item in (layers or ()) for s in str(item).split(",") if s.strip()]
    if not (math.isfinite(tolerance_mm) and 0 < tolerance_mm < 0.2):
        raise InputError(src, "--tolerance-mm", f"must be in (0, 0.2) mm (tap-drill bores differ by 0.4 mm), got {tolerance_mm}")
    doc, k, unit_label = read_dxf(path, units)
    g: Geometry = collect(doc, k, layers, src)
    where = f" on layer(s) {', '.join(layers)}" if layers else ""
    known = {clean(l.dxf.name).upper(): clean(l.dxf.name) for l in doc.layers}
    known.update({n.upper(): n for n in g.layer_names})
    missing = [n for n in layers if n.upper() not in known]
    if missing:
        raise InputError(src, "--layer", f"the drawing has no layer {missing[0]!r} (its layers: "
                                         f"{', '.join(sorted(known.values(), key=str.upper))})")
    notes = []
    for why, n in g.hidden.items():
        notes.append(f"{n} entit{'y' if n == 1 else 'ies'} left out: {why}, not shown or plotted in CAD"
                     + ("" if why.startswith("invisible") else " (name the layer with --layer to read it anyway)"))
    for t, n in g.not_plan.items():
        notes.append(f"{n} {t}(s) left out: drawn in a plane other than the plan view (extrusion not +-Z)")
    if g.skipped.get("SPLINE"):
        notes.append(f"{g.skipped['SPLINE']} SPLINE(s) left out: a spline is not read (a hole drawn as a closed "
                     "spline is not imported: draw it as a CIRCLE)")
    if g.skipped.get("ELLIPSE"):
        notes.append(f"{g.skipped['ELLIPSE']} ellipse(s) or partial ellipse(s) left out (a circle in a block scaled "
                     "unevenly is an ellipse, not a drilled hole)")
    biggest = max(g.circles, key=lambda c: c.d, default=None)
    round_plate = (f": the largest shape is a circle of {biggest.d:.6g} mm at ({biggest.x:.2f}, {biggest.y:.2f}) "
                   "mm, and a round plate (a circle outline) is not supported") if biggest and biggest.d >= MIN_PLATE_MM else ""
    if not g.contours:
        raise InputError(src, "outline", f"no closed contour{where} (closed LWPOLYLINE or POLYLINE, or LINEs and "
                                         f"ARCs that close): the plate outline is missing{round_plate}")
    outline = max(g.contours, key=lambda c: c.area)
    if outline.area <= 0:
        raise InputError(src, "outline", "the largest closed contour has no area")
    if round_plate and math.pi * biggest.d ** 2 / 4 > outline.area and \
            math.hypot(*(outline.xy.mean(axis=0) - (biggest.x, biggest.y))) < biggest.d / 2:
        raise InputError(src, "outline", f"the largest closed contour lies inside a larger circle{round_plate}")
    try:
        ang, W, H = _min_area_frame(outline.xy)
    except InputError as e:
        raise InputError(src, e.field, e.message) from None
    R = _rot(-ang)
    rot_xy = outline.xy @ R.T
    lo = rot_xy.min(axis=0)
    origin = R.T @ lo                       # {F} origin in drawing mm
    to_F = lambda p: (np.asarray(p, float) @ R.T) - lo
    deg = math.degrees(-ang) + 0.0          # no "-0.0"
    if ang == math.pi / 2:
        notes.append(f"the long edge is vertical in the drawing: turned {deg:+.1f} deg so that X_F runs along it")
    elif ang != 0.0:
        notes.append(f"the outline is drawn at {math.degrees(ang):.3f} deg: turned {deg:+.3f} deg so that X_F runs along its long edge")
    if W > MAX_PLATE_MM or H < MIN_PLATE_MM:
        raise InputError(src, "outline", f"the outline is {W:.6g} x {H:.6g} mm, not a plate an arm works on "
                                         f"({MIN_PLATE_MM:g} mm to {MAX_PLATE_MM / 1000:g} m): are the drawing units "
                                         f"right? ($INSUNITS says {unit_label}{_units_fix(W, H, k, units)})")
    fill = outline.area / (W * H)
    if fill < RECT_FILL:
        notes.append(f"the outline is not a rectangle (it fills {100 * fill:.1f} % of its {W:.2f} x {H:.2f} mm "
                     "bounding rectangle): the panel is that rectangle, holes are checked against the outline itself")
    poly = to_F(outline.xy)
    cutouts = [(to_F(c.xy), c) for c in g.contours if c is not outline]
    box = np.array([[*cu.min(axis=0), *cu.max(axis=0)] for cu, _ in cutouts]).reshape(-1, 4)   # only those near a hole are checked

    def wrong_units(what, d, fits):
        other = _units_that_fit(d, k, fits)
        if other:
            raise InputError(src, "$INSUNITS", f"{what} would fit it in {other[0]}, not in {unit_label}: are the drawing "
                                               f"units right? ($INSUNITS says {unit_label}{_units_fix(None, None, k, units)})")

    groups = _clusters(g.circles)
    try:
        doubt = {}
        called, plain, extra = _assign_callouts(groups, g.texts, notes, tolerance_mm, doubt)
    except InputError as e:
        raise InputError(src, e.field, e.message) from None
    holes, left_out, kept, plain_at, misfit = [], [], set(), {}, []
    for gi, grp in enumerate(groups):
        size = None
        bore = None
        for c in grp:                       # smallest circle that is a tap-drill bore
            size = _size_for_bore(c.d, tolerance_mm)
            if size:
                bore = c
                break
        at = f"({grp[0].x:.2f}, {grp[0].y:.2f}) mm"
        if gi in plain:
            plain_at.setdefault(plain[gi], []).append(at)
            left_out += [(c.x, c.y, c.d) for c in grp]
            continue
        if gi in doubt and size and gi not in called:
            raise InputError(src, f"callout {doubt[gi]!r}",
                             f"it marks one {grp[0].d:.3f} mm circle as a plain hole (a dowel or fit), and the "
                             f"{grp[0].d:.3f} mm circle at {at} has no callout: the {size} tap-drill bore or "
                             f"another plain hole, the drawing does not say (give the count, e.g. "
                             f"'2x {doubt[gi]}', or call the tapped holes out)")
        if gi in extra and not size:
            raise InputError(src, f"callout {extra[gi]!r}",
                             f"the drawing has more {grp[0].d:.3f} mm circles than the callouts of that diameter name "
                             f"(one is at {at}): which are tapped it does not say (dowels?); call the others out "
                             f"(e.g. '2x %%c{grp[0].d:g} H7') or leave their layer out with --layer")
        if gi in called:
            csize, label = called[gi]
            if csize not in SCREW_SIZES and csize.split("x")[0] in SCREW_SIZES:
                coarse = SCREW_SIZES[csize.split("x")[0]]
                misfit.append(f"callout {label!r} at {at}: a fine thread ({csize}, pitch {csize.split('x')[1]} mm); "
                              f"the {coarse.name} screw has the coarse {coarse.pitch_mm} mm pitch and would "
                              "cross-thread it: left out")
                left_out += [(c.x, c.y, c.d) for c in grp]
                continue
            if csize not in SCREW_SIZES:
                notes.append(f"callout {csize} at {at}: not a screwcell size ({', '.join(SCREW_SIZES)}): left out")
                left_out += [(c.x, c.y, c.d) for c in grp]
                continue
            s = SCREW_SIZES[csize]
            fit = next((c for c in grp if _fits_callout(c.d, csize, tolerance_mm)), None)
            if fit is None and size:
                raise InputError(src, f"circle at ({grp[0].x:.3f}, {grp[0].y:.3f}) mm",
                                 f"{bore.d:.3f} mm is the {size} tap-drill bore ({SCREW_SIZES[size].bore_mm} mm) "
                                 f"but its callout says {csize}")
            if fit is None:
                wrong_units(f"the {grp[0].d:.4g} mm circle at {at} is {grp[0].d / s.bore_mm:.3g}x the {csize} tap-drill bore "
                            f"and {grp[0].d / s.d_mm:.3g}x its thread; its callout {label!r}", grp[0].d,
                            lambda d: _fits_callout(d, csize, tolerance_mm))
                misfit.append(f"callout {label!r} beside the {grp[0].d:.3f} mm circle at {at}: that is neither the "
                              f"{csize} tap-drill bore ({s.bore_mm} mm) nor its thread ({s.d_mm:g} mm) "
                              "(a clearance hole?): left out")
                left_out += [(c.x, c.y, c.d) for c in grp]
                continue
            if size and size != csize:
                notes.append(f"the {fit.d:.3f} mm circle at {at} is both the {size} tap-drill bore and the {csize} "
                             f"thread: taken as {csize}, as its callout {label!r} says")
            size, bore = csize, fit
        if not size:
            left_out += [(c.x, c.y, c.d) for c in grp]
            continue
        kept.add(gi)
        s = SCREW_SIZES[size]
        larger = [c.d for c in grp if c.d > s.d_mm + tolerance_mm and c.d > bore.d]
        csk = max(larger) if larger else s.countersink_mm
        if csk > MAX_COUNTERSINK_OVER_HEAD * s.head_dk_mm:
            raise InputError(src, f"{size} hole at drawing ({bore.x:.3f}, {bore.y:.3f}) mm",
                             f"the {csk:.3f} mm circle concentric with it is far beyond the {size} countersink "
                             f"({s.countersink_mm} mm; head {s.head_dk_mm} mm): a counterbore or spot face, which a "
                             "countersunk screw does not fit (if that circle is no part of the hole, leave its "
                             "layer out with --layer)")
        p = to_F((bore.x, bore.y))
        off = None
        reach = 0.5 * csk + EDGE_CLEARANCE_MM
        close = [cutouts[j] for j in np.flatnonzero((box[:, 0] - reach <= p[0]) & (p[0] <= box[:, 2] + reach)
                                                    & (box[:, 1] - reach <= p[1]) & (p[1] <= box[:, 3] + reach))]
        inside = next((c for cu, c in close if _inside(cu, p)), None)
        crossed = next((c for cu, c in close if _edge_distance(cu, p) < reach), None)
        if not _inside(poly, p):
            off = "lies off the plate outline (another view or the title block? choose the plate's layers with --layer)"
        elif inside is not None:
            off = (f"lies inside an inner closed contour, {_contour_label(inside)}, a cut-out of the plate (if that "
                   "contour is not a cut-out, leave its layer out with --layer)")
        elif _edge_distance(poly, p) < reach:
            off = f"its {csk:.2f} mm countersink crosses the outline (or leaves less than {EDGE_CLEARANCE_MM} mm)"
        elif crossed is not None:
            off = (f"its {csk:.2f} mm countersink crosses an inner closed contour, {_contour_label(crossed)} (or "
                   f"leaves less than {EDGE_CLEARANCE_MM} mm to it)")
        if off:
            raise InputError(src, f"{size} hole at drawing ({bore.x:.3f}, {bore.y:.3f}) mm", off)
        holes.append((round(float(p[0]), 4), round(float(p[1]), 4), size, round(csk, 4), (bore.x, bore.y), gi, csk))
    rest = [grp[-1] for gj, grp in enumerate(groups) if gj not in kept]
    rest_xyd = np.array([(o.x, o.y, o.d) for o in rest], float).reshape(-1, 3)
    for x, y, size, _, dxy, gi, csk in holes:     # a countersink into a bore, cut-out or dowel left out
        gaps = np.hypot(rest_xyd[:, 0] - dxy[0], rest_xyd[:, 1] - dxy[1]) - 0.5 * rest_xyd[:, 2] - 0.5 * csk
        for j in np.flatnonzero(gaps < EDGE_CLEARANCE_MM)[:1]:
            o = rest[j]
            raise InputError(src, f"{size} hole at drawing ({dxy[0]:.3f}, {dxy[1]:.3f}) mm",
                             f"its {csk:.2f} mm countersink crosses the {o.d:.3f} mm circle at ({o.x:.3f}, "
                             f"{o.y:.3f}) mm, a hole or cut-out that is not tapped (or leaves less than "
                             f"{EDGE_CLEARANCE_MM} mm to it)")
    holes = [h[:5] for h in holes]
    for label, ats in plain_at.items():
        at = f"{', '.join(ats[:6])}{', ...' if len(ats) > 6 else ''}"
        if INCH.search(label) and not DIAMETER.search(label):
            misfit.insert(0, f"callout {label!r} is an inch (unified) thread, not a metric screwcell size: its "
                             f"{len(ats)} hole(s) at {at} are left out (no metric screw fits them)")
        else:
            notes.append(f"callout {label!r} marks {len(ats)} plain hole(s) (a dowel or clearance hole, not tapped) "
                         f"at {at}: left out")
    notes += misfit
    if not holes:
        raise InputError(src, "holes", f"no tapped holes{where}: {len(g.circles)} circle(s), none is a tap-drill bore "
                                       f"({', '.join(f'{s.name} {s.bore_mm}' for s in SCREW_SIZES.values())} mm "
                                       f"+-{tolerance_mm}) or has a thread callout"
                                       + (f"; {misfit[0]}" if misfit else ""))
    holes.sort(key=lambda h: (round(h[1], 2), h[0]))
    where_in_drawing = {}
    hole_objs = []
    for i, (x, y, size, csk, dxy) in enumerate(holes):
        hid = f"H{i + 1}"
        where_in_drawing[hid] = dxy
        hole_objs.append(Hole(hid, x, y, size, csk))
    if thickness_mm is None:
        thickness_mm = DEFAULT_THICKNESS_MM
        notes.append(f"plate thickness is not in a drawing's plan view: {thickness_mm} mm assumed (--thickness-mm)")
    if not (math.isfinite(thickness_mm) and thickness_mm > 0):
        raise InputError(src, "--thickness-mm", f"must be > 0, got {thickness_mm}")
    panel = Panel(name or Path(src).stem, round(W, 4), round(H, 4), float(thickness_mm), tuple(hole_objs))
    try:
        validate_panel(panel, src)
    except InputError as e:
        hid = (e.field or "").split("(")[-1].rstrip(")")
        at = where_in_drawing.get(hid)
        field_ = f"{e.field} at drawing ({at[0]:.3f}, {at[1]:.3f}) mm" if at else e.field
        raise InputError(src, field_, e.message) from None
    return ImportResult(panel, notes, deg, (float(origin[0]) + 0.0, float(origin[1]) + 0.0), unit_label, left_out)


def left_out_lines(left_out, limit=6) -> list[str]:
    """One line per diameter: how many circles were left out and where the first ones are."""
    by_d = {}
    for x, y, d in left_out:
        by_d.setdefault(round(d, 3), []).append((x, y))
    lines = []
    for d in sorted(by_d):
        pts = by_d[d]
        at = ", ".join(f"({x:.2f}, {y:.2f})" for x, y in pts[:limit]) + (", ..." if len(pts) > limit else "")
        lines.append(f"left out: {len(pts)} circle(s) of {d:.3f} mm diameter (no tapped-hole size) at {at} mm "
                     "in the drawing")
    return lines


def panel_yaml(res: ImportResult, source: str) -> str:
    """The panel as YAML (``models/panel.py`` format), with where it came from in comments."""
    p = res.panel
    lines = [f"# imported by screwcell panel import from {source} ({res.units})",
             f"# {{F}} origin at drawing ({res.origin_drawing_mm[0]:.4f}, {res.origin_drawing_mm[1]:.4f}) mm, "
             f"drawing turned {res.rotation_deg:+.4f} deg",
             "panel:", f"  name: {_q(p.name)}", f"  width_mm: {p.width_mm}", f"  height_mm: {p.height_mm}",
             f"  thickness_mm: {p.thickness_mm}", "  holes:"]
    lines += [f"    - {{id: {h.id}, x_mm: {h.x_mm}, y_mm: {h.y_mm}, size: {h.size}, countersink_mm: {h.countersink_mm}}}"
              for h in p.holes]
    return "\n".join(lines) + "\n"


def _q(s: str) -> str:
    import json

    return json.dumps(str(s))
