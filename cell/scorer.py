"""The scorer: simulation-only truth, joined to the controller's records by trigger number.

The scorer watches two signals on the wire between controller and station -- the camera
trigger (``camera.trigger``, the frame number) and the spindle command -- and the truth ports
(``sim.camera_pose``, ``sim.bit_hole``). At each new frame it records where the true servo ray
meets the true plate; when the spindle starts it records which true hole the bit is over and
how far off. It runs half a period after the controller, while the arm stands still.

It also reads ``controller.events``: each finished hole's record names the frame of every
precise photo and the frame before its tightening, and the scorer joins its truth to the
record by those keys (never by position). Its output ``scored_events`` is the controller's
events in order, each hole record with a ``truth`` block; the run loop logs from it.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem


@dataclass
class ScorerState:
    frames: dict = field(default_factory=dict)     # frame number -> true camera pose in true {F} (4x4)
    tightens: dict = field(default_factory=dict)   # frame number before the tightening -> bit truth
    tightens_seq: dict = field(default_factory=dict)   # n-th spindle start -> bit truth (a batch: no photo between)
    trigger: int = 0
    spindle: float = 0.0
    seen: int = 0                                  # controller events processed
    scored: list = field(default_factory=list)     # append-only, shared (see controller.ControllerState)

    def __deepcopy__(self, memo):
        return copy.copy(self)


class Scorer(LeafSystem):
    def __init__(self, X_WF_true: RigidTransform, hole_xyz_W: dict, period_s: float, intrinsics=None, servo_px=None):
        super().__init__()
        self._X_FW = X_WF_true.inverse()
        # the ray through the pixel the servo centres holes on (not the optical axis: the
        # offset calibration is referred to that pixel, whatever the principal point is)
        self._intr = intrinsics
        self._ray_C = self._ray(servo_px)
        self._holes_F = {k: (self._X_FW @ np.asarray(v, float))[:2] * 1e3 for k, v in hole_xyz_W.items()}
        self._cam = self.DeclareAbstractInputPort("camera_pose", AbstractValue.Make(RigidTransform()))
        self._bit = self.DeclareAbstractInputPort("bit_hole", AbstractValue.Make({}))
        self._trigger = self.DeclareVectorInputPort("camera_trigger", 1)
        self._spindle = self.DeclareVectorInputPort("spindle_command", 1)
        self._events = self.DeclareAbstractInputPort("events", AbstractValue.Make([]))
        self._state = self.DeclareAbstractState(AbstractValue.Make(ScorerState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.5 * period_s, self._update)
        self.DeclareAbstractOutputPort("scored_events", lambda: AbstractValue.Make([]),
                                       lambda c, o: o.set_value(c.get_abstract_state(self._state).get_value().scored),
                                       {self.all_state_ticket()})

    def _ray(self, px):
        """The camera-frame ray through pixel (row, col); the optical axis without intrinsics."""
        if self._intr is None or px is None:
            return np.array([0.0, 0.0, 1.0])
        cx, cy = self._intr.center_x() - 0.5, self._intr.center_y() - 0.5
        return np.array([(px[1] - cx) / self._intr.focal_x(), (px[0] - cy) / self._intr.focal_y(), 1.0])

    def _camera_F(self, context):
        """The true camera pose in the true {F} (4x4): where any pixel's ray meets the plate."""
        return (self._X_FW @ self._cam.Eval(context)).GetAsMatrix4()

    @staticmethod
    def _hit_F(X, ray_C):
        """Where a ray of the camera at pose X (true {F}) meets the true plate plane, mm."""
        o, d = X[:3, 3], X[:3, :3] @ ray_C
        return (o - (o[2] / d[2]) * d)[:2] * 1e3

    def _update(self, context, state):
        s = state.get_mutable_abstract_state(self._state).get_mutable_value()
        trig = int(round(self._trigger.Eval(context)[0]))
        if trig != s.trigger:
            s.frames[trig] = self._camera_F(context)
            s.trigger = trig
        spin = float(self._spindle.Eval(context)[0])
        if spin > 0.5 >= s.spindle:
            bit = dict(self._bit.Eval(context))
            s.tightens[trig] = bit | {"t": context.get_time()}
            s.tightens_seq[len(s.tightens_seq) + 1] = s.tightens[trig]
        s.spindle = spin
        events = self._events.Eval(context)
        for e in events[s.seen:]:
            s.scored.append(self._join(e, s) if e.get("type") == "hole" else e)
        s.seen = len(events)

    def _join(self, e, s):
        hid = e["id"]
        h = self._holes_F.get(hid)
        iters = []
        # the pixel the servo put the hole on: the image centre, or the driver pixel (cell.steps.offset)
        ray = self._ray_C if e.get("servo_px") is None else self._ray(e["servo_px"])
        for it in e.get("iterations", []):
            X = s.frames.get(it.get("frame"))
            iters.append(None if X is None or h is None else float(np.hypot(*(self._hit_F(X, ray) - h))))
        if "tighten_seq" in e:
            bit = s.tightens_seq.get(e["tighten_seq"])
        else:
            bit = s.tightens.get(e.get("tighten_after_frame")) if "tighten_after_frame" in e else None
        truth = {"iterations_true_mm": iters, "screwed_hole_id": None, "bit_error_mm": None, "bit_error_xy_mm": None}
        if bit is not None:
            truth["screwed_hole_id"] = bit.get("hole_id")
            if bit.get("hole_id") == hid:   # over another hole, the error to the target is meaningless
                truth["bit_error_mm"] = bit.get("error_mm")
                truth["bit_error_xy_mm"] = bit.get("error_xy_mm")
        return {**e, "truth": truth}
