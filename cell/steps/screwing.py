"""Screwing: feeding, the offset move, slide and tightening, and the observer's verdict.

With presenter feeding the tool first fetches a screw of the hole's size. The offset move is a
half turn of J6 (camera and driver opposite about it) plus the offset calibration's in-plane
correction; the slide extends, the nutrunner runs, and the torque observer judges the curve
(angle-torque templates and the discrete Frechet distance). A screw judged not ok is reversed
out and the hole marked.
"""
from __future__ import annotations

import numpy as np

from ..controller import Move, Reverse, Slide, Tighten, Wait
from .base import ProgramBase, flip_j6

OFFSET_SETTLE_S = 0.1
SEAT_WAIT_S = 0.1            # the screw sits in the countersink; the arm settles from the slide's stop


def feed(b: ProgramBase, hole, q, rec):
    """Presenter feeding: a trip to the feeder for this size. False (with a reason) if none."""
    if b.cfg.feed != "presenter":
        return True
    f = {f.size: f for f in b.cfg.feeders}.get(hole.size)
    if f is None:
        rec["reason"] = f"no presenter feeder for {hole.size}"
        return False
    qf = yield from b.camera_q(f.position_mm, q)
    yield Move(flip_j6(qf), label="feeder")
    yield Slide(True)
    yield Slide(False)
    yield Move(q, settle_s=b.cfg.servo_settle_s, label="precise")
    return True


def screw(b: ProgramBase, hole, q, rec):
    """From the camera centred over the hole (joint angles q): offset move, tighten, judge.
    Fills ``rec`` (verdict, distances, curve, result, reason). The tool stays where the offset
    move left it, with the camera the other way round (``b.orient`` flips)."""
    q_d = flip_j6(q)
    off = b.offset_for(b.orient, (hole.x_mm, hole.y_mm))
    if np.any(off):
        q_d = yield from b.shift_q(q_d, "driver_axis", -off)
    yield Move(q_d, settle_s=OFFSET_SETTLE_S, label="offset")
    b.q = q_d
    b.orient = -b.orient
    yield Slide(True)
    yield Wait(SEAT_WAIT_S)
    rec["tighten_after_frame"] = b.last_frame
    verdict = yield Tighten(hole.size)
    ok = verdict is not None and getattr(verdict, "label", None) == "ok"
    if not ok:
        yield Reverse()
    yield Slide(False)
    rec["verdict"] = None if verdict is None else verdict.label
    rec["distances"] = {} if verdict is None else {k: float(v) for k, v in verdict.distances.items()}
    rec["curve"] = None if verdict is None else verdict.curve
    for key in ("p_value", "direction", "reason", "nearest"):     # why the observer judged so
        rec[f"verdict_{key}"] = None if verdict is None else getattr(verdict, key, None)
    rec["result"] = "ok" if ok else "failed"
    if not ok:
        rec["reason"] = "no verdict from the torque observer" if verdict is None else f"tightening judged {verdict.label}: reversed out"
