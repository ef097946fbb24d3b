"""Screwing: feeding, the offset move, slide and tightening, and the observer's verdict.

With presenter feeding the tool first fetches a screw of the hole's size. The offset move is a
half turn of J6 (camera and driver opposite about it) plus the offset calibration's in-plane
correction; the slide extends, the nutrunner runs, and the torque observer judges the curve
(angle-torque templates and the discrete Frechet distance). A screw judged not ok is reversed
out and the hole marked.

The waits and overlaps are the process's (``planning.cycle_time.PAPER`` / ``FAST``, the same
definitions the cycle-time model predicts with): ``paper`` settles a fixed time after the
offset move, then extends the slide; ``fast`` starts the slide during the J6 turn (so that only
``slide_lead_m`` of its stroke is left when the turn ends), detects settling from the encoders
and lets the next move start once the bit has cleared the screw head.
"""
from __future__ import annotations

import numpy as np

from models.arm import UR5E_LIMITS
from models.end_effector import SLIDE_STROKE
from planning.cycle_time import PAPER, CellTiming, turn_j6
from planning.moves import move_duration

from ..controller import Move, Reverse, Slide, Tighten, Wait
from .base import ProgramBase, flip_j6, seated

OFFSET_SETTLE_S = PAPER.offset_settle_s      # (kept names: the paper's procedure)
SEAT_WAIT_S = PAPER.seat_wait_s              # the screw sits in the countersink; the arm settles from the slide's stop


def _slide_timing(b: ProgramBase) -> CellTiming:
    return CellTiming(tick_s=0.0, camera_fps=1.0, image_pixels=0, detect_s=None, register_s=0.0, ik_s=0.0,
                      slide_stroke_m=SLIDE_STROKE, slide_speed_m_s=b.cfg.slide_speed_m_s,
                      slide_accel_m_s2=b.cfg.slide_accel_m_s2, slide_window_m=0.0, tighten_s={}, process=b.cfg.proc)


def slide_lead_s(b: ProgramBase, q0, q1, leg=False) -> float | None:
    """When to start the slide during the move q0 -> q1 (fast process), None: after it.
    ``leg``: a batch's driver leg, the slide still on its way up from the screw before
    (``CellTiming.leg_slide_at_s``: it extends again from rest at the top)."""
    if not b.cfg.proc.slide_overlap:
        return None
    t = _slide_timing(b)
    T = float(move_duration(q0, q1))
    return t.leg_slide_at_s(T) if leg else t.slide_lead_s(T)


def feed(b: ProgramBase, hole, q, rec):
    """Presenter feeding: a trip to the feeder for this size. False (with a reason) if none.
    ``q`` None (process fast): the pick on the way to the hole, no move back."""
    if b.cfg.feed != "presenter":
        return True
    f = {f.size: f for f in b.cfg.feeders}.get(hole.size)
    if f is None:
        rec["reason"] = f"no presenter feeder for {hole.size}"
        return False
    p = b.cfg.proc
    q_from = b.q if q is None else q
    qf = yield from b.camera_q(f.position_mm, q_from)
    qf = flip_j6(qf)
    yield Move(qf, label="feeder", slide_at_s=slide_lead_s(b, q_from, qf))
    yield Slide(True)
    yield Slide(False, until_m=None if p.retract_clear_m is None else SLIDE_STROKE - p.retract_clear_m)
    if q is None:
        b.q = qf
        return True
    yield Move(q, settle_s=b.cfg.servo_settle_s if p.servo_settle_s is None else p.servo_settle_s, label="precise")
    return True


def screw(b: ProgramBase, hole, q, rec, leg_sign=None):
    """From the camera centred over the hole (joint angles q): offset move, tighten, judge.
    Fills ``rec`` (verdict, distances, curve, result, reason). The tool stays where the offset
    move left it, with the camera the other way round (``b.orient`` flips).

    ``leg_sign`` (a batch, ``Process.batch_holes``): the half turn has been made (J6 turned
    that way) and the driver stands over the batch's previous hole; q is this hole's verified
    camera stop, measured in the orientation before the turn. The driver goes straight to q
    with J6 half a turn on (joints 1-5 of the verified stop) and the offset correction of that
    orientation; ``b.orient`` stays."""
    p = b.cfg.proc
    measured = b.orient if leg_sign is None else -b.orient
    q_d = flip_j6(q) if leg_sign is None else turn_j6(q, leg_sign)
    q_from = q
    if leg_sign is None and getattr(b, "attitude_stop", None) is not None:   # servo.attitude: probe
        q_d, rec["attitude"], q_from = yield from b.attitude_stop(b, q, hole)      # (steps.attitude.driver_stop)
        b.q = q_from
    if leg_sign is not None and not UR5E_LIMITS.lower[5] <= q_d[5] <= UR5E_LIMITS.upper[5]:
        q_d = flip_j6(q)             # past J6's range that way: the other way round (a slower leg)
    off = b.offset_for(measured, (hole.x_mm, hole.y_mm))
    if np.any(off):
        q_d = yield from b.shift_q(q_d, "driver_axis", -off)
    if leg_sign is not None:
        yield Move(q_d, settle_s=p.offset_settle_s, label="driver leg", in_position_rad=p.in_position_rad,
                   slide_at_s=slide_lead_s(b, b.q, q_d, leg=True), still=p.offset_still)
        b.q = q_d
    else:
        yield Move(q_d, settle_s=p.offset_settle_s, label="offset move", in_position_rad=p.in_position_rad,
                   slide_at_s=slide_lead_s(b, q_from, q_d), still=p.offset_still)
        b.q = q_d
        b.orient = -b.orient
    yield Slide(True)
    # the arm settles from the slide's stop before the thread starts, detected on the encoders
    # (no move, no new scatter): a driver leg's slide lands after the arm is still, a single
    # hole's during or after its offset move (``seated``)
    yield seated(q_d, p.in_position_rad)
    if p.seat_wait_s > 0:
        yield Wait(p.seat_wait_s)
    rec["tighten_after_frame"] = b.last_frame
    b.tightenings += 1
    rec["tighten_seq"] = b.tightenings        # the scorer's key when no photo came between two tightenings (a batch)
    verdict = yield Tighten(hole.size)
    ok = verdict is not None and getattr(verdict, "label", None) == "ok"
    if not ok:
        yield Reverse()
        yield Slide(False)
    else:   # fast: the next move starts once the bit has cleared the screw head
        yield Slide(False, until_m=None if p.retract_clear_m is None else SLIDE_STROKE - p.retract_clear_m)
    rec["verdict"] = None if verdict is None else verdict.label
    rec["distances"] = {} if verdict is None else {k: float(v) for k, v in verdict.distances.items()}
    rec["curve"] = None if verdict is None else verdict.curve
    for key in ("p_value", "direction", "reason", "nearest"):     # why the observer judged so
        rec[f"verdict_{key}"] = None if verdict is None else getattr(verdict, key, None)
    rec["result"] = "ok" if ok else "failed"
    if not ok:
        rec["reason"] = "no verdict from the torque observer" if verdict is None else f"tightening judged {verdict.label}: reversed out"
