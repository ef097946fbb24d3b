"""The panel: a flat plate with threaded holes, given in the workpiece frame {F}.

{F} has its origin at the plate corner that the three-point method uses as point a, X along
the long edge, Y along the short edge and Z out of the working face. All lengths are in mm.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml

from .errors import InputError
from .screw_sizes import SCREW_SIZES, ScrewSize, screw_size

# A hole's countersink must keep this much material to the plate edge (mm).
EDGE_CLEARANCE_MM = 0.5
# A countersink wider than this many head diameters is a counterbore or spot face (another
# screw), not a countersink a countersunk head sits in.
MAX_COUNTERSINK_OVER_HEAD = 1.5


@dataclass(frozen=True)
class Hole:
    id: str
    x_mm: float
    y_mm: float
    size: str
    countersink_mm: float

    @property
    def screw(self) -> ScrewSize:
        return SCREW_SIZES[self.size]

    @property
    def bore_mm(self) -> float:
        return self.screw.bore_mm


@dataclass(frozen=True)
class Panel:
    name: str
    width_mm: float
    height_mm: float
    thickness_mm: float
    holes: tuple[Hole, ...] = field(default_factory=tuple)

    def hole(self, hole_id: str) -> Hole:
        for h in self.holes:
            if h.id == hole_id:
                return h
        raise KeyError(hole_id)

    @property
    def hole_ids(self) -> list[str]:
        return [h.id for h in self.holes]

    def xy(self):
        """(N, 2) array of hole centres in mm."""
        import numpy as np

        return np.array([[h.x_mm, h.y_mm] for h in self.holes], dtype=float).reshape(-1, 2)

    def with_holes(self, holes) -> "Panel":
        return replace(self, holes=tuple(holes))


def _number(value, source, fieldname, positive=False) -> float:
    if isinstance(value, bool):      # YAML's true/yes/on: float(True) would be a silent 1.0 mm
        raise InputError(source, fieldname, f"expected a number, got {str(value).lower()} (a YAML boolean)")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(source, fieldname, f"expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(source, fieldname, f"must be finite, got {value!r}")
    if positive and x <= 0:
        raise InputError(source, fieldname, f"must be > 0, got {value!r}")
    return x


def make_hole(raw: dict, source: str, where: str) -> Hole:
    if not isinstance(raw, dict):
        raise InputError(source, where, "each hole must be a mapping with id, x_mm, y_mm, size")
    allowed = {"id", "x_mm", "y_mm", "size", "countersink_mm"}
    unknown = set(raw) - allowed
    if unknown:
        raise InputError(source, f"{where}.{sorted(unknown)[0]}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in ("id", "x_mm", "y_mm", "size"):
        if key not in raw or raw[key] is None or str(raw[key]).strip() == "":
            raise InputError(source, f"{where}.{key}", "missing")
    size = screw_size(raw["size"], source, f"{where}.size")
    cs = raw.get("countersink_mm")
    cs = size.countersink_mm if cs is None else _number(cs, source, f"{where}.countersink_mm", positive=True)
    if cs <= size.bore_mm:
        raise InputError(source, f"{where}.countersink_mm", f"{cs} mm must exceed the {size.name} bore {size.bore_mm} mm")
    if cs > MAX_COUNTERSINK_OVER_HEAD * size.head_dk_mm:
        raise InputError(source, f"{where}.countersink_mm",
                         f"{cs} mm is far beyond the {size.name} countersink ({size.countersink_mm} mm; head "
                         f"{size.head_dk_mm} mm, at most {MAX_COUNTERSINK_OVER_HEAD:g}x that): a counterbore, "
                         "which a countersunk screw does not fit")
    return Hole(
        id=str(raw["id"]).strip(),
        x_mm=_number(raw["x_mm"], source, f"{where}.x_mm"),
        y_mm=_number(raw["y_mm"], source, f"{where}.y_mm"),
        size=size.name,
        countersink_mm=cs,
    )


def validate_panel(panel: Panel, source: str) -> Panel:
    """Reject holes off the plate, duplicate ids and overlapping countersinks."""
    import numpy as np

    seen = {}
    for i, h in enumerate(panel.holes):
        where = f"holes[{i}]"
        if h.id in seen:
            raise InputError(source, f"{where}.id", f"duplicate hole id {h.id!r} (also holes[{seen[h.id]}])")
        seen[h.id] = i
        r = 0.5 * h.countersink_mm + EDGE_CLEARANCE_MM
        if not (r <= h.x_mm <= panel.width_mm - r and r <= h.y_mm <= panel.height_mm - r):
            raise InputError(
                source, f"{where} ({h.id})",
                f"hole at ({h.x_mm}, {h.y_mm}) mm with countersink {h.countersink_mm} mm is off the "
                f"{panel.width_mm} x {panel.height_mm} mm plate",
            )
    if len(panel.holes) > 1:
        # the overlapping pair with the deepest overlap, found among the pairs closer than the
        # two largest countersinks (a KD-tree: memory linear in the holes, not n x n)
        from scipy.spatial import cKDTree

        xy = panel.xy()
        rad = np.array([0.5 * h.countersink_mm for h in panel.holes])
        pairs = cKDTree(xy).query_pairs(2.0 * float(rad.max()), output_type="ndarray")
        if len(pairs):
            d = np.hypot(*(xy[pairs[:, 0]] - xy[pairs[:, 1]]).T)
            gap = d - rad[pairs[:, 0]] - rad[pairs[:, 1]]
            k = int(np.lexsort((pairs[:, 1], pairs[:, 0], gap))[0])     # deepest, then lowest indices
            if gap[k] < 0:
                a, b = sorted(int(v) for v in pairs[k])
                raise InputError(
                    source, f"holes[{b}] ({panel.holes[b].id})",
                    f"countersink overlaps hole {panel.holes[a].id!r} (centres {d[k]:.2f} mm apart)",
                )
    return panel


def panel_from_dict(data, source: str) -> Panel:
    if not isinstance(data, dict) or "panel" not in data or not isinstance(data["panel"], dict):
        raise InputError(source, "panel", "the file must have a top-level 'panel:' mapping")
    p = data["panel"]
    allowed = {"name", "width_mm", "height_mm", "thickness_mm", "holes", "holes_csv"}
    unknown = set(p) - allowed
    if unknown:
        raise InputError(source, f"panel.{sorted(unknown)[0]}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in ("width_mm", "height_mm", "thickness_mm"):
        if key not in p:
            raise InputError(source, f"panel.{key}", "missing")
    width = _number(p["width_mm"], source, "panel.width_mm", positive=True)
    height = _number(p["height_mm"], source, "panel.height_mm", positive=True)
    thick = _number(p["thickness_mm"], source, "panel.thickness_mm", positive=True)
    holes_raw = p.get("holes") or []
    if not isinstance(holes_raw, list):
        raise InputError(source, "panel.holes", "must be a list")
    holes = [make_hole(h, source, f"holes[{i}]") for i, h in enumerate(holes_raw)]
    if p.get("holes_csv"):
        if not isinstance(p["holes_csv"], str):
            raise InputError(source, "panel.holes_csv", "must be a file name")
        csv_path = Path(p["holes_csv"])
        if not csv_path.is_absolute():
            csv_path = Path(source).parent / csv_path
        holes += list(load_holes_csv(csv_path))
    panel = Panel(str(p.get("name", Path(source).stem)), width, height, thick, tuple(holes))
    return validate_panel(panel, source)


def load_panel(path) -> Panel:
    """Load a panel from YAML (``panel: {...}``); a ``.csv`` path is read as a bare hole list."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), None, "no such file")
    if path.suffix.lower() == ".csv":
        raise InputError(str(path), None, "a CSV holds only holes: use load_holes_csv, or a YAML panel with holes_csv:")
    text = read_text_utf8(path)
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        dup = duplicate_key(node)
        if dup:
            field = dup[0][dup[0].find("holes["):] if "holes[" in dup[0] else dup[0]   # as make_hole names a hole
            raise InputError(str(path), field, f"given twice (line {dup[1]}, first on line {dup[2]}): YAML "
                                               "would silently keep only the last value")
        data = None if node is None else yaml.SafeLoader("").construct_document(node)   # parsed once
    except RecursionError:
        raise InputError(str(path), None, "malformed YAML: nested too deeply") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else None
        raise InputError(str(path), where, f"malformed YAML: {getattr(e, 'problem', e)}") from None
    return panel_from_dict(data, str(path))


def duplicate_key(node):
    """(field, line, first line) of the first key, in document order, given twice in one mapping
    of a composed YAML document (``x_mm: 60`` then ``x_mm: 90``, which plain YAML resolves
    silently to the last), or None. The field is dotted with list indices (``panel.holes[1].x_mm``).
    One check for every YAML the project reads: panel files here, scenarios in ``cell.scenario_yaml``."""
    stack = [(node, "")]
    while stack:
        n, at = stack.pop()
        if isinstance(n, yaml.MappingNode):
            seen, children = {}, []
            for k, v in n.value:
                key = k.value if isinstance(k, yaml.ScalarNode) else None
                where = f"{at}.{key}" if at else str(key)
                if key is not None and key != "<<":
                    if key in seen:
                        return where, k.start_mark.line + 1, seen[key]
                    seen[key] = k.start_mark.line + 1
                children.append((v, where))
            stack.extend(reversed(children))
        elif isinstance(n, yaml.SequenceNode):
            stack.extend(reversed([(v, f"{at}[{i}]") for i, v in enumerate(n.value)]))
    return None


def read_text_utf8(path) -> str:
    """A text file as UTF-8 (a BOM is allowed); any other encoding is an InputError naming the
    byte, not a UnicodeDecodeError traceback."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(str(path), None, f"cannot read: {e.strerror}") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(str(path), f"byte {e.start}", f"not UTF-8 text (0x{raw[e.start]:02x}); "
                                                       "save the file as UTF-8") from None


CSV_COLUMNS = ("id", "x_mm", "y_mm", "size", "countersink_mm")


def load_holes_csv(path) -> tuple[Hole, ...]:
    """Read ``id,x_mm,y_mm,size[,countersink_mm]`` rows."""
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise InputError(src, None, "no such file")
    import io

    text = read_text_utf8(path)
    if "\x00" in text:
        raise InputError(src, None, "not a text CSV (NUL bytes)")
    try:
        return _holes_from_csv(io.StringIO(text, newline=""), src)
    except csv.Error as e:
        raise InputError(src, None, f"not a readable CSV: {e}") from None


def _holes_from_csv(f, src) -> tuple[Hole, ...]:
    reader = csv.DictReader(f)
    header = [c.strip() for c in (reader.fieldnames or [])]
    missing = [c for c in ("id", "x_mm", "y_mm", "size") if c not in header]
    if missing:
        raise InputError(src, "header", f"missing column(s) {', '.join(missing)}; need id,x_mm,y_mm,size")
    for c in header:
        if header.count(c) > 1:
            raise InputError(src, "header", f"column {c!r} appears twice")
        if c not in CSV_COLUMNS:
            raise InputError(src, "header", f"unknown column {c!r} (known: {', '.join(CSV_COLUMNS)})")
    holes = []
    for n, row in enumerate(reader, start=2):
        if None in row:           # DictReader keeps the fields beyond the header under None
            raise InputError(src, f"line {n}", f"more fields than the header's {len(header)}")
        row = {k.strip(): (v.strip() if isinstance(v, str) else v) for k, v in row.items() if k is not None}
        if None in row.values() and any(row.values()):
            raise InputError(src, f"line {n}", "too few fields")
        if not any(row.values()):
            continue
        if str(row.get("id") or "").startswith("#"):
            raise InputError(src, f"line {n}", "a row starting with '#': delete the row (CSV has no comments), "
                                               "or name the hole without '#'")
        raw = {k: row[k] for k in ("id", "x_mm", "y_mm", "size")}
        if row.get("countersink_mm"):
            raw["countersink_mm"] = row["countersink_mm"]
        holes.append(make_hole(raw, src, f"line {n}"))
    if not holes:
        raise InputError(src, None, "no holes")
    return tuple(holes)


def panel_from_csv(path, width_mm: float, height_mm: float, thickness_mm: float, name: str | None = None) -> Panel:
    """A panel whose holes come from a CSV, with the plate size given separately."""
    holes = load_holes_csv(path)
    panel = Panel(name or Path(path).stem, float(width_mm), float(height_mm), float(thickness_mm), holes)
    return validate_panel(panel, str(path))
