"""What the cycle-time model (``planning.cycle_time``) needs from the cell, and the prediction
of a whole run for a scenario.

``planning`` cannot read a Scenario or the program, so the wiring lives here: the controller's
period, the camera's frame rate and size, the latency model, the slide (stroke, speed, cushion),
the spindle's expected tightening time (from ``quality.process_model.ProcessParams``: the
engaged turns and the joint's rise over the rundown and final speeds), the servo's tolerances,
the arm's repeatability, and the process (``process:``).

Framing, the nine-point and the offset calibration are predicted by running the program's own
steps on the *nominal* cell (``NominalCell``): laser readings from the drawn plate, frames
with the marker and the pressed marks drawn where the nominal camera sees them. The actions
are timed by the model's ``Clock`` with the controller's rules, so a change to a step's
procedure changes its prediction too.
"""
from __future__ import annotations

import inspect

import numpy as np

from planning.cycle_time import CellTiming, Prediction, hole_stops, predict_run, process

from .controller import PERIOD_S, SLIDE_WINDOW_M, Phase


def expected_tighten_s(params=None) -> float:
    """Spindle time from start to the done flag for a good screw: the engaged turns at the
    rundown speed, the switch at ``switch_frac`` of the target, the rest of the joint's rise
    at the final speed (torque linear in the rise from the prevailing torque)."""
    from quality.process_model import ProcessParams

    p = params or ProcessParams()
    rise_switch = p.joint_rise_deg * max(0.0, p.switch_frac - p.prevailing_frac)
    rise_final = p.joint_rise_deg * (1.0 - p.prevailing_frac)
    return (360.0 * p.engaged_turns + rise_switch) / (6.0 * p.rundown_rpm) + (rise_final - rise_switch) / (6.0 * p.final_rpm)


# Time from the end of a move's trajectory until the simulated arm is in position and still
# (IN_POSITION_RAD, STILL_RAD_S), against the trajectory's duration: measured on the station
# (PD joints, repeatability set-point scatter) with ``bench/bench_cycle.py --part settle``,
# moves of 0.0002-0.15 rad on J1, J2, J4 and J6's half turn, at the controller's tick (20 ms) resolution.
ARM_STILL_S = ((0.047, 0.053), (0.056, 0.044), (0.102, 0.118), (0.299, 0.161), (0.376, 0.184), (0.431, 0.169),
               (1.395, 0.145))


def fault_spindle_s(size: str, fault: str, seeds: int = 8, dt: float = 0.002) -> float:
    """Expected spindle time to the done flag of a tightening with an injected fault: the
    process model itself run on its nominal parameters (mean over ``seeds`` seeded runs),
    capped at the Tighten action's timeout."""
    from quality.process_model import ScrewCase, TighteningProcess

    from .controller import Tighten

    cap = Tighten(size).timeout_s
    out = []
    for seed in range(seeds):
        proc = TighteningProcess(ScrewCase(size=size, fault=fault), 0.0, np.random.default_rng(seed))
        t = 0.0
        while not proc.st.finished and t < cap:
            proc.advance(dt, 1.0)
            t += dt
        out.append(t)
    return float(np.mean(out))


def hole_fates(scenario, panel) -> dict:
    """The faults a scenario injects, as the model's hole fates (``CellTiming.hole_fates``): a
    missing or occluded hole is looked for in one re-centred photo and failed; a missing screw,
    cross thread, filled hole or worn thread is tightened for the process model's time, judged
    not ok and reversed out."""
    index = {h.id: i for i, h in enumerate(panel.holes)}
    fates = {}
    for f in getattr(scenario, "faults", ()) or ():
        i = index.get(getattr(f, "hole_id", None))
        if i is None:
            continue
        if f.kind in ("missing_hole", "occluded_hole"):
            fates[i] = "not_found"
        elif f.kind in ("missing_screw", "cross_thread", "already_filled", "worn_thread"):
            fates[i] = fault_spindle_s(panel.holes[i].size, f.kind)
    return fates


# A move that ends "in position" only (the fast process's sub-area photo): the tracking error is
# inside IN_POSITION_RAD 0.04 s after the trajectory ends. Chosen on `default` (process fast,
# seed 1, whole run): its 15 photo moves settled 0.79 s in all, 0.053 s each with the tick
# rounding (0.04 + ~0.01); reported on `unfixtured` (30 photo moves, docs/cycle-time.md).
ARM_IN_POSITION_S = 0.04
# A batch's driver leg whose slide lands after the arm is still (cell.steps.screwing: the seat
# check): the arm settles from the slide's stop in 0.18 s (simulated timeline, `fast` scenario,
# 4 holes, process fast: 0.36 s more settling over the two legs where the slide landed late; the
# bit error on those two holes went from 0.044 / 0.038 mm without the check to 0.022 / 0.024 mm).
SEAT_STILL_S = 0.18
# A driver leg's stillness beyond ARM_STILL_S: the slide is on its way down as the move ends and
# its motion keeps the arm from being still 0.08 s longer (fast, 4 holes, no seat check: 0.24 s
# more settling than the table over its 3 legs). Reported on `default` (docs/cycle-time.md).
LEG_STILL_S = 0.08
# The tightening action lasts the spindle's time plus VERDICT_TICKS controller ticks. The spindle's
# time to the done flag read on a tick is the recorded curve's length (curves/*.csv, 2 ms samples
# up to the tick the controller read the flag on); the action ends one tick after it, when the
# observer's verdict arrives: action - curve = 0.0200 s a screw exactly on default (30 screws),
# dense40 (40) and dense_panel (160), ff96d8f seed 1. The curves' mean, 0.741 s over the 160
# screws of dense_panel (0.738 on dense40), is ``expected_tighten_s`` (0.728 s) plus the tick
# rounding of a spread time (half a tick): there is no size dependence (the process model scales
# the joint to the target torque) and the engaged turns' spread (+-25 %, 0.096 s sigma a screw)
# makes 30 screws' mean uncertain by 0.018 s. 3 ticks before: chosen on default's 30 screws
# (0.795 s a tightening, seed 1; they happened to run 2 sigma long), 0.04 s too long a screw on
# the 200 screws of the dense panels (dense_panel +6.2 s).
VERDICT_TICKS = 1
# The approximate stage's error, the length of the first precise correction: mean of the first
# precise photo's measured error over the 30 holes of `fast` (seed 1, process paper, whole run:
# 0.090 mm). Reported on the others (docs/cycle-time.md): default 0.076, unfixtured_fast 0.073,
# dense40 (8 holes) 0.114 mm. (0.35 mm before: every correction move 20-30 ms too long.)
APPROX_ERROR_MM = 0.09
# The same error per mm of the hole's distance from its sub-area photo's centre (the nominal
# kinematics' error of the move from the photo stop to the hole stop is linear in its length; the
# planner now centres photos on holes, so the distance varies from 0 to ~30 mm a hole). Chosen on
# the same `fast` run (all 30 holes 25.0 mm off their photo's centre: 0.090 / 25.0). Reported as
# sum(first error) / sum(distance) on the others: default paper 0.0035, default fast 0.0030,
# unfixtured 0.0032, dense40 (ff96d8f, 40 holes, 0.4-29 mm) 0.0038, dense_panel (ff96d8f, 160
# holes) 0.0023 -- below linear under 20 mm (0.014-0.023 mm at 5-20 mm, 0.065 at 20-30 mm), not
# explained here (docs/cycle-time.md).
APPROX_ERROR_PER_MM = 0.0036
# A sub-area photo taken with the arm in position but not still (process fast,
# ``photo_still`` False) sees the hole off by the arm's tracking error at the exposure: the first
# precise photo over a hole the photo was centred on found 0.052 mm (mean; std/mean 0.24, a
# near-constant length, not a Rayleigh) on default (fast, ff96d8f, seed 1, 30 holes, chosen
# there); reported on default fast row order (branch cycle4, 30 holes): 0.053 mm. With the arm
# still (process paper) the same first photo finds 0.012 mm (fast scenario, 30 holes), the residual scatter.
PHOTO_IN_POSITION_MM = 0.052
# Where the approximate stage finds a hole against its drawn place in the framed {F} (the log's
# ``approx_error_mm``): mean 0.738 mm over the 30 holes of the same `fast` run; default (fast
# process) 0.524, default paper row order 0.693, unfixtured_fast 0.721 mm. The first precise move
# is this long when the camera already stood over the drawn hole (a photo centred on it).
DRAWING_OFFSET_MM = 0.74


def arm_error_scale(scenario) -> float:
    """The arm's kinematic errors against the `default` cell's (RMS of the ratios of its DH
    length, twist, encoder and tool sigmas to the defaults; 0 for a perfect arm). The
    approximate stage's error and a hole's drawing offset come from the arm's absolute
    accuracy between two stops, linear in small kinematic errors, so they scale with it."""
    from .scenario import ArmErrors

    a, d = scenario.arm_errors, ArmErrors()
    keys = ("sigma_length_mm", "sigma_twist_deg", "sigma_encoder_deg", "sigma_tool_mm")
    return float(np.sqrt(np.mean([(getattr(a, k) / getattr(d, k)) ** 2 for k in keys])))


def scale_to_arm(timing: CellTiming, scenario) -> CellTiming:
    """``APPROX_ERROR_MM``, ``APPROX_ERROR_PER_MM`` and ``DRAWING_OFFSET_MM`` (measured on the
    default arm) for this arm."""
    s = arm_error_scale(scenario)
    timing.approx_error_mm, timing.drawing_offset_mm = APPROX_ERROR_MM * s, DRAWING_OFFSET_MM * s
    timing.approx_error_per_mm = APPROX_ERROR_PER_MM * s
    return timing


def cell_timing(config, panel, fixed_phases=None) -> CellTiming:
    from models.end_effector import SLIDE_STROKE

    from .arm_systems import SlideCylinder
    from .steps.base import VERIFY_AUDIT_EVERY, VERIFY_QUANTILE, VERIFY_WARMUP

    lat = config.latency
    accel = inspect.signature(SlideCylinder.__init__).parameters["accel_m_s2"].default
    t_tight = expected_tighten_s()
    return CellTiming(
        tick_s=PERIOD_S, camera_fps=config.camera_fps, image_pixels=config.image_rows * config.image_cols,
        detect_s=lat.detect, register_s=lat.register_s, ik_s=lat.ik_s, slide_stroke_m=SLIDE_STROKE,
        slide_speed_m_s=config.slide_speed_m_s, slide_accel_m_s2=float(accel),
        slide_window_m=SLIDE_WINDOW_M, tighten_s={h.size: t_tight for h in panel.holes},
        servo_settle_s=config.servo_settle_s, servo_tolerance_mm=config.servo_tolerance_mm,
        servo_accept_mm=config.servo_accept_mm, servo_target_iterations=config.servo_target_iterations,
        repeatability_mm=config.repeatability_mm, mm_per_px=config.mm_per_px, still_s=ARM_STILL_S,
        verify_warmup=VERIFY_WARMUP, verify_audit_every=VERIFY_AUDIT_EVERY, verify_quantile=VERIFY_QUANTILE,
        seat_still_s=SEAT_STILL_S, leg_still_s=LEG_STILL_S, verdict_ticks=VERDICT_TICKS, approx_error_mm=APPROX_ERROR_MM,
        drawing_offset_mm=DRAWING_OFFSET_MM, approx_error_per_mm=APPROX_ERROR_PER_MM,
        photo_in_position_mm=PHOTO_IN_POSITION_MM, in_position_s=ARM_IN_POSITION_S, fixed_phases=fixed_phases or {}, process=_cell_process(config),
        offset_shift=offset_shifts(config))


def offset_shifts(config) -> bool:
    """Whether the offset move carries an in-plane correction the program solves an IK for
    (``ProgramBase.offset_for`` non-zero: ``offset: procedure`` or ``map``); with the driver
    pixel (``pixel``, the default) or the drawing's offset (``nominal``) it is the pure J6 half
    turn and no compute is booked in the ``screw`` phase."""
    return getattr(config, "offset", "pixel") in ("procedure", "map")


def _cell_process(config):
    """The process as this cell runs it: one hole per half turn with presenter feeding, on a
    loose board or with the attitude probe (``CellProgram.batch_holes``; the loose board's own order, cell.steps.drift)."""
    from dataclasses import replace

    p = process(config.process)
    board = getattr(config, "board", None)
    loose = board is not None and not board.fixtured
    probe = getattr(config, "attitude", "none") == "probe"    # the laser is read on each hole's own half turn
    return replace(p, batch_holes=1) if (loose or config.feed == "presenter" or probe) else p


from .cycle_nominal import NominalCell  # noqa: E402,F401 (re-exported)


def fixed_phases(scenario, config, panel, X_WF_nominal) -> dict:
    """Predicted timeline of home, framing, nine-point and offset calibration, and the plan."""
    from .program import CellProgram

    prog = CellProgram(config, panel, X_WF_nominal)
    timing = cell_timing(config, panel)
    cell = NominalCell(prog, timing, scenario)
    q0 = prog.home_q()

    def steps():            # the program up to its plan
        gen = prog._run()
        r = None
        while True:
            try:
                a = gen.send(r)
            except StopIteration:
                return
            if isinstance(a, Phase) and a.name == "plan":
                return
            r = yield a

    phases = cell.run(prog.timed(steps()), q0)
    phases.setdefault("plan", {})["compute"] = cell.clock._ticks(config.latency.plan(len(panel.holes)))
    return phases, cell


def predict(scenario, config, panel, plan, X_WF_nominal, n_holes=None, fixed=None, loose_order=None) -> Prediction:
    """The whole run of ``scenario`` with ``plan``: fixed phases, then the holes in plan order
    (the first ``n_holes`` of them, as ``--max-holes`` runs). ``fixed``: the result of
    ``fixed_phases`` if already computed. A loose board runs its own order (``loose_order``,
    ids: the run's ``anchoring`` record; else the one ``cell.steps.drift.screw_order`` makes
    from the plan), its photo at every visit and its re-photos (``loose_board``)."""
    phases, cell = fixed or fixed_phases(scenario, config, panel, X_WF_nominal)
    timing = scale_to_arm(cell_timing(config, panel, phases), scenario)
    timing.hole_fates = hole_fates(scenario, panel)
    view_counts(timing, config, panel, plan.photos)
    order, photo_of, stops = _order_and_stops(config, panel, plan, X_WF_nominal, timing, n_holes)
    loose = None
    if getattr(config, "board", None) is not None and not config.board.fixtured:
        order, loose = loose_board(config, panel, plan, order, timing.hole_fates, loose_order)
    if getattr(config, "attitude", "none") == "probe":
        timing.probe_deg = probe_stops(cell.b, stops, order, timing.hole_fates)
    return predict_run(timing, cell.q, stops, order, photo_of, loose=loose)


def probe_stops(program, stops, order, fates) -> dict:
    """(orientation, hole index) -> the attitude probe's J6 offsets at that hole's drawn camera
    stop (``cell.steps.attitude.expected_angles``: every reading plausible, the field from the
    holes probed before in that orientation), the orientation alternating as ``predict_holes``
    runs it (a hole not found does not turn J6)."""
    from .steps.attitude import expected_angles

    xy = program.panel.xy()
    probed, out, o = {1: [], -1: []}, {}, 1
    for i in order:
        if fates.get(i) == "not_found":
            continue
        p = (float(xy[i][0]), float(xy[i][1]))
        ang = expected_angles(program, stops.cam[o][i], p, probed[o])
        out[(o, i)] = tuple(ang)
        if ang:
            probed[o].append(p)
        o = -o
    return out


def loose_board(config, panel, plan, order, fates, loose_order=None):
    """The loose board's order (indices) and its ``LooseBoard`` (the holes re-photographed):
    what ``cell.steps.drift.loose_board_holes`` does when every tightening goes as planned."""
    from types import SimpleNamespace

    from planning.cycle_time import LooseBoard

    from .steps.drift import expected_rephotos, screw_order

    ids = [h.id for h in panel.holes]
    b = SimpleNamespace(cfg=config, panel=panel)
    todo = [ids[i] for i in order]
    if loose_order is None:
        loose_order, _ = screw_order(b, plan, todo)
    keep = set(todo)
    loose_order = [h for h in loose_order if h in keep]
    index = {h: i for i, h in enumerate(ids)}
    fate_ids = {ids[i]: ("not_found" if f == "not_found" else "rejected") for i, f in fates.items()}
    rephoto = expected_rephotos(b, loose_order, fate_ids)
    return [index[h] for h in loose_order], LooseBoard(rephoto=frozenset(index[h] for h in rephoto))


def view_counts(timing, config, panel, photos):
    """Detections per precise and per sub-area frame (the latency model's per-hole part), and
    the precise frame's pixels: it is read out in the program's window (``centred_roi``)."""
    from types import SimpleNamespace

    from .steps.base import ProgramBase

    P = panel.xy()
    fw, fh = config.fov_mm

    def in_view(c, w=fw, h=fh):
        return int(np.sum((np.abs(P[:, 0] - c[0]) < w / 2) & (np.abs(P[:, 1] - c[1]) < h / 2)))

    cam = SimpleNamespace(rows=config.image_rows, cols=config.image_cols, mm_per_px_nominal=config.mm_per_px)
    roi = ProgramBase.centred_roi(cam, config.precise_roi_mm)
    rows, cols = (config.image_rows, config.image_cols) if roi is None else roi[2:]
    timing.precise_pixels = int(rows * cols)
    pw, ph = cols * config.mm_per_px, rows * config.mm_per_px
    # before the layout is known (the planner's own model): a frame centred on a hole
    full = float(np.mean([in_view(p) for p in P])) if len(P) else 0.0
    timing.holes_per_photo_view = float(np.mean([in_view(p, pw, ph) for p in P])) if len(P) else 0.0
    timing.holes_per_hole_frame = full
    timing.holes_per_subarea_view = (float(np.mean([in_view(p.center_mm) for p in photos])) if photos else full)


def _order_and_stops(config, panel, plan, X_WF_nominal, timing, n_holes=None):
    """The holes the program will screw (plan order, ``holes``/``max_holes``), each hole's
    photo, and every stop of the screwing part (``planning.cycle_time.hole_stops``)."""
    from planning.ik import _solver_for
    from planning.job import hole_photo

    index = {h.id: i for i, h in enumerate(panel.holes)}
    chosen = [h for h in plan.sequence if not config.holes or h in set(config.holes)]
    limit = n_holes or config.max_holes or len(chosen)
    order = [index[h] for h in chosen[:limit]]
    photo_of = {index[h]: k for h, k in hole_photo(plan.photos).items()}
    solver = _solver_for(X_WF_nominal, (panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3))
    feeders = {f.size: tuple(f.position_mm) for f in config.feeders} if config.feed == "presenter" else None
    stops = hole_stops(solver, panel.xy(), [h.size for h in panel.holes], [p.center_mm for p in plan.photos],
                       plan.home_q, timing.approx_error_mm, feeders, timing.drawing_offset_mm)
    return order, photo_of, stops

