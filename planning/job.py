"""``plan_job``: the whole plan for one panel -- photos, their order, the screw sequence, the
joint configuration of every stop and the predicted cycle time against the paper's baseline."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .ik import StopIk, _solver_for
from .sequence import BLOW_FEED, CycleTimes, Feeder, JobStops, baseline_sequence, row_by_row, sequence_job
from .subarea_layout import Layout, subarea_layout

# Field of view at the working height: 3664 x 2748 px at fx = fy ~ 8571 px, 0.15 m away.
DEFAULT_FOV_MM = (3664 * 150.0 / 8571.0, 2748 * 150.0 / 8571.0)
DEFAULT_MARGIN_MM = 1.0


@dataclass
class Plan:
    photos: list                  # subarea_layout.Photo (center_mm, hole_ids, ambiguity, ...)
    photo_order: list             # indices into photos
    sequence: list                # hole ids in screw order
    photo_q: np.ndarray           # (n_photos, 6) camera over each photo centre
    hole_camera_q: dict           # hole id -> (6,) camera over the hole
    hole_driver_q: dict           # hole id -> (6,) driver over the hole
    home_q: np.ndarray
    cycle_time_s: float
    baseline_cycle_time_s: float
    photos_lower_bound: int
    optimal: bool
    layout: Layout
    baseline_layout: Layout
    baseline_sequence: list = field(default_factory=list)
    timing_s: dict = field(default_factory=dict)

    @property
    def reduction(self) -> float:
        return 1.0 - self.cycle_time_s / self.baseline_cycle_time_s if self.baseline_cycle_time_s else 0.0


def _stops(solver: StopIk, panel, centres, q_seed, feeder: Feeder):
    xy = panel.xy()
    home = solver.camera((panel.width_mm / 2, panel.height_mm / 2), q_seed).q
    photo = np.empty((len(centres), 6))
    q = home
    for k in np.argsort([c[0] for c in centres]) if len(centres) else []:
        q = solver.camera(centres[k], q).q
        photo[k] = q
    cam = np.empty((len(xy), 6))
    drv = np.empty((len(xy), 6))
    q = home
    for i in row_by_row(xy):             # a continuous sweep keeps one IK branch
        q = solver.camera(xy[i], q).q
        cam[i] = q
        q = solver.driver(xy[i], q).q
        drv[i] = q
    fq = {}
    if feeder.kind == "presenter":
        for size in sorted({h.size for h in panel.holes}):
            if size not in feeder.positions_mm:
                from models.errors import InputError

                raise InputError("feeder", f"positions_mm.{size}", "no presenter feeder for this screw size")
            fq[size] = solver.driver(feeder.positions_mm[size], home).q
    return JobStops(home, photo, cam, drv, [h.size for h in panel.holes], fq)


def plan_job(panel, X_WF=None, fov_mm=DEFAULT_FOV_MM, margin_mm=DEFAULT_MARGIN_MM, feeder: Feeder | None = None,
             q_seed=None, times: CycleTimes = CycleTimes(), time_limit_s=None, seed=0, plant=None, diagram=None,
             node_limit=None, tour_iterations=None, sequence: str = "optimised") -> Plan:
    """Plan a panel: optimal photos (ILP), cycle-time sequence, IK of every stop.

    Reproducible: the photo ILP runs on ``node_limit`` branch-and-bound nodes per independent
    group (default ``subarea_layout.DEFAULT_NODE_LIMIT``) and the photo tour on
    ``tour_iterations`` kicks (default ``tsp.default_kicks``); nothing depends on the wall
    clock, so the same panel and seed give the same plan under any load. ``time_limit_s`` is
    deprecated: still accepted, it is mapped to a node budget at a fixed rate. ``timing_s`` is
    informational only. ``sequence="row"`` returns the paper's plan instead (the overlapping
    grid's photos row by row, holes row by row in each), the baseline of the optimised one."""
    if sequence not in ("optimised", "row"):
        raise ValueError(f"sequence must be 'optimised' or 'row', not {sequence!r}")
    import time

    feeder = feeder or BLOW_FEED
    t = {}
    t0 = time.perf_counter()
    layout = subarea_layout(panel, fov_mm, margin_mm, "ilp", time_limit_s=time_limit_s, node_limit=node_limit)
    grid = subarea_layout(panel, fov_mm, margin_mm, "grid")
    t["layout"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    size_m = (panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3)
    solver = _solver_for(X_WF, size_m, plant, diagram)
    centres = [p.center_mm for p in layout.photos]
    stops = _stops(solver, panel, centres, q_seed, feeder)
    grid_centres = [p.center_mm for p in grid.photos]
    grid_q = np.empty((len(grid_centres), 6))
    q = stops.home
    for k in np.argsort([c[0] for c in grid_centres]) if grid_centres else []:
        q = solver.camera(grid_centres[k], q).q
        grid_q[k] = q
    t["ik"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    members = [list(p.hole_index) for p in layout.photos]
    seq = sequence_job(stops, members, feeder, times, seed, iterations=tour_iterations)
    gstops = JobStops(stops.home, grid_q, stops.camera, stops.driver, stops.sizes, stops.feeder)
    base = baseline_sequence(gstops, grid_centres, [list(p.hole_index) for p in grid.photos], panel.xy(), feeder, times)
    t["sequence"] = time.perf_counter() - t0
    ids = [h.id for h in panel.holes]
    if sequence == "row":
        return Plan(
            photos=grid.photos, photo_order=list(base.photo_order), sequence=[ids[i] for i in base.holes],
            photo_q=grid_q, hole_camera_q={ids[i]: stops.camera[i] for i in range(len(ids))},
            hole_driver_q={ids[i]: stops.driver[i] for i in range(len(ids))}, home_q=stops.home,
            cycle_time_s=base.cycle_time_s, baseline_cycle_time_s=base.cycle_time_s,
            photos_lower_bound=layout.lower_bound, optimal=False, layout=grid, baseline_layout=grid,
            baseline_sequence=[ids[i] for i in base.holes], timing_s=t)
    return Plan(
        photos=layout.photos, photo_order=seq.photo_order, sequence=[ids[i] for i in seq.holes],
        photo_q=stops.photo, hole_camera_q={ids[i]: stops.camera[i] for i in range(len(ids))},
        hole_driver_q={ids[i]: stops.driver[i] for i in range(len(ids))}, home_q=stops.home,
        cycle_time_s=seq.cycle_time_s, baseline_cycle_time_s=base.cycle_time_s,
        photos_lower_bound=layout.lower_bound, optimal=layout.optimal, layout=layout, baseline_layout=grid,
        baseline_sequence=[ids[i] for i in base.holes], timing_s=t)
