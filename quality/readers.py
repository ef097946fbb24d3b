"""Readers for tightening curves: plain CSV, Bosch Rexroth CS351/Nexo JSON, Atlas Copco traces.

Every reader returns a validated ``Curve`` or raises ``InputError(file, field, message)``.
For CS351 files the station's own verdict (``result``, ``quality code``, ``last cmd``, each
step's ``result`` and the ``tightening functions`` with their actual values) is read *only*
as the label; the curve carries angle, torque, time and the step boundaries and nothing else.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from models.errors import InputError

from .columns import (_AMBIGUOUS_UNITS, _ANGLE_UNITS, _HEADER, _STEP_NAMES, _TIME_UNITS, _TORQUE_UNITS,  # noqa: F401
                      MEASURED_WORDS, SETPOINT_WORDS, _column, _column_role, _find_header, _pick_columns,
                      _split_line, _unit_factor)
from .curve import Curve

# Encoder jitter when the spindle stops: CS351 cumulative angles step back by up to ~1 deg.
# A larger backwards step means the file is not a cumulative tightening angle.
ANGLE_BACKSTEP_TOL_DEG = 5.0
CURVE_SUFFIXES = (".json", ".csv", ".txt", ".tsv")
CS351_VERDICT_FIELDS = ("result", "quality code", "last cmd")          # top level
CS351_STEP_VERDICT_FIELDS = ("result", "quality code", "last cmd", "tightening functions")
# a CS351 / Nexo ``result`` as a label: OK / IO (German "in Ordnung") and true are good runs,
# NOK / NIO and false failures; any other value leaves the run unlabelled (meta "result" keeps
# it, and ``fit --good`` skips such a run with a note instead of teaching it as good)
_CS351_LABELS = {"OK": "ok", "IO": "ok", "TRUE": "ok", "PASS": "ok", "GOOD": "ok",
                 "NOK": "nok", "NIO": "nok", "NOT OK": "nok", "FALSE": "nok", "FAIL": "nok", "BAD": "nok", "NG": "nok"}


def _floats(values, src: str, fld: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError) as e:
        raise InputError(src, fld, f"not a list of numbers ({e})") from None
    bad = ~np.isfinite(a)
    if bad.any():
        raise InputError(src, fld, f"non-finite value at sample {int(np.argmax(bad))}")
    return a


def _check_angle(angle: np.ndarray, src: str, fld: str, tol: float, where=None) -> None:
    """A cumulative angle runs one way (either sign: left-hand threads, loosening, signed
    controllers). The same rule with or without a time column: (1) no single step against the
    run's direction larger than tol (a reset, a second run in the file, a thousands separator read
    as a decimal mark: 1,776 as 1.776, a jump back mid-run); (2) after the run's largest angle the
    tool may come back (it reverses at the trace's end) but not turn forward again by more than
    tol from where it came back to (a second run). ``where(i)`` names sample i (a line number)."""
    if angle.size < 2:
        return
    dev = angle - angle[0]
    k = int(np.argmax(np.abs(dev)))
    sign = 1.0 if dev[k] >= 0 else -1.0
    at = where or (lambda i: f"sample {i}")
    d = sign * np.diff(angle)
    if d.min() < -tol:
        i = int(np.argmin(d))
        raise InputError(src, fld, f"angle steps back by {-d[i]:.3g} deg at {at(i + 1)} against the run's direction "
                                   f"(from {angle[i]:.5g} to {angle[i + 1]:.5g} deg): expected one cumulative "
                                   f"tightening angle (a second run in the file, or a thousands separator?)")
    tail = sign * angle[k:]
    rebound = tail - np.minimum.accumulate(tail)
    if rebound.max() > tol:
        i = k + int(np.argmax(rebound > tol))
        raise InputError(src, fld, f"angle turns forward again by more than {tol:g} deg at {at(i)}, after the run's "
                                   f"largest angle ({angle[k]:.5g} deg) and a step back: expected one cumulative "
                                   f"tightening angle (a reversal only at the trace's end; a second run in the file?)")


# ------------------------------------------------------------------------- delimited text
# Column names and units a controller export may use. Units are read from the header
# (``angle_deg``, ``Angle [deg]``, ``Torque (Nm)``, ``time(ms)``); anything else is refused.
def repeated_samples(tm, angle, torque, error) -> np.ndarray:
    """Which samples to keep, one rule for every reader with a time column: a sample that repeats
    the one before exactly (same time, angle and torque: every CS351 run has one, in a late step)
    is dropped (across a step boundary too: the shared boundary sample, kept in the earlier step as
    the CS351 reader does); a repeated time stamp with another angle or torque is refused (``error(k)`` for
    sample k), except for the trace's first two samples, which a CS351 controller stamps alike
    (289 of the 1,000 development runs: the clock starts after them)."""
    same_t = np.diff(tm) == 0
    exact = same_t & (np.diff(angle) == 0) & (np.diff(torque) == 0)
    other = same_t & ~exact
    other[:1] = False
    if other.any():
        raise error(int(np.argmax(other)) + 1)
    keep = np.ones(tm.size, dtype=bool)
    keep[1:] = ~exact
    return keep


def _refuse_toolstalk2(lines: list[str], src: str) -> None:
    """An Atlas Copco ToolsTalk 2 trace export (sections Task, TraceConversion with its conversion
    factors, measurement points, Trace Points in raw counts) is not read: said as such, not as a
    header without units."""
    head = [ln.strip().strip('"').lower() for ln in lines[:200]]
    if "traceconversion" in head or any("conversion factor" in ln for ln in head):
        raise InputError(src, "layout", "an Atlas Copco ToolsTalk 2 trace layout (Task, TraceConversion, conversion "
                                        "factor rows): this layout is not read; export the trace as a table with "
                                        "angle and torque columns and their units (e.g. angle_deg,torque_Nm)")


def _decode(path: Path) -> str:
    """Text of an export: UTF-8 (with or without BOM), UTF-16 with its BOM, else Windows-1252
    (Atlas Copco ToolsTalk); UTF-16 without a BOM and binary files are refused."""
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(str(path), "file", f"cannot read: {e}") from None
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):       # UTF-16 with its byte-order mark (Excel "Unicode text")
        try:
            return _nonempty(raw.decode("utf-16"), path)
        except UnicodeDecodeError:
            raise InputError(str(path), "encoding", "starts with a UTF-16 byte-order mark but is not UTF-16 "
                                                    "text: save it as UTF-8") from None
    if b"\x00" in raw[:4096]:
        utf16 = raw[:4096].count(b"\x00") * 4 >= min(len(raw), 4096)
        raise InputError(str(path), "encoding", "UTF-16 text without a byte-order mark: save it as UTF-8"
                         if utf16 else "binary data (NUL bytes), not a text export")
    for enc in ("utf-8-sig", "cp1252"):
        try:
            text = raw.decode(enc)
            break
        except UnicodeDecodeError:
            continue
    else:  # pragma: no cover - cp1252 decodes almost anything
        raise InputError(str(path), "file", "neither UTF-8 nor Windows-1252 text")
    return _nonempty(text, path)


def _nonempty(text: str, path: Path) -> str:
    if not text.strip():
        raise InputError(str(path), "file", "empty file")
    return text


def read_delimited_curve(path, label: str | None = None) -> Curve:
    """Any delimited export: comma, semicolon or tab; decimal point or (with ';' / tab) comma;
    UTF-8 or cp1252; metadata lines above the header; unit-labelled headers. Time stamps, when
    present, must increase (a repeated stamp is refused with its line number)."""
    path = Path(path)
    src = str(path)
    lines = _decode(path).splitlines()
    _refuse_toolstalk2(lines, src)
    h, delim, cells = _find_header(lines, src)
    cols = {}
    for q, j in _pick_columns(cells, src).items():
        cell = cells[j]
        cols[q] = (j, 1.0 if q == "step" else _unit_factor(src, cell, q, _column(cell)[1]), cell)
    comma_decimal = delim != ","
    marks = {}          # with ';' / tab: the first line with a decimal comma, the first with a point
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
            v = parts[j]
            if comma_decimal:
                if "," in v and "." in v:
                    raise InputError(src, f"line {n}", f"{cell!r} = {v!r} has a thousands separator: export "
                                                       "numbers without one")
                for mk in ",.":
                    if mk in v:
                        marks.setdefault(mk, (n, cell, v))
                if len(marks) == 2:
                    (n1, c1, v1), (n2, c2, v2) = sorted(marks.values())
                    raise InputError(src, f"line {n2}", f"{c2!r} = {v2!r} but {c1!r} = {v1!r} on line {n1}: "
                                                        "decimal commas and points mixed (a thousands separator?); "
                                                        "export numbers with one decimal mark and no separator")
                v = v.replace(",", ".")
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
        keep = repeated_samples(tm, arr["angle"], arr["torque"],
                                lambda k: InputError(src, f"line {lineno[k]}", f"duplicate time stamp {cols['time'][2]!r} = "
                                                     f"{data['time'][k]:g} (also on line {lineno[k - 1]}) with another "
                                                     "angle or torque"))
        if not keep.all():
            arr = {q: v[keep] for q, v in arr.items()}
            data = {q: [x for x, kp in zip(v, keep) if kp] for q, v in data.items()}
            lineno = [x for x, kp in zip(lineno, keep) if kp]
            tm = arr["time"]
        d = np.diff(tm)
        if (d < 0).any():
            k = int(np.argmax(d < 0)) + 1
            raise InputError(src, f"line {lineno[k]}", f"time stamp {data['time'][k]:g} goes backwards")
    angle, torque = arr["angle"], arr["torque"]
    # one cumulative angle, with or without time: a reversal only at the trace's end
    _check_angle(angle, src, cols["angle"][2], ANGLE_BACKSTEP_TOL_DEG, where=lambda i: f"line {lineno[i]}")
    st = arr.get("step")
    meta = {"format": "csv", "delimiter": delim}
    if st is not None:
        if np.any(st != np.round(st)) or st.min() < 0:
            k = int(np.argmax((st != np.round(st)) | (st < 0)))
            raise InputError(src, f"line {lineno[k]}", f"{cols['step'][2]!r} = {data['step'][k]:g}: a step number "
                                                       "is a whole number from 0 (or from 1)")
        if st.min() > 0:        # no step 0: numbered from 1, or a run that skipped its first step
            meta["first_step"] = int(st.min())  # (a rehit): cannot be told, so kept and said in the verdict
    return Curve(angle, torque, tm, None if st is None else st.astype(np.int64), label=label, source=src,
                 meta=meta)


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
    step = np.concatenate(S)
    if tm is not None and tm.size > 1:
        keep = repeated_samples(tm, angle, torque,
                                lambda k: InputError(src, "time values", f"duplicate time stamp {tm[k]:g} at sample {k} "
                                                                         "(also the one before) with another angle or torque"))
        angle, torque, tm, step = angle[keep], torque[keep], tm[keep], step[keep]
    _check_angle(angle, src, "angle values", ANGLE_BACKSTEP_TOL_DEG)
    if tm is not None and tm.size > 1 and np.diff(tm).min() < 0:
        raise InputError(src, "time values", "time decreases")
    res = doc.get("result")
    label = _CS351_LABELS.get(str(res).strip().upper()) if res is not None else None
    meta = {"format": "cs351", "prg name": doc.get("prg name"), "cycle": doc.get("cycle"),
            "id code": doc.get("id code")}
    if res is not None:
        meta["result"] = res
        if label is None:
            meta["result_unknown"] = True
    return Curve(angle, torque, tm, step, tuple(names), label, src, meta)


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


from .labels import collect_curve_files, load_curves, walk_curve_files  # noqa: E402,F401  (moved; kept here)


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
