"""Readers for tightening curves: plain CSV, Bosch Rexroth CS351/Nexo JSON, Atlas Copco traces.

Every reader returns a validated ``Curve`` or raises ``InputError(file, field, message)``.
For CS351 files the station's own verdict (``result``, ``quality code``, ``last cmd``, each
step's ``result`` and the ``tightening functions`` with their actual values) is read *only*
as the label; the curve carries angle, torque, time and the step boundaries and nothing else.
"""
from __future__ import annotations

import csv
import io
import json
import os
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


def _read_text(path: Path) -> str:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(str(path), "file", f"cannot read: {e}") from None
    if not text.strip():
        raise InputError(str(path), "file", "empty file")
    return text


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
    d = np.diff(angle)
    if d.size and d.min() < -tol:
        i = int(np.argmin(d))
        raise InputError(src, fld, f"angle decreases by {-d[i]:.3g} deg at sample {i + 1}; "
                                   f"expected a cumulative (non-decreasing) tightening angle")


# ------------------------------------------------------------------------------ plain CSV

def read_csv_curve(path, label: str | None = None) -> Curve:
    """CSV with header ``angle_deg,torque_Nm`` (extra columns ignored; ``time_s`` used if present)."""
    path = Path(path)
    src = str(path)
    text = _read_text(path)
    rows = list(csv.reader(io.StringIO(text)))
    header = [h.strip() for h in rows[0]]
    lower = [h.lower() for h in header]
    if "angle_deg" not in lower or "torque_nm" not in lower:
        units = [h for h in header if h.lower().startswith(("angle", "torque"))]
        if units:
            raise InputError(src, "header", f"wrong units {units}: expected columns angle_deg,torque_Nm")
        raise InputError(src, "header", f"expected columns angle_deg,torque_Nm, got {header}")
    ia, it = lower.index("angle_deg"), lower.index("torque_nm")
    itm = lower.index("time_s") if "time_s" in lower else None
    ist = lower.index("step") if "step" in lower else None  # controller step (phase boundary)
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    if not body:
        raise InputError(src, "file", "no samples after the header")
    try:
        angle = _floats([r[ia] for r in body], src, "angle_deg")
        torque = _floats([r[it] for r in body], src, "torque_Nm")
        tm = _floats([r[itm] for r in body], src, "time_s") if itm is not None else None
        st = _floats([r[ist] for r in body], src, "step").astype(np.int64) if ist is not None else None
    except IndexError:
        raise InputError(src, "file", "a row has fewer columns than the header") from None
    _check_angle(angle, src, "angle_deg", ANGLE_BACKSTEP_TOL_DEG)
    return Curve(angle, torque, tm, st, label=label, source=src, meta={"format": "csv"})


# ------------------------------------------------------------------------- Atlas Copco trace

def read_atlas_trace(path, label: str | None = None) -> Curve:
    """Atlas Copco-style trace export: ``time(ms);torque(Nm);angle(°)``, decimal point or comma.

    Time must increase strictly; the angle may step back (the tool reverses at the end)."""
    path = Path(path)
    src = str(path)
    text = _read_text(path)
    lines = [ln for ln in text.splitlines() if ln.strip()]
    header = [h.strip().lower().replace(" ", "") for h in lines[0].split(";")]
    want = {"time": "time(ms)", "torque": "torque(nm)", "angle": "angle(°)"}
    idx = {}
    for key, exact in want.items():
        hits = [i for i, h in enumerate(header) if h.startswith(key)]
        if not hits:
            raise InputError(src, "header", f"missing column {exact!r} in {lines[0]!r}")
        if header[hits[0]] not in (exact, exact.replace("°", "deg")):
            raise InputError(src, "header", f"wrong units {header[hits[0]]!r}: expected {exact!r}")
        idx[key] = hits[0]
    cols = {k: [] for k in idx}
    for n, ln in enumerate(lines[1:], start=2):
        parts = [p.strip().replace(",", ".") for p in ln.split(";")]
        try:
            for k, i in idx.items():
                cols[k].append(parts[i])
        except IndexError:
            raise InputError(src, f"line {n}", "fewer columns than the header") from None
    if not cols["time"]:
        raise InputError(src, "file", "no samples after the header")
    tm = _floats(cols["time"], src, "time(ms)") / 1000.0
    torque = _floats(cols["torque"], src, "torque(Nm)")
    angle = _floats(cols["angle"], src, "angle(°)")
    if tm.size > 1 and np.diff(tm).min() <= 0:
        raise InputError(src, "time(ms)", "time must increase strictly")
    return Curve(angle, torque, tm, label=label, source=src, meta={"format": "atlas_trace"})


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
    if not isinstance(doc, dict) or doc.get("format") != "channel" or "tightening steps" not in doc:
        raise InputError(src, "format", "not a CS351/Nexo channel export (need format 'channel' and 'tightening steps')")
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
    text = _read_text(path)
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
    """Any supported file, by content: JSON -> CS351; ';'-separated with time(ms) -> Atlas trace;
    else plain CSV."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        return read_cs351_json(path, label)
    text = _read_text(path)
    first = text.lstrip("\ufeff").splitlines()[0].lower()
    if ";" in first and "time" in first:
        return read_atlas_trace(path, label)
    return read_csv_curve(path, label)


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
