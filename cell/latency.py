"""How long the controller's computations take, in simulated time.

Perception, inverse kinematics and planning run inside the controller between two hardware
actions. On a real cell the arm stands still while they run, so they belong in the cycle
time. The program therefore follows every computation with a ``Compute`` action whose
duration comes from this model, never from the wall clock: the same scenario and seed give the
same simulated run on any machine and under any load.

The model is affine in the work done (per megapixel and per hole for image processing, per
hole for planning). Its defaults were measured on the development machine (2 shared cores,
pydrake 1.51.1, Python 3.11) with ``python -m cell.latency``: the median process CPU time of
repeated calls (so that other load on the shared machine does not inflate them) of hole
detection, marker centre and registration on synthetic 0.6 MP and 10 MP frames with six holes
(detect 20-25 ms / 41-60 ms, marker 5-8 / 10-15 ms, registration 4.5 ms), a seeded camera IK
stop (4-6 ms) and ``plan_job`` on the paper plate and dense40 (0.9-1.4 s for 30-40 holes).
The per-hole detection cost (~2.5 ms) is bench_detect's (89-94 ms per 10 MP frame with 20
holes, docs/perception.md). The controller runs at 50 Hz, so each computation holds the arm
for at least one 20 ms tick. A scenario sets its own in its ``latency:`` block,
e.g. ``latency: {detect_base_s: 0.05, detect_s_per_mpx: 0.04}`` for a faster vision PC; all
zeros reproduce the old "compute takes no time" model.
"""
import math
from dataclasses import dataclass   # no "from __future__ import annotations": yaml_load_typed reads the field types


@dataclass
class Latency:
    """Simulated duration (s) of each controller computation."""
    detect_base_s: float = 0.015      # hole detection in a frame: fixed part ...
    detect_s_per_mpx: float = 0.0015  # ... per megapixel ...
    detect_s_per_hole: float = 0.0025  # ... and per hole found (Python per candidate)
    marker_base_s: float = 0.005      # marker / pressed-mark centre in a frame
    marker_s_per_mpx: float = 0.0007
    register_s: float = 0.005         # constellation registration + target identity check
    register_free_s: float = 0.0175   # ... with the scale and shear free (the recovery): 3.5 x the rigid one,
                                      # measured on dense40 cell 5051's refused sub-area photos (64 / 18 ms)
    ik_s: float = 0.005               # one seeded inverse-kinematics stop
    fit_s: float = 0.001              # a frame or affine fit from a handful of points
    plan_base_s: float = 0.2          # plan_job (layout ILP, sequence, IK of every stop) ...
    plan_per_hole_s: float = 0.03     # ... per hole

    def detect(self, pixels: int, n_holes: int = 0) -> float:
        return self.detect_base_s + self.detect_s_per_mpx * pixels * 1e-6 + self.detect_s_per_hole * n_holes

    def marker(self, pixels: int) -> float:
        return self.marker_base_s + self.marker_s_per_mpx * pixels * 1e-6

    def plan(self, n_holes: int) -> float:
        return self.plan_base_s + self.plan_per_hole_s * n_holes

    def validate(self, source: str) -> None:
        from dataclasses import fields

        from models.errors import InputError

        for f in fields(self):
            v = getattr(self, f.name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise InputError(source, f"latency.{f.name}", f"must be finite and >= 0 (s), got {v}")


def measure(repeats: int = 5) -> dict:
    """Time each computation here, for the defaults only (never during a run). Process CPU
    time, not wall time: the machine is shared, and CPU time is what a dedicated controller
    would spend (the computations are single-threaded)."""
    import statistics
    import time
    from types import SimpleNamespace

    import numpy as np

    from models.end_effector import WORKING_DISTANCE
    from models.panel import load_panel
    from models import PANELS_DIR
    from perception.holes import detect_holes
    from perception.marker import find_marker_center
    from planning.ik import StopIk
    from perception.registration import register_constellation
    from planning.job import plan_job

    def med(fn):
        ts = []
        for _ in range(repeats):
            t0 = time.process_time()
            fn()
            ts.append(time.process_time() - t0)
        return statistics.median(ts)

    rng = np.random.default_rng(0)
    out = {}
    for rows, cols in ((687, 916), (2748, 3664)):
        img = np.full((rows, cols), 190, np.uint8)
        yy, xx = np.mgrid[:rows, :cols]
        for k in range(6):   # a few dark countersunk holes
            r, c = rng.uniform(0.2, 0.8) * rows, rng.uniform(0.2, 0.8) * cols
            d = np.hypot(yy - r, xx - c)
            img[d < 0.02 * cols] = 130
            img[d < 0.012 * cols] = 5
        mm_px = WORKING_DISTANCE * 1e3 / (8571.43 * cols / 3664)   # the shipped cameras' scale
        out[f"detect_{rows * cols / 1e6:.2f}mpx_s"] = med(lambda: detect_holes(img, mm_px))
        dot = np.full((rows, cols), 230, np.uint8)
        dot[np.hypot(yy - rows / 2, xx - cols / 2) < 3.0 / mm_px] = 10
        out[f"marker_{rows * cols / 1e6:.2f}mpx_s"] = med(lambda: find_marker_center(dot, mm_px, disc_mm=6.0))
        dets = detect_holes(img, mm_px)
        drawing = [SimpleNamespace(id=f"H{k}", size=d.size, countersink_mm=None) for k, d in enumerate(dets)]
        pred = np.array([[d.row_px + 3.0, d.col_px - 2.0] for d in dets]).reshape(-1, 2)
        out[f"register_{len(dets)}holes_s"] = med(lambda: register_constellation(dets, drawing, pred, mm_px, (rows, cols)))
    panel = load_panel(PANELS_DIR / "paper_plate.yaml")
    size = (panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3)
    ik = StopIk(plate_size_m=size)
    q = ik.camera((panel.width_mm / 2, panel.height_mm / 2)).q
    pts = [(h.x_mm, h.y_mm) for h in panel.holes[:repeats * 2]]
    t0 = time.process_time()
    for p in pts:
        q = ik.camera(p, q).q
    out["ik_s"] = (time.process_time() - t0) / len(pts)
    for name in ("paper_plate", "dense40"):
        panel = load_panel(PANELS_DIR / f"{name}.yaml")
        t0 = time.process_time()
        plan_job(panel, fov_mm=(30.0, 22.5), margin_mm=1.0)
        out[f"plan_{len(panel.holes)}holes_s"] = time.process_time() - t0
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(measure(), indent=2))
