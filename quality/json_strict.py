"""Strict JSON for the files the judgement is taught from: every number finite (a NaN or an
infinity in a templates file is damage, not data, and would silently accept everything), UTF-8,
and a one-line error naming the file and the field."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from models.errors import InputError


class _NonFinite(ValueError):
    pass


def _refuse_constant(name: str):
    raise _NonFinite(name)


def first_non_finite(v, where: str = "value"):
    """Dotted path of the first NaN/inf number in parsed JSON (huge literals such as 1e999
    parse to inf), else None."""
    if isinstance(v, float):
        return None if np.isfinite(v) else where
    if isinstance(v, list):
        if v:                 # fast path: a numeric (nested) array, all finite
            try:
                if np.isfinite(np.asarray(v, dtype=float)).all():
                    return None
            except (ValueError, TypeError):
                pass          # ragged, or strings and objects inside: walk it
        if v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            bad = np.nonzero(~np.isfinite(np.asarray(v, dtype=float)))[0]
            return f"{where}[{int(bad[0])}]" if bad.size else None
        pairs = [(f"{where}[{i}]", x) for i, x in enumerate(v)]
    elif isinstance(v, dict):
        pairs = [(f"{k}" if where == "value" else f"{where}.{k}", x) for k, x in v.items()]
    else:
        return None
    for key, x in pairs:
        r = first_non_finite(x, key)
        if r is not None:
            return r
    return None


def read_strict_json(path: Path, written_by: str, what: str):
    """Parsed JSON of ``path``; InputError (file, field) for an unreadable file, non-UTF-8 text,
    invalid JSON or a NaN / Infinity literal. ``written_by`` and ``what`` finish the messages."""
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(str(path), "file", f"cannot read: {e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(str(path), "encoding", f"not UTF-8 text (byte 0x{raw[e.start]:02x} at offset "
                                                f"{e.start}); {written_by}") from None
    try:
        return json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as e:
        raise InputError(str(path), "json", f"invalid JSON ({e.msg} at line {e.lineno})") from None
    except _NonFinite as e:
        raise InputError(str(path), "json", f"non-finite number {e} {what}") from None
