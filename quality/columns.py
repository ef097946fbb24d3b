"""The columns of a delimited tightening trace: which header cell is the measured angle, torque,
time and step (never a setpoint, limit or reference column), in which unit, and where the header
line is. Kept apart from the readers so each reader is the format alone."""
from __future__ import annotations

import csv
import re

import numpy as np

from models.errors import InputError

_ANGLE_UNITS = {"deg": 1.0, "°": 1.0, "degree": 1.0, "degrees": 1.0, "rad": 180.0 / np.pi}
_TORQUE_UNITS = {"nm": 1.0, "n·m": 1.0, "n.m": 1.0, "n*m": 1.0, "ncm": 0.01, "mnm": 0.001}
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3}
# units refused with a reason of their own: 'grad' is gradians (400 a turn) in English and
# degrees (Grad) in German -- which one an export means cannot be read from the file
_AMBIGUOUS_UNITS = {"grad": "'grad' is ambiguous: gradians (400 a turn) in English, degrees in German; "
                            "name the unit deg (or convert gradians to deg)"}
_STEP_NAMES = ("step", "stage", "phase", "step nr", "step_nr")
_HEADER = re.compile(r"^\s*(?P<name>[A-Za-z][A-Za-z ._]*?)\s*(?:[\[(](?P<u1>[^\])]*)[\])]|_(?P<u2>[A-Za-z°·.*]+))?\s*$")
# Words next to 'angle' / 'torque' / 'time' in a column name. A measured column is the bare
# quantity or the quantity with one of MEASURED_WORDS ('Torque', 'Torque actual', 'Actual torque',
# 'Total angle'); a column with one of SETPOINT_WORDS is a program value or a limit
# ('Target torque', 'Torque max', 'Angle threshold', 'Torque reference', 'Torque red.' -- the
# redundant transducer), never read as the curve.
MEASURED_WORDS = {"actual", "act", "measured", "meas", "value", "val", "ist", "total", "cumulative", "cum",
                  "tightening", "current"}
SETPOINT_WORDS = {"target", "setpoint", "set", "nominal", "nom", "reference", "ref", "threshold", "thr", "min",
                  "minimum", "max", "maximum", "limit", "lim", "low", "high", "upper", "lower", "red", "redundant",
                  "redundancy", "final", "peak", "start", "end", "mean", "avg", "average", "tolerance", "tol",
                  "window", "command", "cmd", "demand", "desired", "offset", "soll", "speed", "rate", "gradient",
                  "delta", "snug", "seating", "trigger", "shutoff", "prevailing"}


def _column(cell: str):
    """(quantity, unit) of a header cell: ('angle', 'deg'), ('torque', 'nm'), ('time', 'ms'),
    ('step', ''), or (None, None) for a column we do not read."""
    q, unit, _ = _column_role(cell)
    return q, unit


def _column_role(cell: str):
    """(quantity, unit, role) of a header cell; role is 'measured' (the bare quantity or with a
    MEASURED_WORDS qualifier), 'setpoint' (a SETPOINT_WORDS qualifier) or 'other'."""
    m = _HEADER.match(cell.replace("\ufeff", ""))
    if not m:
        return None, None, None
    name = m.group("name").strip().lower()
    unit = (m.group("u1") or m.group("u2") or "").strip().lower().replace(" ", "")
    if name in _STEP_NAMES:
        return "step", "", "measured"
    words = [w for w in re.split(r"[ ._]+", name) if w]
    for q in ("angle", "torque", "time"):
        if words and q in (words[0], words[-1]):
            rest = set(words) - {q}
            if rest & SETPOINT_WORDS:
                return q, unit, "setpoint"
            return q, unit, "measured" if rest <= MEASURED_WORDS else "other"
    return None, None, None


def _pick_columns(cells: list[str], src: str) -> dict:
    """{quantity: header index} of the measured angle, torque (and time, step) columns. A
    quantity named by one column is read from it unless that column is a setpoint, limit or
    reference; with two or more candidates exactly one must be the measured one, else refused
    (one line naming them): a wrong column read silently is a false verdict."""
    cand: dict[str, list[tuple[int, str]]] = {}
    for j, cell in enumerate(cells):
        q, _, role = _column_role(cell)
        if q is not None:
            cand.setdefault(q, []).append((j, role))
    out = {}
    for q, cs in cand.items():
        if q == "step":
            out[q] = cs[0][0]
            continue
        measured = [j for j, r in cs if r == "measured"]
        usable = [j for j, r in cs if r != "setpoint"]
        if len(measured) == 1:
            out[q] = measured[0]
        elif not measured and len(usable) == 1 and len(cs) == 1:
            out[q] = usable[0]
        elif q == "time" and not measured:
            continue        # a time column is optional: none clearly measured, none read
        else:
            names = ", ".join(repr(cells[j]) for j, _ in cs)
            if len(measured) > 1:
                why = f"{len(measured)} columns look like the measured {q} ({names})"
            elif len(cs) == 1:
                why = f"the only {q} column {names} is a setpoint, limit or reference, not the measured {q}"
            else:
                why = f"{len(cs)} columns could be the {q} ({names}) and none is clearly the measured one"
            raise InputError(src, "header", f"{why}: name the measured column '{q.capitalize()}' "
                                            f"(or '{q.capitalize()} actual') with its unit")
    return out


def _split_line(line: str, delim: str) -> list[str]:
    return [c.strip().strip('"') for c in next(csv.reader([line], delimiter=delim))]


def _find_header(lines: list[str], src: str):
    """(line index, delimiter, cells) of the first line naming an angle and a torque column;
    the lines above it are metadata (tool, program, date)."""
    for i, ln in enumerate(lines[:200]):
        for delim in (";", "\t", ","):
            if delim not in ln:
                continue
            cells = _split_line(ln, delim)
            kinds = [_column(c)[0] for c in cells]
            if "angle" in kinds and "torque" in kinds:
                return i, delim, cells
    named = [ln for ln in lines[:200] if re.search(r"angle|torque", ln, re.I)]
    if named:
        raise InputError(src, "header", f"cannot read columns from {named[0].strip()[:80]!r}: expected an angle "
                                        "and a torque column with units, e.g. angle_deg,torque_Nm or 'Angle [deg];Torque [Nm]'")
    raise InputError(src, "header", "no header line naming an angle and a torque column (e.g. angle_deg,torque_Nm)")


def _unit_factor(src, cell, quantity, unit):
    table = {"angle": _ANGLE_UNITS, "torque": _TORQUE_UNITS, "time": _TIME_UNITS}[quantity]
    want = {"angle": "deg", "torque": "Nm", "time": "s or ms"}[quantity]
    if unit in _AMBIGUOUS_UNITS:
        raise InputError(src, "header", f"{cell!r}: {_AMBIGUOUS_UNITS[unit]}")
    if not unit:
        ex = {"angle": "deg", "torque": "Nm", "time": "s"}[quantity]
        raise InputError(src, "header", f"no unit in {cell!r}: name the {quantity} column with its unit, e.g. "
                                        f"{quantity}_{ex} or '{quantity.capitalize()} [{ex}]' "
                                        "(the plain CSV is angle_deg,torque_Nm)")
    if unit not in table:
        raise InputError(src, "header", f"wrong units {cell!r}: expected {quantity} in {want}")
    return table[unit]
