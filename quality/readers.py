"""Readers for tightening curves: plain CSV, Bosch Rexroth CS351/Nexo JSON, Atlas Copco traces.

Every reader returns a validated ``Curve`` or raises ``InputError(file, field, message)``.
For CS351 files the station's own verdict (``result``, ``quality code``, ``last cmd``, each
step's ``result`` and the ``tightening functions`` with their actual values) is read *only*
as the label; the curve carries angle, torque, time and the step boundaries and nothing else.
"""
from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path

import numpy as np

from models.errors import InputError

from .curve import Curve

# Encoder jitter when the spindle stops: CS351 cumulative angles step back by up to ~1 deg.
# A larger backwards step means the file is not a cumulative tightening angle.
ANGLE_BACKSTEP_TOL_DEG = 5.0
CURVE_SUFFIXES = (".json", ".csv", ".txt")
CS351_VERDICT_FIELDS = ("result", "quality code", "last cmd")          # top level
CS351_STEP_VERDICT_FIELDS = ("result", "quality code", "last cmd", "tightening functions")
_CS351_LABELS = {"OK": "ok", "NOK": "nok"}


def _floats(values, src: str, fld: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError) as e:
        raise InputError(src, fld, f"not a list of numbers ({e})") from None
    bad = ~np.isfinite(a)
    if bad.any():
        raise InputError(src, fld, f"non-finite value at sample {int(np.argmax(bad))}")
    return a


def _check_angle(angle: np.ndarray, src: str, fld: str, tol: float) -> None:
    """A cumulative angle runs one way (either sign: left-hand threads, loosening, signed
    controllers); a step back against the run's own direction larger than tol is refused."""
    if angle.size < 2:
        return
    sign = 1.0 if angle[-1] >= angle[0] else -1.0
    d = sign * np.diff(angle)
    if d.min() < -tol:
        i = int(np.argmin(d))
        raise InputError(src, fld, f"angle steps back by {-d[i]:.3g} deg at sample {i + 1} against the run's "
                                   f"direction; expected a cumulative tightening angle")


# ------------------------------------------------------------------------- delimited text
# Column names and units a controller export may use. Units are read from the header
# (``angle_deg``, ``Angle [deg]``, ``Torque (Nm)``, ``time(ms)``); anything else is refused.
_ANGLE_UNITS = {"deg": 1.0, "°": 1.0, "degree": 1.0, "degrees": 1.0, "grad": 1.0, "rad": 180.0 / np.pi}
_TORQUE_UNITS = {"nm": 1.0, "n·m": 1.0, "n.m": 1.0, "n*m": 1.0, "ncm": 0.01, "mnm": 0.001}
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3}
_STEP_NAMES = ("step", "stage", "phase", "step nr", "step_nr")
_HEADER = re.compile(r"^\s*(?P<name>[A-Za-z][A-Za-z ._]*?)\s*(?:[\[(](?P<u1>[^\])]*)[\])]|_(?P<u2>[A-Za-z°·.*]+))?\s*$")


def _column(cell: str):
    """(quantity, unit) of a header cell: ('angle', 'deg'), ('torque', 'nm'), ('time', 'ms'),
    ('step', ''), or (None, None) for a column we do not read."""
    m = _HEADER.match(cell.replace("\ufeff", ""))
    if not m:
        return None, None
    name = m.group("name").strip().lower()
    unit = (m.group("u1") or m.group("u2") or "").strip().lower().replace(" ", "")
    if name in _STEP_NAMES:
        return "step", ""
    for q in ("angle", "torque", "time"):
        if name == q or name.startswith(q + " ") or name.endswith(" " + q):
            return q, unit
    return None, None


def _decode(path: Path) -> str:
    """Text of an export: UTF-8 (with or without BOM), else Windows-1252 (Atlas Copco ToolsTalk)."""
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(str(path), "file", f"cannot read: {e}") from None
    for enc in ("utf-8-sig", "cp1252"):
        try:
            text = raw.decode(enc)
            break
        except UnicodeDecodeError:
            continue
    else:  # pragma: no cover - cp1252 decodes almost anything
        raise InputError(str(path), "file", "neither UTF-8 nor Windows-1252 text")
    if not text.strip():
        raise InputError(str(path), "file", "empty file")
    return text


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
    if unit not in table:
        want = {"angle": "deg", "torque": "Nm", "time": "s or ms"}[quantity]
        raise InputError(src, "header", f"wrong units {cell!r}: expected {quantity} in {want}")
    return table[unit]


def read_delimited_curve(path, label: str | None = None) -> Curve:
    """Any delimited export: comma, semicolon or tab; decimal point or (with ';' / tab) comma;
    UTF-8 or cp1252; metadata lines above the header; unit-labelled headers. Time stamps, when
    present, must increase (a repeated stamp is refused with its line number)."""
    path = Path(path)
    src = str(path)
    lines = _decode(path).splitlines()
    h, delim, cells = _find_header(lines, src)
    cols = {}
    for j, cell in enumerate(cells):
        q, unit = _column(cell)
        if q is None or q in cols:
            continue
        cols[q] = (j, 1.0 if q == "step" else _unit_factor(src, cell, q, unit), cell)
    comma_decimal = delim != ","
    data = {q: [] for q in cols}
    lineno = []
    for n, ln in enumerate(lines[h + 1:], start=h + 2):
        if not ln.strip():
            continue
        parts = _split_line(ln, delim)
        if all(not p for p in parts):
            continue
        for q, (j, _, cell) in cols.items():
            if j >= len(parts):
                raise InputError(src, f"line {n}", f"fewer columns than the header (no {cell!r})")
            v = parts[j].replace(",", ".") if comma_decimal else parts[j]
            try:
                data[q].append(float(v))
            except ValueError:
                raise InputError(src, f"line {n}", f"{cell!r} is not a number: {parts[j]!r}") from None
        lineno.append(n)
    if not lineno:
        raise InputError(src, "file", "no samples after the header")
    arr = {q: np.asarray(v) * cols[q][1] for q, v in data.items()}
    for q in ("angle", "torque", "time", "step"):
        if q in arr and not np.all(np.isfinite(arr[q])):
            k = int(np.argmax(~np.isfinite(arr[q])))
            raise InputError(src, f"line {lineno[k]}", f"non-finite {cols[q][2]!r}")
    tm = arr.get("time")
    if tm is not None and tm.size > 1:
        d = np.diff(tm)
        if (d == 0).any():
            k = int(np.argmax(d == 0)) + 1
            raise InputError(src, f"line {lineno[k]}", f"duplicate time stamp {cols['time'][2]!r} = {data['time'][k]:g} "
                                                       f"(also on line {lineno[k - 1]})")
        if (d < 0).any():
            k = int(np.argmax(d < 0)) + 1
            raise InputError(src, f"line {lineno[k]}", f"time stamp {data['time'][k]:g} goes backwards")
    angle, torque = arr["angle"], arr["torque"]
    if tm is None:  # cumulative angle expected; a trace with time may reverse at its end
        _check_angle(angle, src, cols["angle"][2], ANGLE_BACKSTEP_TOL_DEG)
    st = arr.get("step")
    return Curve(angle, torque, tm, None if st is None else st.astype(np.int64), label=label, source=src,
                 meta={"format": "csv", "delimiter": delim})


def read_csv_curve(path, label: str | None = None) -> Curve:
    """CSV with header ``angle_deg,torque_Nm`` (extra columns ignored; ``time_s`` and ``step``
    used if present); every variant of :func:`read_delimited_curve` is accepted."""
    return read_delimited_curve(path, label)


def read_atlas_trace(path, label: str | None = None) -> Curve:
    """Atlas Copco-style trace export: ``time(ms);torque(Nm);angle(°)``, decimal point or comma,
    cp1252 or UTF-8. Time must increase strictly; the angle may step back (the tool reverses)."""
    c = read_delimited_curve(path, label)
    if c.time_s is None:
        raise InputError(str(path), "header", "missing column 'time(ms)'")
    c.meta["format"] = "atlas_trace"
    return c


# ------------------------------------------------------------------------------ CS351 JSON

def strip_cs351_verdict(doc: dict) -> dict:
    """A deep copy of a CS351 document without any field that carries the station's verdict."""
    out = json.loads(json.dumps(doc))
    for k in CS351_VERDICT_FIELDS:
        out.pop(k, None)
    for st in out.get("tightening steps", []) or []:
        if isinstance(st, dict):
            for k in CS351_STEP_VERDICT_FIELDS:
                st.pop(k, None)
    return out


def cs351_curve(doc: dict, src: str = "cs351") -> Curve:
    """Curve from an already-parsed CS351 channel document. Steps share their boundary sample,
    which is kept once; the label is the file's own ``result`` if present."""
    if not isinstance(doc, dict) or "tightening steps" not in doc:
        raise InputError(src, "tightening steps", "not a CS351/Nexo export (no 'tightening steps' list)")
    if doc.get("format", "channel") != "channel":  # older firmware writes no 'format' at all
        raise InputError(src, "format", f"format {doc.get('format')!r}: only the 'channel' layout is read")
    unit = str(doc.get("torque unit", "Nm")).strip()
    if unit != "Nm":
        raise InputError(src, "torque unit", f"wrong units {unit!r}: expected 'Nm'")
    steps = doc["tightening steps"]
    if not isinstance(steps, list) or not steps:
        raise InputError(src, "tightening steps", "no steps")
    A, T, TM, S, names = [], [], [], [], []
    for k, st in enumerate(steps):
        fld = f"tightening steps[{k}].graph"
        g = st.get("graph") if isinstance(st, dict) else None
        if not isinstance(g, dict):
            raise InputError(src, fld, "missing graph")
        for key in ("angle values", "torque values"):
            if key not in g:
                raise InputError(src, f"{fld}.{key}", "missing")
        a = _floats(g["angle values"], src, f"{fld}.angle values")
        t = _floats(g["torque values"], src, f"{fld}.torque values")
        tm = _floats(g["time values"], src, f"{fld}.time values") if "time values" in g else None
        if a.size != t.size or (tm is not None and tm.size != a.size):
            raise InputError(src, fld, "angle, torque and time arrays differ in length")
        if a.size == 0:
            continue
        if A and tm is not None and TM and TM[-1].size and abs(tm[0] - TM[-1][-1]) < 1e-9 and abs(a[0] - A[-1][-1]) < 1e-9:
            a, t, tm = a[1:], t[1:], tm[1:]  # shared boundary sample
        A.append(a); T.append(t); S.append(np.full(a.size, k)); names.append(str(st.get("name", f"step{k}")))
        TM.append(tm if tm is not None else np.full(a.size, np.nan))
    if not A or sum(x.size for x in A) == 0:
        raise InputError(src, "tightening steps", "no samples in any step")
    angle = np.concatenate(A)
    torque = np.concatenate(T)
    tm = np.concatenate(TM)
    tm = None if np.isnan(tm).any() else tm
    _check_angle(angle, src, "angle values", ANGLE_BACKSTEP_TOL_DEG)
    if tm is not None and tm.size > 1 and np.diff(tm).min() < 0:
        raise InputError(src, "time values", "time decreases")
    res = doc.get("result")
    label = _CS351_LABELS.get(str(res).strip().upper()) if res is not None else None
    meta = {"format": "cs351", "prg name": doc.get("prg name"), "cycle": doc.get("cycle"),
            "id code": doc.get("id code")}
    return Curve(angle, torque, tm, np.concatenate(S), tuple(names), label, src, meta)


def read_cs351_json(path, label: str | None = None) -> Curve:
    path = Path(path)
    src = str(path)
    text = _decode(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(src, "json", f"invalid JSON ({e.msg} at line {e.lineno})") from None
    c = cs351_curve(doc, src)
    if label is not None:
        c.label = label
    return c


# ------------------------------------------------------------------------------ dispatch

def read_curve(path, label: str | None = None) -> Curve:
    """Any supported file: ``.json`` -> CS351/Nexo; anything else -> delimited text (CSV,
    semicolon or tab, Atlas Copco traces)."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        return read_cs351_json(path, label)
    return read_delimited_curve(path, label)


def collect_curve_files(inputs) -> list[tuple[Path, str | None]]:
    """Expand files and folders into (file, folder_label). A file inside a sub-folder of a given
    folder takes that sub-folder's name as its label (``ok/``, ``cross_thread/``...); files lying
    directly in a given folder, and files given by name, carry no folder label (the file's own
    label, e.g. CS351 ``result``, is used)."""
    out = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            for f in sorted(p.rglob("*")):
                if f.is_file() and f.suffix.lower() in CURVE_SUFFIXES and f.name != "SOURCE.md":
                    rel = f.relative_to(p)
                    lab = rel.parts[0].lower() if len(rel.parts) > 1 else None
                    out.append((f, lab))
        elif p.is_file():
            out.append((p, None))
        else:
            raise InputError(str(p), "input", "no such file or folder")
    if not out:
        raise InputError(", ".join(map(str, inputs)) or "-", "input", "no curve files found")
    return out


def load_curves(inputs, need_label: bool = False) -> list[Curve]:
    curves = []
    for f, lab in collect_curve_files(inputs):
        c = read_curve(f, lab)
        if lab is not None:
            c.label = lab
        if need_label and not c.label:
            raise InputError(str(f), "label", "no label: put the file in a sub-folder named after its class "
                                              "(ok/, cross_thread/, ...) or use a format that carries one")
        curves.append(c)
    return curves


def write_csv_curve(path, curve: Curve) -> None:
    """Atomic CSV writer (angle_deg,torque_Nm[,time_s][,step])."""
    path = Path(path)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    cols = [("angle_deg", curve.angle_deg), ("torque_Nm", curve.torque_Nm)]
    if curve.time_s is not None:
        cols.append(("time_s", curve.time_s))
    if curve.step is not None:
        cols.append(("step", curve.step))
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(",".join(n for n, _ in cols) + "\n")
        for row in zip(*(v for _, v in cols)):
            fh.write(",".join(f"{x:.6g}" for x in row) + "\n")
    os.replace(tmp, path)
