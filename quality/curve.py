"""The angle-torque curve of one tightening: the only thing a verdict may read.

Samples are (angle_deg, torque_Nm), optionally with time (s) and the controller's step index per
sample (phase boundaries: rundown, head contact, final rise). Labels and metadata travel with the
curve but are never inputs to a judgement.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from models.errors import InputError


@dataclass
class Curve:
    angle_deg: np.ndarray
    torque_Nm: np.ndarray
    time_s: np.ndarray | None = None
    step: np.ndarray | None = None            # int step index per sample (0-based), if known
    step_names: tuple[str, ...] = ()
    label: str | None = None                  # truth for fitting/scoring, never a feature
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        src = self.source or "curve"
        a = np.array(self.angle_deg, dtype=np.float64).ravel()
        t = np.array(self.torque_Nm, dtype=np.float64).ravel()
        if a.size == 0:
            raise InputError(src, "angle_deg", "curve has no samples")
        if a.size != t.size:
            raise InputError(src, "torque_Nm", f"{t.size} torque samples for {a.size} angle samples")
        if not np.all(np.isfinite(a)):
            raise InputError(src, "angle_deg", f"non-finite value at sample {int(np.argmin(np.isfinite(a)))}")
        if not np.all(np.isfinite(t)):
            raise InputError(src, "torque_Nm", f"non-finite value at sample {int(np.argmin(np.isfinite(t)))}")
        self.angle_deg, self.torque_Nm = a, t
        if self.time_s is not None:
            tm = np.array(self.time_s, dtype=np.float64).ravel()
            if tm.size != a.size or not np.all(np.isfinite(tm)):
                raise InputError(src, "time_s", "time must be finite with one value per sample")
            self.time_s = tm
        if self.step is not None:
            st = np.array(self.step, dtype=np.int64).ravel()
            if st.size != a.size:
                raise InputError(src, "step", "step index must have one value per sample")
            self.step = st

    def __len__(self) -> int:
        return int(self.angle_deg.size)

    @property
    def n_steps(self) -> int:
        return int(self.step.max()) + 1 if self.step is not None else 1

    def points(self) -> np.ndarray:
        """(n, 2) array of (angle_deg, torque_Nm)."""
        return np.column_stack([self.angle_deg, self.torque_Nm])

    def copy(self) -> "Curve":
        return Curve(self.angle_deg.copy(), self.torque_Nm.copy(),
                     None if self.time_s is None else self.time_s.copy(),
                     None if self.step is None else self.step.copy(),
                     tuple(self.step_names), self.label, self.source, dict(self.meta))
