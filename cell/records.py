"""The run's records: durable files and the append-only hole log.

Records are sacred: every write is atomic (a temporary file renamed over the target) or an
fsynced append, so a kill at any moment leaves either the old or the new file, and at worst a
last log line cut short, which ``read_log`` detects and drops with a warning.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from models.errors import InputError

LOG = "log.jsonl"


def atomic_write(path: Path, text: str | bytes) -> None:
    """Write to a temporary file in the same folder and rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    mode = "wb" if isinstance(text, bytes) else "w"
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, mode) as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_log(path: Path, warn=print) -> list[dict]:
    """Records of a run log. A last line that does not parse (cut by a kill) is dropped with a
    warning; a bad line elsewhere is an error naming the line."""
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_bytes().split(b"\n")
    records = []
    for n, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            records.append(json.loads(raw))
        except ValueError:
            if all(not x.strip() for x in lines[n:]):
                warn(f"screwcell: warning: {path}: line {n}: incomplete last record (interrupted run) dropped")
                _truncate_to(path, sum(len(x) + 1 for x in lines[:n - 1]))
                break
            raise InputError(str(path), f"line {n}", "corrupt log record") from None
    return records


def _truncate_to(path: Path, size: int) -> None:
    with open(path, "r+b") as f:
        f.truncate(size)
        f.flush()
        os.fsync(f.fileno())


class RunLog:
    """Append-only JSON-lines log, durable line by line."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._f = open(self.path, "a", encoding="utf-8")

    def append(self, record: dict) -> None:
        self._f.write(json.dumps(record, default=json_default) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self):
        self._f.close()


def json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)


_json_default = json_default   # old spelling


def write_curve_csv(path: Path, curve) -> None:
    rows = ["angle_deg,torque_Nm,step"]
    step = curve.step if curve.step is not None else np.full(len(curve.angle_deg), -1)
    rows += [f"{a:.4f},{t:.5f},{int(s)}" for a, t, s in zip(curve.angle_deg, curve.torque_Nm, step)]
    atomic_write(path, "\n".join(rows) + "\n")
