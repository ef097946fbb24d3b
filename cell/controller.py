"""The cell controller: a discrete LeafSystem that runs the screw program on the real signals.

It reads only what a real cell controller has -- joint encoders, camera frames, laser
readings, the slide position, the nutrunner's done flag and the torque observer's verdicts --
and commands the arm (ruckig trajectories), the slide, the camera and laser triggers and the
spindle. Its knowledge of the arm is the *nominal* model.

The program itself (framing, calibration, servo, screwing; ``cell.program``) is a sequential
robot program written as a Python generator that yields *actions* (move, photo, laser
reading, slide, tighten, ...). Each periodic unrestricted update advances the running action;
when it completes, its result is sent back into the program, which yields the next action.
The mode (the running action, its outputs and the trajectory) lives in abstract state.

Drake copies abstract state on every unrestricted update. ``ControllerState`` copies
shallowly on purpose: the copies share the one running program and its logs, exactly as one
physical controller runs one program; a context clone does not fork a robot.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from models.end_effector import SLIDE_STROKE

PERIOD_S = 0.02              # 50 Hz task level; the trajectory itself is evaluated continuously
IN_POSITION_RAD = 2e-4       # joint tracking window for "in position"
STILL_RAD_S = 2e-4           # and every joint slower than this: settled to a few micrometres
SLIDE_WINDOW_M = 2e-4


# ---------------------------------------------------------------------------- actions
@dataclass
class Move:
    """``settle_s``: a fixed wait after the trajectory ends (the paper's procedure); then, or
    with ``settle_s = 0`` at once, the move is done when the encoders say the arm is in
    position (``in_position_rad``) and still. ``slide_at_s``: extend the slide this long after
    the move starts (the slide's approach overlapping the move's end), None: not at all."""
    q: np.ndarray
    settle_s: float = 0.1
    label: str = ""
    in_position_rad: float = 0.0          # 0: IN_POSITION_RAD
    slide_at_s: float | None = None
    still: bool = True                    # False: in position is enough (no stillness wait)


@dataclass
class Photo:
    label: str = ""
    roi: tuple | None = None          # (row0, col0, rows, cols) to read out; None = the full frame


@dataclass
class LaserReading:
    pass


@dataclass
class Slide:
    """Done when the slide is at its end (``until_m`` None) or once it has passed ``until_m``
    on its way (e.g. the bit clear of the screw head: the next move may start)."""
    extend: bool
    until_m: float | None = None


@dataclass
class Tighten:
    size: str
    timeout_s: float = 6.0


@dataclass
class Reverse:
    duration_s: float = 1.2


@dataclass
class Wait:
    duration_s: float


@dataclass
class Phase:
    """Name the program's phase from here on: the controller adds up the simulated time of
    every action per phase and kind (``timeline``), the breakdown the cycle-time model
    (``planning.cycle_time``) is checked against. Instantaneous."""
    name: str


@dataclass
class Emit:
    """Publish a record on ``controller.events`` (finished holes, calibration results, ...)."""
    record: dict


@dataclass
class Compute:
    """The controller computes (perception, IK, planning): the arm holds still this long. The
    duration comes from the latency model (``cell.latency``), never from the wall clock."""
    what: str
    duration_s: float


@dataclass
class Frame:
    """The result of ``Photo``: the grey image (copied out of Drake's cache) and its trigger
    number, the key under which the simulation's scorer records the truth of that instant."""
    image: np.ndarray
    number: int
    origin: tuple = (0, 0)            # full-frame pixel of image[0, 0] (a ROI read-out)


@dataclass
class ControllerState:
    mode: str = "start"
    program: object = None            # the running generator (shared, see module docstring)
    action: object = None
    action_t0: float = 0.0
    stage: int = 0                    # sub-step of the running action
    result: object = None
    traj: object = None               # PiecewisePolynomial of the current move
    traj_t0: float = 0.0
    traj_t1: float = 0.0
    q_hold: np.ndarray = None
    slide_extend: float = 0.0
    spindle: float = 0.0
    frame: int = 0
    roi: tuple = (0.0, 0.0, 0.0, 0.0)   # the read-out window asked with the frame (rows 0 = full)
    reading: int = 0
    screw_size: str = ""
    verdict_seq: dict = field(default_factory=dict)
    events: list = field(default_factory=list)      # shared, append-only
    phase: str = "start"
    timeline: dict = field(default_factory=dict)    # shared: phase -> kind -> simulated s
    finished: bool = False
    error: str | None = None

    def __deepcopy__(self, memo):
        return copy.copy(self)


class CellController(LeafSystem):
    """``program_factory(controller)`` returns the generator to run (see ``cell.program``)."""

    def __init__(self, program_factory, q_start, image_size, sizes, plan_move, period_s: float = PERIOD_S):
        super().__init__()
        self._factory = program_factory
        self._plan_move = plan_move
        q_start = np.asarray(q_start, float)
        w, h = image_size
        self.image_size = (h, w)          # rows, cols
        self.sizes = list(sizes)
        self._q = self.DeclareVectorInputPort("arm.position_measured", 6)
        self._v = self.DeclareVectorInputPort("arm.velocity_estimated", 6)
        self._img = self.DeclareAbstractInputPort("camera.rgb_image", AbstractValue.Make(ImageRgba8U(w, h)))
        self._laser = self.DeclareVectorInputPort("laser.distance", 1)
        self._frame_no = self.DeclareVectorInputPort("camera.frame_number", 1)   # optional: wait for the frame
        self._roi = self.DeclareVectorInputPort("camera.roi", 4)                  # optional: where the frame sits
        self._slide = self.DeclareVectorInputPort("slide.position", 1)
        self._done = self.DeclareVectorInputPort("driver.done", 1)
        from .torque_observer import ObserverVerdict

        self._verdicts = {s: self.DeclareAbstractInputPort(f"verdict.{s}", AbstractValue.Make(ObserverVerdict())) for s in self.sizes}
        self._state = self.DeclareAbstractState(AbstractValue.Make(ControllerState(q_hold=q_start.copy())))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort("arm.position_commanded", 6, self._calc_q, {self.all_state_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("slide.extend", 1, lambda c, o: o.SetAtIndex(0, self._st(c).slide_extend), {self.all_state_ticket()})
        self.DeclareVectorOutputPort("camera.trigger", 1, lambda c, o: o.SetAtIndex(0, self._st(c).frame), {self.all_state_ticket()})
        self.DeclareVectorOutputPort("camera.roi_commanded", 4, lambda c, o: o.SetFromVector(self._st(c).roi), {self.all_state_ticket()})
        self.DeclareVectorOutputPort("laser.trigger", 1, lambda c, o: o.SetAtIndex(0, self._st(c).reading), {self.all_state_ticket()})
        self.DeclareVectorOutputPort("driver.spindle_command", 1, lambda c, o: o.SetAtIndex(0, self._st(c).spindle), {self.all_state_ticket()})
        self.DeclareAbstractOutputPort("driver.screw_size", lambda: AbstractValue.Make(""), lambda c, o: o.set_value(self._st(c).screw_size),
                                       {self.all_state_ticket()})
        self.DeclareAbstractOutputPort("controller.events", lambda: AbstractValue.Make([]), lambda c, o: o.set_value(self._st(c).events),
                                       {self.all_state_ticket()})
        self.DeclareAbstractOutputPort("controller.mode", lambda: AbstractValue.Make(""),
                                       lambda c, o: o.set_value("done" if self._st(c).finished else self._st(c).mode), {self.all_state_ticket()})

    def _st(self, context) -> ControllerState:
        return context.get_abstract_state(self._state).get_value()

    # ------------------------------------------------------------------ outputs
    def _calc_q(self, context, out):
        s = self._st(context)
        if s.traj is not None and s.traj_t0 <= context.get_time():
            t = min(context.get_time(), s.traj_t1)
            out.SetFromVector(s.traj.value(t).ravel())
        else:
            out.SetFromVector(s.q_hold)

    # ------------------------------------------------------------------ update
    def _update(self, context, state):
        s = state.get_mutable_abstract_state(self._state).get_mutable_value()
        if s.finished:
            return
        t = context.get_time()
        if s.program is None:
            s.program = self._factory(self)
            s.mode = "running"
        for _ in range(64):   # start as many instantaneous actions as are ready this tick
            if s.action is None:
                try:
                    s.action = next(s.program) if s.result is None else s.program.send(s.result)
                except StopIteration:
                    s.events.append({"type": "timeline", "t_emit": t,
                                     "phases": {p: dict(k) for p, k in s.timeline.items()}})
                    s.finished = True
                    s.mode = "done"
                    s.spindle = 0.0
                    return
                s.result = None
                s.action_t0 = t
                s.stage = 0
                self._start(s, context, t)
            done, result = self._poll(s, context, t)
            if not done:
                s.mode = type(s.action).__name__.lower()
                return
            self._account(s, t)
            s.action = None
            s.result = result if result is not None else _NONE

    @staticmethod
    def _account(s, t):
        """Add the finished action's simulated time to the timeline (phase -> kind -> s)."""
        a = s.action
        dt = t - s.action_t0
        if dt <= 0:
            return
        book = s.timeline.setdefault(s.phase, {})
        if isinstance(a, Move):
            run = min(dt, max(0.0, s.traj_t1 - s.action_t0))
            book["move"] = book.get("move", 0.0) + run
            if dt > run:
                book["settle"] = book.get("settle", 0.0) + (dt - run)
            return
        kind = {Photo: "photo", LaserReading: "laser", Slide: "slide", Tighten: "tighten", Reverse: "reverse",
                Wait: "wait", Compute: "compute"}.get(type(a), "other")
        book[kind] = book.get(kind, 0.0) + dt

    def _start(self, s, context, t):
        a = s.action
        if isinstance(a, Phase):
            s.phase = a.name
        elif isinstance(a, Move):
            q0 = s.q_hold
            traj, duration = self._plan_move(q0, a.q, t0=t)
            s.traj, s.traj_t0, s.traj_t1 = traj, t, t + duration
            s.q_hold = np.asarray(a.q, float).copy()
        elif isinstance(a, Photo):
            s.frame += 1
            s.roi = tuple(float(v) for v in a.roi) if a.roi else (0.0, 0.0, 0.0, 0.0)
        elif isinstance(a, LaserReading):
            s.reading += 1
        elif isinstance(a, Slide):
            s.slide_extend = 1.0 if a.extend else 0.0
        elif isinstance(a, Tighten):
            s.screw_size = a.size
            s.verdict_seq[a.size] = self._verdicts[a.size].Eval(context).sequence
            s.spindle = 1.0
        elif isinstance(a, Reverse):
            s.spindle = -1.0
        elif isinstance(a, Emit):
            a.record.setdefault("t_emit", t)
            s.events.append(a.record)

    def _poll(self, s, context, t):
        """(done, result) of the running action."""
        a = s.action
        if isinstance(a, Move):
            if a.slide_at_s is not None and t >= s.action_t0 + a.slide_at_s - 1e-9:
                s.slide_extend = 1.0
            if t < s.traj_t1 + a.settle_s:
                return False, None
            err = np.max(np.abs(self._q.Eval(context) - s.q_hold))
            still = not a.still or np.max(np.abs(self._v.Eval(context))) < STILL_RAD_S
            window = a.in_position_rad or IN_POSITION_RAD
            if (err > window or not still) and t < s.traj_t1 + a.settle_s + 2.0:
                return False, None
            s.traj = None
            return True, {"duration_s": s.traj_t1 - s.action_t0, "tracking_rad": float(err)}
        if isinstance(a, (Photo, LaserReading)):
            if s.stage == 0:   # the trigger went out this tick: read the sensor at the next one
                s.stage = 1
                return False, None
            if isinstance(a, LaserReading):
                return True, float(self._laser.Eval(context)[0])
            if self._frame_no.HasValue(context) and self._frame_no.Eval(context)[0] < s.frame and t < s.action_t0 + 2.0:
                return False, None   # the camera has not exposed this frame yet (camera.fps)
            img = self._img.Eval(context).data
            origin = (0, 0)
            if self._roi.HasValue(context):
                r = self._roi.Eval(context)
                origin = (int(r[0]), int(r[1]))
            return True, Frame(np.array(img[:, :, 0], dtype=np.uint8, copy=True), s.frame, origin)   # copy out of Drake's cache
        if isinstance(a, Slide):
            x = self._slide.Eval(context)[0]
            if a.until_m is not None:
                return (x >= a.until_m) if a.extend else (x <= a.until_m), None
            target = SLIDE_STROKE if a.extend else 0.0
            return abs(x - target) < SLIDE_WINDOW_M, None
        if isinstance(a, Tighten):
            if s.stage == 0:
                if self._done.Eval(context)[0] > 0.5 or t > s.action_t0 + a.timeout_s:
                    s.spindle = 0.0
                    s.stage = 1
                return False, None
            v = self._verdicts[a.size].Eval(context)
            if v.sequence != s.verdict_seq[a.size]:
                return True, v
            if t > s.action_t0 + a.timeout_s + 1.0:
                return True, None
            return False, None
        if isinstance(a, Reverse):
            if t < s.action_t0 + a.duration_s:
                return False, None
            s.spindle = 0.0
            return True, None
        if isinstance(a, Wait):
            return t >= s.action_t0 + a.duration_s, None
        if isinstance(a, Compute):
            return t >= s.action_t0 + a.duration_s - 1e-9, None
        return True, None   # Emit: instantaneous


class _NoneResult:
    """Sent into the program for actions without a result (so ``send`` always has a value)."""

    def __repr__(self):
        return "<no result>"


_NONE = _NoneResult()
