"""The scorer: simulation-only truth recorded at the moments the controller asks about.

When the controller raises a probe (``controller.probe``: after each precise-positioning photo
and at the start of each tightening), the scorer records the truth at that instant: how far
the true camera axis is from the true hole centre, and which true hole the bit is over and how
far off. It runs half a period after the controller, while the arm is standing still.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem


class Scorer(LeafSystem):
    def __init__(self, X_WF_true: RigidTransform, hole_xyz_W: dict, period_s: float, intrinsics=None, servo_px=None):
        super().__init__()
        self._X_FW = X_WF_true.inverse()
        # the ray through the pixel the servo centres holes on (not the optical axis: the
        # offset calibration is referred to that pixel, whatever the principal point is)
        if intrinsics is not None and servo_px is not None:
            cx, cy = intrinsics.center_x() - 0.5, intrinsics.center_y() - 0.5
            self._ray_C = np.array([(servo_px[1] - cx) / intrinsics.focal_x(), (servo_px[0] - cy) / intrinsics.focal_y(), 1.0])
        else:
            self._ray_C = np.array([0.0, 0.0, 1.0])
        self._holes = {k: np.asarray(v, float) for k, v in hole_xyz_W.items()}
        self._probe = self.DeclareAbstractInputPort("probe", AbstractValue.Make((0, "", {})))
        self._cam = self.DeclareAbstractInputPort("camera_pose", AbstractValue.Make(RigidTransform()))
        self._bit = self.DeclareAbstractInputPort("bit_hole", AbstractValue.Make({}))
        self._seen = self.DeclareAbstractState(AbstractValue.Make([0]))
        self.records = []      # appended in order; the simulation loop reads it
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.5 * period_s, self._update)

    def camera_axis_error(self, context, hole_id):
        """Distance (mm) in the true plate plane from the true servo ray to the hole centre."""
        X = self._X_FW @ self._cam.Eval(context)
        o, d = X.translation(), X.rotation().matrix() @ self._ray_C
        hit = o - (o[2] / d[2]) * d
        h = self._X_FW @ self._holes[hole_id]
        return float(np.hypot(*(hit[:2] - h[:2])) * 1e3), ((hit[:2] - h[:2]) * 1e3).tolist()

    def _update(self, context, state):
        seq, tag, info = self._probe.Eval(context)
        seen = context.get_abstract_state(self._seen).get_value()
        if seq == seen[0]:
            return
        rec = {"seq": seq, "tag": tag, "t": context.get_time(), **info}
        if tag == "precise_photo" and info.get("hole") in self._holes:
            rec["true_mm"], rec["true_xy_mm"] = self.camera_axis_error(context, info["hole"])
        elif tag == "tighten":
            bit = self._bit.Eval(context)
            rec["screwed_hole_id"] = bit.get("hole_id")
            rec["bit_error_mm"] = bit.get("error_mm")
            rec["bit_error_xy_mm"] = bit.get("error_xy_mm")
            hid = info.get("hole")
            if hid in self._holes and bit.get("hole_id") != hid:
                rec["bit_error_mm"] = None   # over another hole: the error to the target is meaningless
        self.records.append(rec)
        state.get_mutable_abstract_state(self._seen).set_value([seq])
