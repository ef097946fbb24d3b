"""Metric screw sizes M2-M5: hole geometry, thread data and tightening targets.

Bore = tap-drill diameter, countersink = 90 deg chamfer diameter at the surface (the values the
project was commissioned with). Thread pitch and pitch diameter d2 = d - 0.6495 P follow ISO 724.
Head bearing diameter Dkm is the mean friction diameter of a countersunk head (ISO 10642 head
dk, averaged with d). Target torques are typical for steel machine screws into aluminium
(VDI 2230 with mu ~ 0.12 and a preload well inside the aluminium thread's strip limit).
"""
from __future__ import annotations

from dataclasses import dataclass

from .errors import InputError


@dataclass(frozen=True)
class ScrewSize:
    name: str
    d_mm: float            # nominal diameter
    pitch_mm: float        # thread pitch P
    bore_mm: float         # tap-drill bore seen by the camera
    countersink_mm: float  # chamfer diameter at the plate surface
    head_dk_mm: float      # countersunk head diameter
    target_torque_Nm: float

    @property
    def d2_mm(self) -> float:
        """Pitch diameter (ISO 724)."""
        return self.d_mm - 0.649519 * self.pitch_mm

    @property
    def dkm_mm(self) -> float:
        """Mean head friction diameter used in the VDI 2230 torque relation."""
        return 0.5 * (self.head_dk_mm + self.d_mm)


SCREW_SIZES: dict[str, ScrewSize] = {
    s.name: s
    for s in (
        ScrewSize("M2", 2.0, 0.40, 1.60, 4.4, 3.8, 0.35),
        ScrewSize("M2.5", 2.5, 0.45, 2.05, 5.5, 4.7, 0.60),
        ScrewSize("M3", 3.0, 0.50, 2.50, 6.3, 5.5, 1.00),
        ScrewSize("M3.5", 3.5, 0.60, 2.90, 8.2, 7.3, 1.50),
        ScrewSize("M4", 4.0, 0.70, 3.30, 9.4, 8.4, 2.20),
        ScrewSize("M5", 5.0, 0.80, 4.20, 10.4, 9.3, 4.50),
    )
}


def screw_size(name: str, source: str | None = None, field: str = "size") -> ScrewSize:
    """Look a size up by name ("M3", case-insensitive); unknown sizes are an InputError."""
    key = str(name).strip().upper()
    if key not in SCREW_SIZES:
        raise InputError(source, field, f"unknown screw size {name!r} (known: {', '.join(SCREW_SIZES)})")
    return SCREW_SIZES[key]


def size_from_bore(bore_mm: float) -> str:
    """The size whose tap-drill bore is nearest to a measured bore diameter."""
    return min(SCREW_SIZES.values(), key=lambda s: abs(s.bore_mm - bore_mm)).name
