"""``TorqueCurveObserver``: records the angle-torque curve and publishes the verdict.
``SizedTorqueObservers``: the same observer for every screw size of a cell in one system.

Samples (angle, torque) while ``spindle_command`` > 0; when the command drops to 0 after a run,
the recorded curve (copied, never a reference into Drake's cache) is classified against the
templates and ``verdict`` is published with a new sequence number, carrying the conformal
p-value, the direction the run was judged along and the reason. A failed screw is then
reversed out by the caller and its hole marked (``ObserverVerdict.reverse_out``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from quality.curve import Curve
from quality.templates import TemplateSet
from quality.verdict import classify_curve


@dataclass(frozen=True)
class ObserverVerdict:
    label: str | None = None
    distances: dict = field(default_factory=dict)
    curve: Curve | None = None
    done: bool = False
    sequence: int = 0
    p_value: float | None = None      # conformal p-value against the taught good runs
    direction: str = ""               # how the run's direction (signs) was taken
    reason: str = ""                  # why: nearest template, distance, which window failed
    nearest: str = ""

    @property
    def reverse_out(self) -> bool:
        """Not ok (including unknown): back the screw out and mark the hole, as in the paper."""
        return self.done and self.label != "ok"


@dataclass
class _Rec:
    running: bool = False
    angle: tuple = ()
    torque: tuple = ()
    step: tuple = ()
    verdict: ObserverVerdict = ObserverVerdict()

    def __deepcopy__(self, memo):
        # Drake copies abstract state twice on every update (500 Hz). A _Rec is never changed
        # once made (every field is a tuple or a frozen verdict, and ``_advance`` always builds
        # a new one), so the record itself is its own deep copy: no new object, no memo entry
        return self


class TorqueCurveObserver(LeafSystem):
    """templates: a TemplateSet, or {screw size: TemplateSet} with ``size`` picking one."""

    def __init__(self, templates, size: str | None = None, period_s: float = 0.002, guard: bool = True):
        super().__init__()
        if isinstance(templates, dict):
            if size is None:
                size = sorted(templates)[0]
            templates = templates[size]
        if not isinstance(templates, TemplateSet):
            raise TypeError("templates must be a TemplateSet or a dict of them")
        self._ts = templates
        self._guard = guard
        self.DeclareVectorInputPort("torque_Nm", 1)
        self.DeclareVectorInputPort("angle_deg", 1)
        self.DeclareVectorInputPort("spindle_command", 1)
        # optional: the controller's own step (0 rundown, 1 final), a phase boundary as in CS351
        self.DeclareVectorInputPort("controller_step", 1)
        self.DeclareAbstractState(AbstractValue.Make(_Rec()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        self.DeclareAbstractOutputPort("verdict", lambda: AbstractValue.Make(ObserverVerdict()), self._out,
                                       {self.all_state_ticket()})

    def _update(self, context, state):
        rec = context.get_abstract_state(0).get_value()
        cmd = float(self.get_input_port(2).Eval(context)[0])
        if cmd <= 0 and not rec.running:
            return EventStatus.DidNothing()     # spindle off: nothing to record, nothing read
        new = _advance(rec, cmd, context, self.get_input_port(0), self.get_input_port(1), self.get_input_port(3),
                       self._ts, self._guard)
        state.get_mutable_abstract_state(0).set_value(new)
        return EventStatus.Succeeded()

    def _out(self, context, out):
        out.set_value(context.get_abstract_state(0).get_value().verdict)


def _advance(rec: _Rec, cmd: float, context, torque_port, angle_port, step_port, templates, guard) -> _Rec:
    """One 500 Hz tick of a running (or just stopped) observer."""
    tq = float(torque_port.Eval(context)[0])
    an = float(angle_port.Eval(context)[0])
    sv = float(step_port.Eval(context)[0]) if step_port.HasValue(context) else -1.0
    if cmd > 0:
        if rec.running:
            return _Rec(True, rec.angle + (an,), rec.torque + (tq,), rec.step + (sv,), rec.verdict)
        return _Rec(True, (), (), (), rec.verdict)   # this tick still sees the idle output of the tool: start empty
    a, t, s_ = rec.angle + (an,), rec.torque + (tq,), rec.step + (sv,)
    step = None if min(s_) < 0 else np.array(s_, dtype=np.int64)
    curve = Curve(np.array(a), np.array(t), step=step, source="observer")
    v = classify_curve(curve, templates, guard=guard)
    return _Rec(False, (), (), (), ObserverVerdict(v.label, dict(v.distances), curve, True, rec.verdict.sequence + 1,
                                                   v.p_value, v.direction, v.reason, v.nearest))


class _Bank(dict):
    """{size: _Rec}. A bank is filled when it is made (``SizedTorqueObservers._update`` builds a
    new one) and never changed once it is in a context; its records are immutable, so it is
    its own deep copy (Drake copies it twice every 2 ms tick)."""

    def __deepcopy__(self, memo):
        return self


class SizedTorqueObservers(LeafSystem):
    """One ``TorqueCurveObserver`` per screw size in one system, ticking once per period for all
    of them: the spindle command counts for the size on ``screw_size`` only (what
    ``cell.diagram.SpindleGate`` routes to separate observers), and each size has its own curve,
    verdict and sequence number on ``verdict.<size>``. The verdicts are the separate
    observers' exactly; an idle tick (spindle off, nothing recording) reads nothing else."""

    def __init__(self, templates: dict, period_s: float = 0.002, guard: bool = True):
        super().__init__()
        self._sizes = list(templates)
        self._ts = dict(templates)
        self._guard = guard
        self._tq = self.DeclareVectorInputPort("torque_Nm", 1)
        self._an = self.DeclareVectorInputPort("angle_deg", 1)
        self._cmd = self.DeclareVectorInputPort("spindle_command", 1)
        self._stp = self.DeclareVectorInputPort("controller_step", 1)
        self._size = self.DeclareAbstractInputPort("screw_size", AbstractValue.Make(""))
        self._bank = self.DeclareAbstractState(AbstractValue.Make(_Bank({s: _Rec() for s in self._sizes})))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        for s in self._sizes:
            self.DeclareAbstractOutputPort(f"verdict.{s}", lambda: AbstractValue.Make(ObserverVerdict()),
                                           lambda c, o, s=s: o.set_value(c.get_abstract_state(self._bank).get_value()[s].verdict),
                                           {self.all_state_ticket()})

    def _update(self, context, state):
        bank = context.get_abstract_state(self._bank).get_value()
        cmd = float(self._cmd.Eval(context)[0])
        size = self._size.Eval(context) if cmd > 0 else None
        busy = [s for s in self._sizes if bank[s].running or (cmd > 0 and s == size)]
        if not busy:
            return EventStatus.DidNothing()
        new = _Bank(bank)
        for s in busy:
            new[s] = _advance(bank[s], cmd if s == size else 0.0, context, self._tq, self._an, self._stp, self._ts[s], self._guard)
        state.get_mutable_abstract_state(self._bank).set_value(new)
        return EventStatus.Succeeded()
