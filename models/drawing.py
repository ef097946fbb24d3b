"""Read a DXF drawing (ezdxf) into plain geometry in mm: closed contours, circles and texts.

Why a separate step: a CAD drawing holds far more than the plate (dimensions, centre marks,
title blocks, other views). This module only flattens it -- block inserts expanded with their
rotation, scale, nesting and MINSERT arrays; units converted by ``$INSUNITS`` -- and leaves the
deciding (which contour is the plate, which circle is a tapped hole) to ``models/panel_import``.
Dimensions are not expanded: their arrows and texts are annotation, not geometry.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .drawing_text import (DIAMETER_DIM, LEADER_TEXT_HEIGHTS, RADIUS_DIM, UNICODE_ESCAPE, _attach_leaders,  # noqa: F401
                           _dimension_text, _mtext_plain, decode_text)

# $INSUNITS code -> mm per drawing unit (AutoCAD's table; 0 = unitless).
UNIT_MM = {1: 25.4, 2: 304.8, 3: 1609344.0, 4: 1.0, 5: 10.0, 6: 1000.0, 7: 1e6, 8: 25.4e-6, 9: 0.0254,
           10: 914.4, 11: 1e-7, 12: 1e-6, 13: 1e-3, 14: 100.0, 15: 1e4, 16: 1e5,
           21: 1200.0 / 3937.0 * 1000.0, 22: 100.0 / 3937.0 * 1000.0,     # US survey foot, inch,
           23: 3600.0 / 3937.0 * 1000.0, 24: 6336000.0 / 3937.0 * 1000.0}   # yard, mile
UNIT_NAMES = {"mm": 4, "cm": 5, "m": 6, "inch": 1, "in": 1, "ft": 2, "um": 13, "dm": 14, "usft": 21}
ROUND_TOL_MM = 0.01     # a closed contour whose vertices lie this close to one circle is that circle ...
ROUND_SAGITTA_MM = 0.025   # ... if its flats stray no further inside (a fine n-gon, a bulge circle)
ROUND_MIN_VERTICES = 8
SNAP_MM = 1e-3          # segment end points closer than this are one vertex (contour chaining)
MAX_INSERT_DEPTH = 16   # nested blocks deeper than this are a broken drawing (or a cycle)
FULL_ARC_DEG = 359.99   # an arc spanning at least this much is a circle


@dataclass
class Circle:
    x: float
    y: float
    d: float              # diameter, mm
    layer: str
    kind: str = "CIRCLE"  # or the closed contour it was found in ("LWPOLYLINE circle", ...)


@dataclass
class Text:
    x: float
    y: float
    text: str
    layer: str
    height: float = 0.0           # character height, mm (0: not known)
    arrow: tuple | None = None    # where a leader or dimension points (mm): the callout's anchor
    kind: str = "TEXT"            # TEXT, MTEXT, MULTILEADER, LEADER+MTEXT, DIMENSION, ATTRIB


@dataclass
class Contour:
    xy: np.ndarray        # (N, 2) mm, closed (last point not repeated)
    layer: str
    kind: str             # LWPOLYLINE, POLYLINE or "LINE/ARC loop"

    @property
    def area(self) -> float:
        x, y = self.xy[:, 0], self.xy[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


@dataclass
class Geometry:
    contours: list = field(default_factory=list)
    circles: list = field(default_factory=list)
    texts: list = field(default_factory=list)
    units: str = ""
    mm_per_unit: float = 1.0
    skipped: dict = field(default_factory=dict)   # entity type -> count (not geometry we use)
    hidden: dict = field(default_factory=dict)    # why not shown ("layer OLD_REV is off", ...) -> count
    not_plan: dict = field(default_factory=dict)  # entity type -> count: drawn out of the XY plane
    layer_names: list = field(default_factory=list)   # every layer the model space uses


def read_dxf(path, units: str | None = None):
    """The ezdxf document and its mm-per-unit factor. Units come from ``$INSUNITS``; a drawing
    without them is refused unless ``units`` says what they are (a wrong guess would scale
    every hole by 25.4)."""
    import ezdxf

    src = str(path)
    if not Path(path).is_file():
        raise InputError(src, None, "no such file")
    try:
        doc = ezdxf.readfile(src)
    except Exception as e:  # ezdxf raises many types on damaged files; any is "not a DXF"
        raise InputError(src, None, f"not a readable DXF: {type(e).__name__}: {clean(e)}") from None
    try:
        code = int(doc.header.get("$INSUNITS", 0) or 0)
    except (TypeError, ValueError):
        code = 0
    if units is not None:
        key = str(units).strip().lower()
        if key not in UNIT_NAMES:
            raise InputError(src, "--units", f"unknown unit {units!r} (known: {', '.join(UNIT_NAMES)})")
        given = UNIT_NAMES[key]
        if code and UNIT_MM.get(code) != UNIT_MM[given]:
            raise InputError(src, "$INSUNITS", f"the drawing says {_unit_label(code)} but --units says {key}")
        code = given
    if code not in UNIT_MM:
        if code:
            raise InputError(src, "$INSUNITS", f"{_unit_label(code)} (code {code}) are not supported: "
                                               "export the drawing in mm or inches")
        raise InputError(src, "$INSUNITS", "drawing units missing (unitless drawing): "
                                           "give --units mm or --units inch")
    return doc, UNIT_MM[code], _unit_label(code)


def clean(s) -> str:
    """Text from a damaged file made printable (lone surrogates from undecodable bytes escaped)."""
    return str(s).encode("utf-8", "backslashreplace").decode("utf-8")


def _unit_label(code) -> str:
    from ezdxf import units as u

    try:
        return u.unit_name(code) or f"code {code}"
    except Exception:
        return f"code {code}"


def _layer_ok(layer: str, layers) -> bool:
    return not layers or layer.upper() in layers


def hidden_layers(doc) -> dict:
    """Layer name (upper case) -> why CAD does not show or plot it: off, frozen, not plotted,
    or DEFPOINTS (AutoCAD's layer for dimension points, never plotted)."""
    out = {"DEFPOINTS": "DEFPOINTS (never plotted)"}
    for lay in doc.layers:
        name = clean(lay.dxf.name)
        why = []
        try:
            if lay.is_frozen():
                why.append("frozen")
            if lay.is_off():
                why.append("off")
            if not int(lay.dxf.get("plot", 1) or 0):
                why.append("not plotted")
        except Exception:
            continue
        if why:
            out[name.upper()] = " and ".join(why)
    return out


def _expand(entities, depth=0, parent_layer=None, hidden=None, wanted=(), tally=None):
    """Model-space entities with every INSERT replaced by its virtual entities (world
    coordinates), recursively. Block entities on layer 0 take the insert's layer, as in CAD.
    Entities CAD does not show are counted in ``tally`` and left out: invisible ones, those on
    a layer that is off, frozen or not plotted (unless ``wanted`` names that layer), and whole
    blocks inserted on such a layer."""
    hidden = hidden or {}
    tally = {} if tally is None else tally
    for e in entities:
        layer = clean(e.dxf.get("layer", "0") or "0")
        if parent_layer is not None and layer == "0":
            layer = parent_layer
        why = None
        if int(e.dxf.get("invisible", 0) or 0):
            why = "invisible entities"
        elif layer.upper() in hidden and layer.upper() not in wanted:
            why = f"layer {layer} ({hidden[layer.upper()]})"
        if why:
            tally[why] = tally.get(why, 0) + 1
            continue
        if e.dxftype() == "INSERT":
            if depth >= MAX_INSERT_DEPTH:
                raise InputError(None, "INSERT", f"blocks nested deeper than {MAX_INSERT_DEPTH} levels")
            inserts = e.multi_insert() if getattr(e, "mcount", 1) > 1 else (e,)
            for ins in inserts:
                yield from _expand(ins.virtual_entities(), depth + 1, layer, hidden, wanted, tally)
                yield from _expand(list(getattr(ins, "attribs", ()) or ()), depth + 1, layer, hidden, wanted, tally)
        else:
            yield e, layer


def _in_plan(e) -> bool:
    """False for an entity drawn in a plane other than the XY plane (extrusion not +-Z): a
    side view's circle is no hole in the plan view."""
    try:
        if not e.dxf.hasattr("extrusion"):
            return True
        x, y, z = e.dxf.extrusion
    except Exception:
        return True
    n = math.sqrt(x * x + y * y + z * z)
    return n > 0 and abs(z) / n > 1.0 - 1e-9


def round_contour(xy):
    """(cx, cy, d) when a closed contour is a circle within tolerance -- an AutoCAD polyline
    circle (two bulge-1 vertices, a DONUT), two half arcs, a fine n-gon -- else None. The
    vertices must lie within ROUND_TOL_MM of the fitted circle and no flat between two of
    them may stray more than ROUND_SAGITTA_MM inside it."""
    xy = np.asarray(xy, float)
    if len(xy) < ROUND_MIN_VERTICES:
        return None
    m = xy.mean(axis=0)
    u = xy - m
    A = np.column_stack([2 * u[:, 0], 2 * u[:, 1], np.ones(len(u))])
    try:
        sol, *_ = np.linalg.lstsq(A, (u ** 2).sum(axis=1), rcond=None)
    except np.linalg.LinAlgError:
        return None
    a, b, c = sol
    r2 = c + a * a + b * b
    if not (np.isfinite(r2) and r2 > 0):
        return None
    r = math.sqrt(r2)
    v = u - (a, b)
    rad = np.hypot(v[:, 0], v[:, 1])
    if np.max(np.abs(rad - r)) > ROUND_TOL_MM:
        return None
    ang = np.sort(np.arctan2(v[:, 1], v[:, 0]))
    gap = float(np.max(np.diff(np.concatenate([ang, [ang[0] + 2 * math.pi]]))))
    if r * (1 - math.cos(gap / 2)) > ROUND_SAGITTA_MM:
        return None
    return float(m[0] + a), float(m[1] + b), 2 * r


def _wcs(e, p):
    """A point of an OCS entity (circle, arc, text) in world coordinates."""
    try:
        return e.ocs().to_wcs(p)
    except AttributeError:
        return p


def collect(doc, mm_per_unit: float, layers=(), source: str = "") -> Geometry:
    """Closed contours, circles (and full arcs) and texts of the model space, in mm."""
    from ezdxf import path as ezpath

    wanted = {str(s).upper() for s in layers}
    g = Geometry(mm_per_unit=mm_per_unit)
    segments = []
    k = mm_per_unit
    hidden = hidden_layers(doc)
    mtexts, leaders = {}, []          # MTEXT by handle, (arrow, tail, annotation handle) per LEADER
    try:
        items = list(_expand(doc.modelspace(), hidden=hidden, wanted=wanted, tally=g.hidden))
    except InputError as e:
        raise InputError(source, e.field, e.message) from None
    except Exception as e:
        raise InputError(source, "INSERT", f"cannot expand a block: {type(e).__name__}: {clean(e)}") from None
    for e, layer in items:
        if layer not in g.layer_names:
            g.layer_names.append(layer)
        if not _layer_ok(layer, wanted):
            continue
        t = e.dxftype()
        if not _in_plan(e):
            g.not_plan[t] = g.not_plan.get(t, 0) + 1
            continue
        try:
            if t == "CIRCLE":
                c = _wcs(e, e.dxf.center)
                g.circles.append(Circle(c.x * k, c.y * k, 2 * e.dxf.radius * k, layer))
            elif t == "ARC":
                span = (e.dxf.end_angle - e.dxf.start_angle) % 360.0
                if span >= FULL_ARC_DEG or span == 0.0 and e.dxf.end_angle != e.dxf.start_angle:
                    c = _wcs(e, e.dxf.center)
                    g.circles.append(Circle(c.x * k, c.y * k, 2 * e.dxf.radius * k, layer))
                else:
                    pts = [(p.x * k, p.y * k) for p in ezpath.make_path(e).flattening(0.01 / k)]
                    segments.append((pts, layer))
            elif t == "ELLIPSE":
                ratio = float(e.dxf.ratio)
                span = abs(e.dxf.end_param - e.dxf.start_param)
                if abs(ratio - 1.0) < 1e-6 and span >= math.radians(FULL_ARC_DEG):
                    c = e.dxf.center
                    g.circles.append(Circle(c.x * k, c.y * k, 2 * e.dxf.major_axis.magnitude * k, layer))
                else:
                    g.skipped["ELLIPSE"] = g.skipped.get("ELLIPSE", 0) + 1
            elif t == "LINE":
                s, q = e.dxf.start, e.dxf.end
                segments.append(([(s.x * k, s.y * k), (q.x * k, q.y * k)], layer))
            elif t in ("LWPOLYLINE", "POLYLINE"):
                if t == "POLYLINE" and not e.is_2d_polyline:
                    g.skipped["POLYLINE (3D or mesh)"] = g.skipped.get("POLYLINE (3D or mesh)", 0) + 1
                    continue
                pts = [(p.x * k, p.y * k) for p in ezpath.make_path(e).flattening(0.01 / k)]
                closed = bool(e.closed if t == "LWPOLYLINE" else e.is_closed)
                if len(pts) >= 2 and math.dist(pts[0], pts[-1]) < SNAP_MM:
                    closed, pts = True, pts[:-1]
                if closed and len(pts) >= 3:
                    g.contours.append(Contour(np.array(pts, float), layer, t))
                elif len(pts) >= 2:
                    segments.append((pts, layer))
            elif t in ("TEXT", "ATTRIB"):
                if t == "ATTRIB" and int(e.dxf.get("flags", 0) or 0) & 1:
                    g.hidden["invisible attributes"] = g.hidden.get("invisible attributes", 0) + 1
                    continue
                p = _wcs(e, e.dxf.insert)
                g.texts.append(Text(p.x * k, p.y * k, clean(decode_text(e.plain_text())), layer,
                                    float(e.dxf.get("height", 0) or 0) * k, kind=t))
            elif t == "MTEXT":
                p = e.dxf.insert
                g.texts.append(Text(p.x * k, p.y * k, clean(decode_text(e.plain_text())), layer,
                                    float(e.dxf.get("char_height", 0) or 0) * k, kind=t))
                mtexts[clean(e.dxf.get("handle", ""))] = g.texts[-1]
            elif t in ("MULTILEADER", "MLEADER"):
                ctx = e.context
                if ctx.mtext is None or not ctx.mtext.default_content:
                    g.skipped[t + " (block content)"] = g.skipped.get(t + " (block content)", 0) + 1
                    continue
                p = ctx.mtext.insert
                arrow = next(((v[0].x * k, v[0].y * k) for ld in ctx.leaders for ln in ld.lines
                              for v in (ln.vertices,) if len(v)), None)
                g.texts.append(Text(p.x * k, p.y * k, clean(_mtext_plain(ctx.mtext.default_content)), layer,
                                    float(ctx.char_height or 0) * k, arrow, "MULTILEADER"))
            elif t == "LEADER":
                v = list(e.vertices)
                if len(v) >= 2:
                    leaders.append(((v[0][0] * k, v[0][1] * k), (v[-1][0] * k, v[-1][1] * k),
                                    clean(e.dxf.get("annotation_handle", "") or "")))
            elif t == "DIMENSION":
                dt = _dimension_text(e)
                if dt is None:
                    g.skipped[t] = g.skipped.get(t, 0) + 1
                    continue
                mp = e.dxf.get("text_midpoint", None) or e.dxf.defpoint
                g.texts.append(Text(mp.x * k, mp.y * k, clean(dt[0]), layer, 0.0,
                                    (dt[1][0] * k, dt[1][1] * k), "DIMENSION"))
            else:
                g.skipped[t] = g.skipped.get(t, 0) + 1
        except InputError:
            raise
        except Exception as err:  # a malformed entity in an otherwise readable file
            raise InputError(source, f"{t} {clean(e.dxf.get('handle', '?'))}",
                             f"cannot read entity: {type(err).__name__}: {clean(err)}") from None
    _attach_leaders(leaders, mtexts, g.texts)
    for pts, _ in segments:
        if not np.all(np.isfinite(np.asarray(pts, float))):
            raise InputError(source, "LINE/ARC", f"a line or arc with a non-finite point ({pts[0]} ...)")
    for c in g.contours:
        if not np.all(np.isfinite(c.xy)) or not math.isfinite(c.area):
            raise InputError(source, c.kind, f"a contour with a non-finite or huge vertex on layer {c.layer!r}")
    g.contours += chain_loops(segments)
    contours = []
    for c in g.contours:        # a round closed contour is a hole drawn without CIRCLE
        rc = round_contour(c.xy)
        if rc is None:
            contours.append(c)
        else:
            g.circles.append(Circle(rc[0], rc[1], rc[2], c.layer, f"{c.kind} circle"))
    g.contours = contours
    bad = [c for c in g.circles if not (math.isfinite(c.x) and math.isfinite(c.y) and math.isfinite(c.d))]
    if bad:
        raise InputError(source, "CIRCLE", f"circle with a non-finite centre or diameter ({bad[0].x}, {bad[0].y})")
    return g


def chain_loops(segments) -> list[Contour]:
    """Closed loops formed by open LINE/ARC/polyline pieces whose ends meet (within SNAP_MM).

    Dangling pieces (centre marks, construction lines) are peeled off first; a connected
    component whose every vertex then joins exactly two pieces is one closed loop."""
    if not segments:
        return []
    key = lambda p: (round(p[0] / SNAP_MM), round(p[1] / SNAP_MM))
    ends = {}
    for i, (pts, _) in enumerate(segments):
        for p in (pts[0], pts[-1]):
            ends.setdefault(key(p), []).append(i)
    alive = [key(s[0][0]) != key(s[0][-1]) for s in segments]
    degree = {v: sum(alive[i] for i in segs) for v, segs in ends.items()}
    queue = [v for v, d in degree.items() if d == 1]
    while queue:      # peel dangling pieces, each vertex revisited only when its degree drops
        v = queue.pop()
        if degree[v] != 1:
            continue
        i = next(i for i in ends[v] if alive[i])
        alive[i] = False
        for w in (key(segments[i][0][0]), key(segments[i][0][-1])):
            degree[w] -= 1
            if degree[w] == 1:
                queue.append(w)
    loops, used = [], [False] * len(segments)
    for start in range(len(segments)):
        if not alive[start] or used[start]:
            continue
        chain, ok, i = [], True, start
        v = key(segments[start][0][0])
        first_v = v
        while True:
            used[i] = True
            pts = segments[i][0]
            if key(pts[0]) != v:
                pts = pts[::-1]
            chain.extend(pts[:-1])
            v = key(pts[-1])
            nxt = [j for j in ends[v] if alive[j] and j != i]
            if len(nxt) != 1 and not (v == first_v and len(nxt) == 0):
                ok = False
                break
            if v == first_v:
                break
            i = nxt[0]
            if used[i]:
                ok = False
                break
        if ok and len(chain) >= 3:
            loops.append(Contour(np.array(chain, float), segments[start][1], "LINE/ARC loop"))
    return loops
