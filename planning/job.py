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
    predicted: dict = field(default_factory=dict)   # "plan", "paper": planning.cycle_time.Prediction (with ``cycle``)
    order_tables: dict = field(default_factory=dict)  # the optimised order's cost tables (with ``cycle``): hop, via,
                                                      # start_hop, start_via, photo_of, batch (planning.cycle_order)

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


def centre_photos_on_holes(layout: Layout, panel, fov_mm, margin_mm, match_tol_mm=1.0) -> Layout:
    """Each photo re-centred on one of its own holes where all its holes stay in view (the one
    nearest the layout's centre): the sub-area photo is then taken from the camera stop over
    that hole, and the travel to its first hole is a correction of millimetres."""
    from dataclasses import replace as _replace

    from scipy.spatial import cKDTree

    from .subarea_layout import constellation_ambiguity, half_widths

    xy = panel.xy()
    sizes = np.array([h.size for h in panel.holes])
    a, b = half_widths([h.countersink_mm for h in panel.holes], fov_mm, margin_mm, panel.name)
    tree = cKDTree(xy)
    photos = []
    for p in layout.photos:
        m = np.asarray(p.hole_index, int)
        ok = [i for i in m if np.all(np.abs(xy[m, 0] - xy[i, 0]) <= a[m]) and np.all(np.abs(xy[m, 1] - xy[i, 1]) <= b[m])]
        if not ok:
            photos.append(p)
            continue
        i = min(ok, key=lambda i: np.hypot(*(xy[i] - np.asarray(p.center_mm))))
        c = (float(xy[i, 0]), float(xy[i, 1]))
        land, amb, shift = constellation_ambiguity(xy, sizes, m, fov_mm, c, match_tol_mm, tree=tree)
        photos.append(_replace(p, center_mm=c, landing_tolerance_mm=land, ambiguity=amb, ambiguity_shift_mm=shift))
    return _replace(layout, photos=photos)


def plan_job(panel, X_WF=None, fov_mm=DEFAULT_FOV_MM, margin_mm=DEFAULT_MARGIN_MM, feeder: Feeder | None = None,
             q_seed=None, times: CycleTimes = CycleTimes(), time_limit_s=None, seed=0, plant=None, diagram=None,
             node_limit=None, tour_iterations=None, sequence: str = "optimised", photos_on_holes: bool = False,
             cycle=None, order_iterations: int | None = None) -> Plan:
    """Plan a panel: optimal photos (ILP), cycle-time sequence, IK of every stop.

    Reproducible: the photo ILP runs on ``node_limit`` branch-and-bound nodes per independent
    group (default ``subarea_layout.DEFAULT_NODE_LIMIT``) and the photo tour on
    ``tour_iterations`` kicks (default ``tsp.default_kicks``); nothing depends on the wall
    clock, so the same panel and seed give the same plan under any load. ``time_limit_s`` is
    deprecated: still accepted, it is mapped to a node budget at a fixed rate. ``timing_s`` is
    informational only. ``sequence="row"`` returns the paper's plan instead (the overlapping
    grid's photos row by row, holes row by row in each), the baseline of the optimised one.

    ``cycle`` (a ``planning.cycle_time.CellTiming``, the cell's): the hole order is then
    optimised on the cycle-time model's predicted cycle -- orientation alternating with every
    offset move, photos taken on first need, feeders on the way, the fast process's batches
    (camera path out, driver legs back) -- and ``cycle_time_s`` /
    ``baseline_cycle_time_s`` are the model's predicted runs of this plan and of the paper's
    (grid photos, row order, ``process: paper``); ``predicted`` holds both predictions."""
    if sequence not in ("optimised", "row"):
        raise ValueError(f"sequence must be 'optimised' or 'row', not {sequence!r}")
    import time

    feeder = feeder or BLOW_FEED
    t = {}
    t0 = time.perf_counter()
    layout = subarea_layout(panel, fov_mm, margin_mm, "ilp", time_limit_s=time_limit_s, node_limit=node_limit)
    grid = subarea_layout(panel, fov_mm, margin_mm, "grid")
    if photos_on_holes:
        layout = centre_photos_on_holes(layout, panel, fov_mm, margin_mm)
        grid = centre_photos_on_holes(grid, panel, fov_mm, margin_mm)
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
    if cycle is not None:
        return _cycle_plan(panel, solver, stops, layout, grid, grid_q, seq, base, ids, t, cycle, sequence, seed,
                           order_iterations, feeder)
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


def hole_photo(photos, key="hole_ids") -> dict:
    """Which photo each hole is positioned from: the last photo (by index) that holds it. One
    rule for the planner's order costs, the fixtured program, the loose board's program and
    the cycle-time prediction (``key``: ``hole_ids`` gives ids, ``hole_index`` indices)."""
    return {h: k for k, p in enumerate(photos) for h in getattr(p, key)}


def _cycle_plan(panel, solver, stops, layout, grid, grid_q, seq, base, ids, t, cycle, sequence, seed, iterations, feeder):
    """The plan on the cycle-time model (see ``plan_job``'s ``cycle``)."""
    import time
    from dataclasses import replace

    from .cycle_holes import batch_size
    from .cycle_order import batch_costs, batch_order_cost
    from .cycle_time import PAPER, hole_stops, optimise_order, predict_run, travel_costs

    t0 = time.perf_counter()
    feeders = dict(feeder.positions_mm) if feeder.kind == "presenter" else None
    sizes = [h.size for h in panel.holes]

    def model(photos):
        hs = hole_stops(solver, panel.xy(), sizes, [p.center_mm for p in photos], stops.home, cycle.approx_error_mm, feeders,
                        cycle.drawing_offset_mm)
        return hs, hole_photo(photos, "hole_index")

    g_stops, g_photo_of = model(grid.photos)
    paper = predict_run(replace(cycle, process=PAPER), stops.home, g_stops, list(base.holes), g_photo_of)
    order_tables = {}
    if sequence == "row":
        photos, order, photo_q, lay = grid.photos, list(base.holes), grid_q, grid
        pred = predict_run(cycle, stops.home, g_stops, order, g_photo_of)
    else:
        # two candidate photo sets: the layout (fewest photos) and the grid (the paper's: a
        # photo centred on each hole, after which the first precise photo needs no correction
        # most times, planning.cycle_clock.CellTiming.corrections); each with its order on the
        # model, the one with the shorter predicted run kept
        n = len(seq.holes)
        budget = iterations if iterations is not None else min(20000, 60 * n * n)
        best = None
        for photos_c, photo_q_c, lay_c, start in ((layout.photos, stops.photo, layout, seq.holes),
                                                   (grid.photos, grid_q, grid, base.holes)):
            hs, photo_of_c = (model(photos_c) if lay_c is layout else (g_stops, g_photo_of))
            hop, via, sh, sv = travel_costs(cycle, hs, photo_of_c, stops.home)
            k = batch_size(cycle, hs)
            cost_fn, tables = None, None
            if k > 1:       # batches: camera path out, driver legs back (cycle_order.batch_order_cost)
                tables = batch_costs(cycle, hs, photo_of_c)

                def cost_fn(o, hop=hop, via=via, photo_of_c=photo_of_c, sh=sh, sv=sv, tables=tables, k=k):
                    return batch_order_cost(hop, via, photo_of_c, o, sh, sv, tables, k)
            order_c, _ = optimise_order(hop, via, photo_of_c, list(start), sh, sv, iterations=budget, seed=seed,
                                        cost_fn=cost_fn)
            pred_c = predict_run(cycle, stops.home, hs, order_c, photo_of_c)
            if best is None or pred_c.total_s < best[1].total_s - 1e-9:
                best = (order_c, pred_c, photos_c, photo_q_c, lay_c, photo_of_c,
                        {"hop": hop, "via": via, "start_hop": sh, "start_via": sv, "photo_of": photo_of_c, "batch": k,
                         "batch_tables": tables})
        order, pred, photos, photo_q, lay, photo_of, order_tables = best
        g_photo_of = photo_of
    first_need = []
    for i in order:
        k = g_photo_of[i] if sequence == "row" else photo_of[i]
        if k not in first_need:
            first_need.append(k)
    t["cycle_model"] = time.perf_counter() - t0
    return Plan(
        photos=photos, photo_order=first_need, sequence=[ids[i] for i in order], photo_q=photo_q,
        hole_camera_q={ids[i]: stops.camera[i] for i in range(len(ids))},
        hole_driver_q={ids[i]: stops.driver[i] for i in range(len(ids))}, home_q=stops.home,
        cycle_time_s=pred.total_s, baseline_cycle_time_s=paper.total_s, photos_lower_bound=layout.lower_bound,
        optimal=layout.optimal if (sequence != "row" and lay is layout) else False, layout=lay, baseline_layout=grid,
        baseline_sequence=[ids[i] for i in base.holes], timing_s=t, predicted={"plan": pred, "paper": paper},
        order_tables=order_tables)
