"""Simulation-only truth systems: what the bit really touches, and the marks it leaves.

``BitTruth`` watches the true plant (body poses, slide) and answers what physics needs and the
scorer wants: which true hole the bit axis is over and how far off it is, what screw case that
hole presents to the screwdriver (size, injected fault, or already filled by an earlier screw),
and where the bit has pressed a mark on the calibration coupon. Its outputs are ``sim.`` ports:
a controller never reads them.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem

from models.end_effector import SLIDE_STROKE
from quality.process_model import ScrewCase

MARK_RADIUS_M = 0.4e-3       # a pressed bit leaves a 0.8 mm dark dot on the coupon
PROCESS_FAULTS = ("missing_screw", "already_filled", "worn_thread")
CROSS_THREAD_OFFSET_PITCHES = 1.2   # injected cross-threading: the screw tip lands this far off
PRESS_DEPTH_M = 0.5e-3       # slide within this of full stroke counts as pressing
MARK_REST_M = 0.05e-3        # ... and within this the tip rests at the bottom of the press (the slide's PD holds
                             # it within ~0.01 mm): the mark is where it rests, not where a rising tip passes
FACE_REACH_M = 3e-3          # an extended tip this far above a coupon's face still marks it


@dataclass
class Coupon:
    """The calibration coupon on the fixture: a white square (centre, half size, in world)
    with a printed dark disc marker for the nine-point calibration."""
    centre_W: np.ndarray
    half_size_m: float
    marker_W: np.ndarray
    marker_radius_m: float
    surface_z: float
    far_centre_W: np.ndarray | None = None     # the plain far coupon (offset map), same size and height

    def on_face(self, tip, stroke_m: float = SLIDE_STROKE) -> bool:
        """The bit tip rests on either coupon's face (a press there leaves a mark). ``tip`` is the
        extended tip where the slide would put it with nothing in the way: up to FACE_REACH_M above
        the face it still reaches it (as before), and *below* the face by up to the slide's stroke
        the face stopped the bit on its way down -- it touched, harder. (Before, a tip more than
        3 mm below counted as no contact: population cell 1125, whose frame estimate put the
        coupon 3.5 mm low, pressed twice, left no mark and stopped: docs/sweep.md.)"""
        dz = tip[2] - self.surface_z
        if dz >= FACE_REACH_M or dz <= -stroke_m:
            return False
        centres = [self.centre_W] + ([] if self.far_centre_W is None else [self.far_centre_W])
        return any(np.all(np.abs(tip[:2] - c[:2]) <= self.half_size_m) for c in centres)


@dataclass
class BitState:
    marks: list = field(default_factory=list)        # world xyz of pressed marks
    filled: set = field(default_factory=set)         # holes that hold a tightened screw
    pressing: bool = False

    def __deepcopy__(self, memo):
        return BitState(list(self.marks), set(self.filled), self.pressing)


def landing_point(X_W_axis: RigidTransform, z_face: float) -> np.ndarray:
    """Where the bit's axis (the frame's Z through its origin) meets the horizontal face at
    height z_face (world); the frame's own origin if the axis lies in the face."""
    p = X_W_axis.translation()
    a = X_W_axis.rotation().matrix()[:, 2]
    if abs(a[2]) < 1e-9:
        return np.array([p[0], p[1], z_face])
    return p + a * ((z_face - p[2]) / a[2])


class BitTruth(LeafSystem):
    """Input ``driver_pose``: the true driver-axis frame in world (``cell.station.BodyFramePose``
    on the tool body, so the plant's pose list is read once per plant step, not per query).
    The 100 Hz tick does work only while the bit presses or a screw has just been tightened."""

    def __init__(self, hole_xyz_W: dict, hole_sizes: dict, faults: dict, coupon: Coupon, slide_stroke: float,
                 period_s: float = 0.01, moving_plate: bool = False):
        super().__init__()
        self._ids = list(hole_xyz_W)
        self._xyz = np.array([hole_xyz_W[k] for k in self._ids], float).reshape(-1, 3).copy()
        self._sizes = hole_sizes
        self._faults = faults                             # hole id -> fault name
        self._coupon = coupon
        self._stroke = slide_stroke
        self._pose = self.DeclareAbstractInputPort("driver_pose", AbstractValue.Make(RigidTransform()))
        self._slide = self.DeclareVectorInputPort("slide_position", 1)
        self._status = self.DeclareAbstractInputPort("process_status", AbstractValue.Make(object()))
        self._state = self.DeclareAbstractState(AbstractValue.Make(BitState()))
        geometry = {self.input_port_ticket(self._pose.get_index())}
        if moving_plate:         # an unfixtured board: the holes move with the plate body's pose
            self._plate_pose = self.DeclareAbstractInputPort("plate_pose", AbstractValue.Make(RigidTransform()))
            geometry.add(self.input_port_ticket(self._plate_pose.get_index()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort("lateral_error_mm", 1, self._calc_lateral, set(geometry))
        self.DeclareAbstractOutputPort("screw_case", lambda: AbstractValue.Make(ScrewCase()), self._calc_case,
                                       geometry | {self.all_state_ticket()})
        self.DeclareAbstractOutputPort("marks", lambda: AbstractValue.Make([]), self._calc_marks, {self.all_state_ticket()})
        self.DeclareAbstractOutputPort("bit_hole", lambda: AbstractValue.Make({}), self._calc_bit_hole, set(geometry))

    # -- geometry
    def bit_axis_W(self, context) -> RigidTransform:
        return self._pose.Eval(context)

    def _holes_xyz(self, context) -> np.ndarray:
        """The holes' face points (world, N x 3): fixed here, moving with a loose board."""
        return self._xyz

    def _nearest(self, context):
        """The hole nearest to where the bit lands: where its axis meets the face at that hole
        (a slide driving the bit until it touches), not the extended tip's x, y -- on a tool
        tilted 3 deg standing 4 mm off its commanded height the two are 0.2 mm apart
        (docs/attitude.md, "The landing rule")."""
        X = self.bit_axis_W(context)
        p = X.translation()
        if not len(self._ids):
            return None, np.inf, np.zeros(2)
        key = tuple(p) + tuple(X.rotation().matrix()[:, 2]) + self._holes_key(context)
        memo = getattr(self, "_memo", None)      # lateral error, screw case and bit hole ask for the same pose
        if memo is not None and memo[0] == key:
            return memo[1]
        H = self._holes_xyz(context)
        k = int(np.argmin(np.einsum("ij,ij->i", H[:, :2] - p[:2], H[:, :2] - p[:2])))
        q = landing_point(X, H[k, 2])
        d = H[:, :2] - q[:2]
        k = int(np.argmin(np.einsum("ij,ij->i", d, d)))
        q = landing_point(X, H[k, 2])
        e = H[k, :2] - q[:2]
        out = (self._ids[k], float(np.hypot(*e)), -e)
        self._memo = (key, out)
        return out

    def _holes_key(self, context) -> tuple:
        """What, besides the bit's pose, the nearest hole depends on (a moving board's pose)."""
        return ()

    def _calc_lateral(self, context, out):
        hid, dist, _ = self._nearest(context)
        mm = dist * 1e3 if np.isfinite(dist) else 1e3
        if hid is not None and self._faults.get(hid) == "cross_thread":
            # an injected offset error (a bent bit, a screw hanging off the bit): physics decides
            from models.screw_sizes import SCREW_SIZES

            mm += CROSS_THREAD_OFFSET_PITCHES * SCREW_SIZES[self._sizes[hid]].pitch_mm
        out.SetAtIndex(0, mm)

    def _calc_case(self, context, out):
        hid, _, _ = self._nearest(context)
        st = context.get_abstract_state(self._state).get_value()
        if hid is None:
            out.set_value(ScrewCase())
            return
        fault = self._faults.get(hid)
        if fault not in PROCESS_FAULTS:   # cross_thread is injected as a lateral offset, the rest
            fault = None                  # (occluded, missing hole) never reach the screwdriver
        if hid in st.filled and fault not in ("missing_screw",):
            fault = "already_filled"
        out.set_value(ScrewCase(size=self._sizes[hid], fault=fault, hole_id=hid))

    def _calc_marks(self, context, out):
        out.set_value(list(context.get_abstract_state(self._state).get_value().marks))

    def _calc_bit_hole(self, context, out):
        hid, dist, vec = self._nearest(context)
        out.set_value({"hole_id": hid, "error_mm": dist * 1e3, "error_xy_mm": (vec * 1e3).tolist()})

    # -- events
    def _update(self, context, state):
        st0 = context.get_abstract_state(self._state).get_value()
        slide = self._slide.Eval(context)[0]
        pressing = slide >= self._stroke - PRESS_DEPTH_M
        if not pressing and not st0.pressing:
            status = self._status.Eval(context)
            if not (getattr(status, "finished", False) and getattr(status, "outcome", None) == "ok" and status.hole_id
                    and status.hole_id not in st0.filled):
                return EventStatus.DidNothing()    # nothing pressed, nothing newly filled: no change
        st = copy.deepcopy(st0)
        if pressing:
            # the mark is where the bit rests at the bottom of the press: follow it while it rests there
            X = self.bit_axis_W(context)
            tip = X.translation()
            c = self._coupon
            if c.on_face(tip, self._stroke):
                mark = landing_point(X, c.surface_z)
                if not (st.pressing and st.marks):
                    st.marks.append(mark)
                elif slide >= self._stroke - MARK_REST_M:
                    # the tip at rest on the face: the mark follows it there. Once the slide rises
                    # the tip has left the face -- the retraction's kick (0.01 mm at the bit on the
                    # ideal cell) must not move a mark already made (docs/sweep.md, "The mark")
                    st.marks[-1] = mark
        st.pressing = bool(pressing)
        status = self._status.Eval(context)
        if getattr(status, "finished", False) and getattr(status, "outcome", None) == "ok" and status.hole_id:
            st.filled.add(status.hole_id)
        state.get_mutable_abstract_state(self._state).set_value(st)
