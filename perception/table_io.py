"""Reading a measured table (CSV with a header) for the calibration verbs: every column
named, every row the header's length, or one InputError naming the file, the row and the column."""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from models.errors import InputError


def _not_csv_hint(path: str, first_line: str, columns) -> str | None:
    """Why a file whose header lacks the columns is probably not a comma-separated table."""
    want = ",".join(columns)
    t = first_line.lstrip()
    if t[:1] in "[{":
        return f"looks like JSON; expected CSV with header {want}"
    if t.startswith(("---", "- ", "%YAML")) or (":" in t and "," not in t.split(":", 1)[0]
                                                 and not any(c in first_line for c in ",;\t")):
        return f"looks like YAML; expected CSV with header {want}"
    for delim, name in ((";", "semicolons"), ("\t", "tabs"), ("|", "bars")):
        if delim in first_line and all(c in [h.strip() for h in first_line.split(delim)] for c in columns):
            return (f"the columns are separated by {name}, not commas; expected CSV with header {want} "
                    "(and '.' as the decimal point)")
    return None


def read_csv_columns(path, columns) -> np.ndarray:
    """The named columns of a CSV as an (N, len(columns)) float array, or an InputError that
    names the file, the field and the row (rows counted from 0 after the header). A column name
    given twice, or a row with more or fewer fields than the header (an unquoted thousands
    separator, a stray comma), is refused: which copy or which field is meant cannot be told."""
    path = str(path)
    if os.path.isdir(path):
        raise InputError(path, "file", "is a directory, not a CSV file")
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            raw_header = next(reader, None)
            header = [h.strip() for h in (raw_header or [])]
            if not any(header):
                raise InputError(path, "header", f"empty file; expected CSV with header {','.join(columns)}")
            missing = [c for c in columns if c not in header]
            if missing:
                hint = _not_csv_hint(path, ",".join(raw_header), columns)
                if hint:
                    raise InputError(path, "header", hint)
                shown = ",".join(header)
                if len(shown) > 120:
                    shown = shown[:117] + "..."
                raise InputError(path, "header", f"missing column(s) {','.join(missing)} (found {shown})")
            dups = sorted({h for h in header if h and header.count(h) > 1})
            if dups:
                raise InputError(path, f"header ({dups[0]})",
                                 f"column {dups[0]!r} appears {header.count(dups[0])} times (columns "
                                 f"{[i for i, h in enumerate(header) if h == dups[0]]}): which one is meant "
                                 "cannot be told")
            index = {c: header.index(c) for c in columns}
            rows = []
            i = -1
            for rec in reader:
                if all(str(v).strip() == "" for v in rec):
                    continue
                i += 1
                if len(rec) != len(header):
                    why = ("more than the header's {n} (an unquoted thousands separator or decimal comma, or a "
                           "stray comma?)" if len(rec) > len(header) else "fewer than the header's {n} (a missing value?)")
                    raise InputError(path, f"row {i} (line {reader.line_num})",
                                     f"has {len(rec)} fields, " + why.format(n=len(header)))
                vals = []
                for c in columns:
                    raw = rec[index[c]]
                    try:
                        x = float(raw)
                    except (TypeError, ValueError):
                        raise InputError(path, f"{c} (row {i})", f"expected a number, got {raw!r}") from None
                    if not math.isfinite(x):
                        raise InputError(path, f"{c} (row {i})", f"must be finite, got {raw!r}")
                    vals.append(x)
                rows.append(vals)
    except OSError as e:
        raise InputError(path, "file", e.strerror or str(e)) from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError(path, "file", f"not a readable CSV: {e}") from None
    return np.array(rows, dtype=float).reshape(-1, len(columns))


def csv_header(path) -> list[str]:
    """The stripped column names of a CSV (empty when it has none)."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            return [h.strip() for h in (next(csv.reader(f), None) or [])]
    except (OSError, UnicodeDecodeError, csv.Error):
        return []


def _with_source(e: InputError, path: str, field_names: dict) -> InputError:
    """Re-raise a maths-level InputError with the file name and the CSV column names."""
    return InputError(path, field_names.get(e.field, e.field), e.message)


# --------------------------------------------------------------------------- calibrate
