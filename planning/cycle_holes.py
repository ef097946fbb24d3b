"""The predicted timeline of the screwing part, hole by hole (``predict_holes``) and of the
whole run (``predict_run``), on the controller's clock rules (``planning.cycle_clock``)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .cycle_clock import CellTiming, Clock
from .cycle_process import camera_stop, flip_j6, turn_j6, turn_sign
from .moves import move_duration


# ---------------------------------------------------------------------------- per hole
def feed_trip(clock: Clock, q_from, q_feeder, q_back=None):
    """Presenter feeding: to the feeder (the driver over it), pick (slide down, up), and back
    to ``q_back`` (the paper's order: after the precise positioning) or on to the next hole
    (``q_back`` None: fast, the pick on the way). Returns the pose it ends in."""
    c = clock.c
    p = c.process
    clock.phase = "feed"
    clock.compute(c.ik_s)
    if p.slide_overlap:
        T = float(move_duration(q_from, q_feeder))
        slide_end = clock._ticks(c.slide_lead_s(T)) + c.slide_full_s()
        done = clock.move(q_from, q_feeder)
        clock.slide_rest(slide_end - done)
    else:
        clock.move(q_from, q_feeder)
        clock.slide_rest(c.slide_full_s())
    clock.slide_rest(c.slide_full_s() if p.retract_clear_m is None else c.slide_from_rest_s(p.retract_clear_m))
    if q_back is None:
        return q_feeder
    clock.move(q_feeder, q_back, c.settle("servo"))
    return q_back


def precise_and_screw(clock: Clock, q_from, q_cam, size, corrections: int, q_corr=None, skip=False, q_feeder=None,
                      reject_s=None, probe=None):
    """From ``q_from`` to the camera over the hole, ``corrections`` precise corrections (with
    ``skip`` the one correction goes straight into the offset move, no verifying photo), the
    offset move (J6 half turn), slide, tightening, slide up. Returns the driver pose.

    The first stop is where the approximate stage measured the hole (``q_corr``, a typical
    approximate error away from the drawn stop ``q_cam``); the correction brings the camera
    onto the hole. ``probe``: the attitude probe's J6 offsets on the way (``screw_part``)."""
    q_now, q = precise_part(clock, q_from, q_cam, corrections, q_corr, skip)
    if q_feeder is not None:         # the paper's order: the feeder trip from the hole and back
        q_now = feed_trip(clock, q_now, q_feeder, q_now)
    q_d = flip_j6(q)
    screw_part(clock, q_now, q_d, size, reject_s=reject_s, probe=probe)
    return q_d


def precise_part(clock: Clock, q_from, q_cam, corrections: int, q_corr=None, skip=False):
    """The precise positioning (see ``precise_and_screw``). Returns (the pose the arm is in,
    the corrected camera stop the offset move starts from)."""
    c = clock.c
    look = c.detect_s(c.precise_pixels or c.image_pixels, c.holes_per_photo_view) + c.register_s
    clock.phase = "precise"
    q_first = np.asarray(q_cam if q_corr is None else q_corr, float)
    q_on = np.asarray(q_cam, float)
    q_now = q_first
    for k in range(1 if skip else corrections + 1):
        clock.compute(c.ik_s)
        clock.move(q_from if k == 0 else q_now, q_first if k == 0 else q_on, c.settle("servo"))
        q_now = q_first if k == 0 else q_on
        clock.photo()
        clock.compute(look)
    if skip:
        clock.compute(c.ik_s)        # the corrected stop, not visited
    return q_now, (q_on if corrections else q_first)


def screw_part(clock: Clock, q_now, q_d, size, leg=False, reject_s=None, probe=None):
    """The move to the driver stop ``q_d`` (the offset move, or with ``leg`` a batch's driver
    leg from the screw before), slide, tightening, slide up until clear. ``reject_s``: a
    tightening judged not ok after that spindle time: reversed out, the slide fully up.
    ``probe`` (the attitude probe, ``cell.steps.attitude``): J6 offsets (deg) from ``q_now``,
    the camera stop, read at rest one by one before the move to ``q_d``. Before the spindle
    starts the arm is still (``cell.steps.base.seated``): where the slide lands after the arm is
    still, the seat check settles it from the slide's stop; where it lands during the move's
    settling, the landing draws that out (``leg_still_s``)."""
    c = clock.c
    p = c.process
    clock.phase = "screw"
    if probe is not None:
        q0 = q = np.asarray(q_now, float)
        for a in probe:
            qa = q0.copy()
            qa[5] += np.radians(a)
            if np.abs(qa - q).max() > 1e-9:
                clock.move(q, qa, c.probe_settle_s)
            clock._book("laser", c.tick_s)
            q = qa
        q_now = q
    if c.offset_shift:                 # the offset correction (shift_q); none with the driver pixel
        clock.compute(c.ik_s)
    if p.slide_overlap:
        T = float(move_duration(q_now, q_d))
        slide_end = clock._ticks(c.leg_slide_at_s(T) if leg else c.slide_lead_s(T)) + c.slide_full_s()
        # a driver leg: the slide lands after the arm is still (then the seat check settles the
        # arm from the slide's stop), or during its settling, which the landing draws out
        # (``leg_still_s``); which one follows from the arm's own stillness time
        arm_still = clock._ticks(T + max(c.settle("offset"), c.still_after(T) if p.offset_still else 0.0))
        late = slide_end > arm_still
        done = clock.move(q_now, q_d, c.settle("offset"), still=p.offset_still,
                          still_extra_s=c.leg_still_s if leg and not late else 0.0)
        clock.slide_rest(slide_end - done)
    else:
        if leg:                        # the slide up first (the paper's order)
            clock.slide_rest(c.slide_full_s() - c.slide_from_rest_s(p.retract_clear_m or 0.0))
        clock.move(q_now, q_d, c.settle("offset"))
        clock.slide_rest(c.slide_full_s())
        late = True
    if late:                           # the arm settles from the slide's stop (the seat check, ``seated``)
        clock._book("settle", clock._ticks(c.seat_still_s))
    clock.wait(p.seat_wait_s)
    clock.tighten(size, reject_s)
    if reject_s is not None:
        clock._book("reverse", clock._ticks(c.reverse_s))
        clock.slide_rest(c.slide_full_s())
    elif p.retract_clear_m is None:
        clock.slide_rest(c.slide_full_s())
    else:
        clock.slide_rest(c.slide_from_rest_s(p.retract_clear_m))


@dataclass
class Prediction:
    phases: dict                     # phase -> kind -> s
    total_s: float
    holes: int
    per_hole_s: float                # mean, photos included (as summary.mean_hole_cycle_s)

    def phase_totals(self):
        return {p: float(sum(k.values())) for p, k in self.phases.items()}

    def to_json(self):
        return {"total_s": self.total_s, "holes": self.holes, "per_hole_s": self.per_hole_s,
                "phases": {p: {k: round(v, 4) for k, v in ks.items()} for p, ks in self.phases.items()},
                "phase_totals_s": {p: round(v, 4) for p, v in self.phase_totals().items()}}


@dataclass
class HoleStops:
    """Every stop of the screwing part, per camera orientation o (+1, -1): ``photo[o][k]``
    camera over photo k; ``first[o][i]`` where the approximate stage sends the camera for hole
    i (a typical approximate error off the drawing); ``cam[o][i]`` camera over hole i;
    ``feeder[o][size]`` the driver over that size's presenter feeder (empty: blow feed)."""
    photo: dict
    first: dict
    cam: dict
    sizes: list
    feeder: dict = field(default_factory=dict)
    xy: object = None                # hole positions (mm, {F}) and ...
    photo_xy: object = None          # ... photo centres: a hole at its photo's centre (``centred``)
    near: dict = None                # near[o][i]: camera stop a typical drawing offset off hole i

    def approx_mm(self, cell: CellTiming, i, k):
        """Hole i's mean approximate error: ``cell.approx_error_per_mm`` times its distance
        from photo k's centre (the nominal kinematics' error of the move between the two
        stops grows with its length); None (the constant ``approx_error_mm``) without it."""
        d = self.photo_distance_mm(i, k)
        return None if not cell.approx_error_per_mm or d is None else cell.approx_error_per_mm * d

    def centred(self, i, k, tol_mm=0.05) -> bool:
        """Hole i at photo k's centre: the camera stands over it when the photo is taken."""
        d = self.photo_distance_mm(i, k)
        return d is not None and d <= tol_mm

    def photo_distance_mm(self, i, k):
        """Hole i's distance from photo k's centre (mm; None without the positions)."""
        if self.xy is None or self.photo_xy is None:
            return None
        return float(np.hypot(*(np.asarray(self.xy[i], float) - np.asarray(self.photo_xy[k], float))))


def hole_stops(solver, xy, sizes, photo_centres, q_seed, correction_mm=0.0, feeders_mm=None, over_mm=0.0) -> HoleStops:
    """Every stop of the screwing part in both orientations, seeded along ``xy``'s order;
    ``first`` is the camera stop moved by a typical first precise correction, ``near`` by a
    typical drawing offset (``over_mm``: where the first precise move goes when the camera
    already stood over the drawn hole for its photo, ``HoleStops.centred``)."""
    cam = {o: np.empty((len(xy), 6)) for o in (1, -1)}
    first = {o: np.empty((len(xy), 6)) for o in (1, -1)}
    near = {o: np.empty((len(xy), 6)) for o in (1, -1)}
    photo = {o: np.empty((len(photo_centres), 6)) for o in (1, -1)}
    feeder = {}
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    for o in (1, -1):
        q = q_seed
        for i, p in enumerate(xy):
            q = camera_stop(solver, p, o, q)
            cam[o][i] = q
            first[o][i] = camera_stop(solver, np.asarray(p, float) + u * correction_mm, o, q) if correction_mm else q
            near[o][i] = camera_stop(solver, np.asarray(p, float) + u * over_mm, o, q) if over_mm else q
        q = q_seed
        for k, c in enumerate(photo_centres):
            q = camera_stop(solver, c, o, q)
            photo[o][k] = q
        if feeders_mm:
            feeder[o] = {s: flip_j6(camera_stop(solver, p, o, q_seed)) for s, p in feeders_mm.items()}
    return HoleStops(photo, first, cam, list(sizes), feeder, np.asarray(xy, float), np.asarray(photo_centres, float).reshape(-1, 2),
                     near)


def batch_size(cell: CellTiming, stops: HoleStops) -> int:
    """Holes per J6 half turn: the process's batch, one with presenter feeding."""
    return 1 if stops.feeder else max(1, int(cell.process.batch_holes))


def batches(order, k):
    """The holes in ``order`` cut into consecutive batches of ``k``."""
    order = list(order)
    return [order[i:i + k] for i in range(0, len(order), k)]


@dataclass(frozen=True)
class LooseBoard:
    """How a loose board's program (``cell.steps.drift``) runs the holes, for the model: a
    sub-area photo at every visit of a photo (the board may have moved since the last one),
    and ``rephoto`` -- the holes re-photographed (camera over the hole, still, photo,
    detection and registration) before they are positioned, because the controller's own
    board model says the tightening before may have moved the board. Both follow from the
    order and the board model, not from the run (``cell.steps.drift.expected_rephotos``)."""
    rephoto: frozenset = frozenset()


def predict_holes(cell: CellTiming, q_start, stops: HoleStops, order, photo_of, phases=None, loose: LooseBoard | None = None):
    """Predicted timeline of the screwing part for holes in ``order`` (indices); each hole's
    sub-area photo (``photo_of[i]``) is taken before its first hole (``loose``: at every visit,
    and the ``loose.rephoto`` holes re-photographed, ``LooseBoard``). Orientation alternates
    after every half turn, as the cell's offset move leaves it: after every screw, or with a
    batch (``Process.batch_holes``) after every batch, whose holes are positioned in order and
    screwed in reverse order. Feeding (presenter) is the trip after the precise positioning
    (paper) or on the way to the hole (fast). The expected number of corrections weights the
    per-hole timelines. Returns (phases, holes)."""
    clock = Clock(cell, phases)
    q, o, n = np.asarray(q_start, float), 1, 0
    taken = set()
    K = batch_size(cell, stops)
    fates = cell.hole_fates
    c = cell
    for batch in batches(order, K):
        kept = []
        for i in batch:
            fresh = photo_of[i] not in taken      # its photo is taken now, just before it
            if loose is None:
                q = _photo_on_first_need(clock, stops, photo_of, taken, i, o, q)
            else:
                if fresh:                          # a new visit: the photo again
                    taken = {photo_of[i]}
                    q = _photo(clock, stops.photo[o][photo_of[i]], q)
            # the camera already over the hole, unmoved since its photo (a photo centred on it,
            # a loose board's re-photo): the first precise photo sees only the residual scatter
            over = fresh and stops.centred(i, photo_of[i])
            if loose is not None and i in loose.rephoto:
                q = _rephoto(clock, q, stops.cam[o][i])
                over = True
            if fates.get(i) == "not_found":     # one re-centred photo over the drawn hole, then failed
                n += 1
                q = _recentre(clock, q, stops.cam[o][i])
                continue
            qf = stops.feeder[o][stops.sizes[i]] if stops.feeder else None
            if qf is not None and cell.process.slide_overlap:
                q = feed_trip(clock, q, qf)
                qf = None
            skip = cell.skips(n + 1)
            n += 1
            q1 = (stops.near[o][i] if stops.near is not None else stops.cam[o][i]) if over else stops.first[o][i]
            a = stops.approx_mm(c, i, photo_of[i])
            if K == 1:
                probe = c.probe_deg.get((o, i)) if c.probe_deg else None
                q = _expected(clock, skip, lambda m: precise_and_screw(clock, q, stops.cam[o][i], stops.sizes[i], m,
                                                                       q1, skip and m > 0, qf, fates.get(i), probe), over, a)
                o = -o
                continue
            q, q_cam = _expected(clock, skip, lambda m: precise_part(clock, q, stops.cam[o][i], m, q1, skip and m > 0), over, a)
            kept.append((i, q_cam))
        if K > 1 and kept:              # one half turn, then the driver legs back along the batch
            i, q_cam = kept[-1]
            if batch[-1] != i:          # the batch's last hole failed: back over the last kept one
                clock.move(q, q_cam, c.settle("photo"))
                q = q_cam
            q_d = flip_j6(q_cam)
            screw_part(clock, q, q_d, stops.sizes[i], reject_s=fates.get(i))
            sign = turn_sign(q_cam, q_d)
            for i, q_cam in reversed(kept[:-1]):
                q_next = turn_j6(q_cam, sign)
                screw_part(clock, q_d, q_next, stops.sizes[i], leg=True, reject_s=fates.get(i))
                q_d = q_next
            q = q_d
            o = -o
    if phases is not None:
        phases.clear()
        phases.update(clock.phases)
    return clock.phases, n


def _recentre(clock, q, q_cam):
    """A hole the sub-area photo does not give: a photo re-centred over it (``approximate``)."""
    return _centred_photo(clock, q, q_cam, "approximate", clock.c.holes_per_subarea_view)


def _photo_on_first_need(clock, stops, photo_of, taken, i, o, q):
    k = photo_of[i]
    if k in taken:
        return q
    taken.add(k)
    return _photo(clock, stops.photo[o][k], q)


def _photo(clock, qp, q):
    """The sub-area photo from stop ``qp`` (the arm in position, not still, in the fast process)."""
    c = clock.c
    clock.phase = "photo"
    clock.compute(c.ik_s)
    clock.move(q, qp, c.settle("photo"), still=c.process.photo_still)
    clock.photo()
    clock.compute(c.detect_s(c.image_pixels, c.holes_per_subarea_view) + c.register_s)
    return qp


def _rephoto(clock, q, q_cam):
    """A loose board's re-photo over a hole before it is positioned: the arm still (it is a
    measurement of the board, not only a search), a photo centred on the hole."""
    return _centred_photo(clock, q, q_cam, "rephoto", clock.c.holes_per_photo_view)


def _centred_photo(clock, q, q_cam, phase: str, holes_in_view):
    """A still photo centred on one hole, booked to ``phase``: IK, the move, the exposure, and
    the detection over the hole frame's holes (``holes_in_view`` when no hole frame is set)."""
    c = clock.c
    clock.phase = phase
    clock.compute(c.ik_s)
    clock.move(q, q_cam, c.settle("photo"))
    clock.photo()
    clock.compute(c.detect_s(c.image_pixels, c.holes_per_hole_frame or holes_in_view) + c.register_s)
    return np.asarray(q_cam, float)


def _expected(clock: Clock, skip, run, over=False, approx_mm=None):
    """``run(m)`` for each number m of precise corrections, its books weighted by P(m)
    (``over``: the camera already over the hole; ``approx_mm`` its approximate error,
    ``CellTiming.corrections``)."""
    probs = clock.c.corrections(over, approx_mm)
    if skip:           # the one correction goes straight into the offset move
        probs = {m: p for m, p in probs.items() if m == 0} | {1: 1.0 - probs.get(0, 0.0)}
    t0, exp0 = clock.t, clock.last_exposure
    base = {p: dict(v) for p, v in clock.phases.items()}
    books, ts, exps, out = [], [], [], None
    for m, pm in probs.items():
        clock.t, clock.last_exposure = t0, exp0
        clock.phases = {p: dict(v) for p, v in base.items()}
        out = run(m)
        books.append((pm, clock.phases))
        ts.append((pm, clock.t))
        exps.append((pm, clock.last_exposure))
    clock.phases = _weighted(books)
    clock.t = sum(pm * t for pm, t in ts)
    clock.last_exposure = max(e for _, e in exps)
    return out


def _weighted(books):
    out = {}
    for pm, ph in books:
        for p, ks in ph.items():
            d = out.setdefault(p, {})
            for k, v in ks.items():
                d[k] = d.get(k, 0.0) + pm * v
    return out


def predict_run(cell: CellTiming, q_start, stops: HoleStops, order, photo_of, loose: LooseBoard | None = None) -> Prediction:
    """The whole run: the cell's fixed phases (framing, calibration, plan) and the holes."""
    phases = {p: dict(k) for p, k in cell.fixed_phases.items()}
    hole_phases, n = predict_holes(cell, q_start, stops, order, photo_of, loose=loose)
    for p, ks in hole_phases.items():
        d = phases.setdefault(p, {})
        for k, v in ks.items():
            d[k] = d.get(k, 0.0) + v
    total = float(sum(sum(k.values()) for k in phases.values()))
    screwing = float(sum(sum(hole_phases[p].values()) for p in hole_phases))
    return Prediction(phases, total, n, screwing / n if n else 0.0)
