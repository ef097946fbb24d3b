"""``ScrewdriverProcess``: the screw-locking device while it tightens, as a Drake LeafSystem.

Wraps ``quality.process_model.TighteningProcess`` (VDI 2230 torque model, two-step controller,
encoder sampling, sensor noise) in a periodic unrestricted update. A new ``hole_id`` on the
``screw_case`` input starts a new screw. ``lateral_error_mm`` is simulation-only truth (bit axis
to true hole centre) and decides cross-threading against ``cross_thread_limit_mm(size)``.

It ticks at 500 Hz only while it has something to do: the spindle turns (or reverses), or a
finished cycle's done flag is up (it clears when the bit leaves that hole, as before). With the
spindle off and no cycle to clear it does nothing and reads nothing; a spindle start always
finds its screw case afresh.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from quality.process_model import ProcessParams, ScrewCase, TighteningProcess


@dataclass(frozen=True)
class ProcessStatus:
    phase: str               # idle, rundown, final, done, reversing
    finished: bool
    outcome: str | None      # true outcome class (simulation truth, for scoring only)
    hole_id: str
    angle_deg: float
    torque_Nm: float


class _Slot:
    """Holds the live process. Drake copies abstract state twice per update; the slot's copy
    shares the one live process (a deep copy of its growing sample lists every 2 ms dominated
    the simulation's run time), so there is one tightening timeline per context."""

    def __init__(self, proc=None, hole_id=None):
        self.proc = proc
        self.hole_id = hole_id

    def __deepcopy__(self, memo):
        # the copy shared the live process already; a slot is never changed once it is in a
        # context (``_update`` fills a new one), so it is its own copy: no new object per copy
        return self


class ScrewdriverProcess(LeafSystem):
    def __init__(self, params: ProcessParams | None = None, seed: int = 0, period_s: float = 0.002):
        super().__init__()
        self._params = params or ProcessParams()
        self._seed = int(seed)
        self._period = float(period_s)
        self.DeclareVectorInputPort("spindle_command", 1)
        self.DeclareVectorInputPort("lateral_error_mm", 1)
        self.DeclareAbstractInputPort("screw_case", AbstractValue.Make(ScrewCase()))
        self._slot = self.DeclareAbstractState(AbstractValue.Make(_Slot()))
        self._out = self.DeclareDiscreteState(3)  # torque, angle, controller step
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)
        self.DeclareVectorOutputPort("torque_Nm", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._out).GetAtIndex(0)),
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("angle_deg", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._out).GetAtIndex(1)),
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("controller_step", 1,
                                     lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._out).GetAtIndex(2)),
                                     {self.xd_ticket()})
        self.DeclareAbstractOutputPort("status", lambda: AbstractValue.Make(ProcessStatus("idle", False, None, "", 0.0, 0.0)),
                                       self._status, {self.all_state_ticket()})

    def _rng(self, hole_id: str) -> np.random.Generator:
        h = int.from_bytes(hole_id.encode("utf-8")[:32].ljust(8, b"\0")[:8], "little") ^ len(hole_id)
        return np.random.default_rng([self._seed, h & 0xFFFFFFFF, (h >> 32) & 0xFFFFFFFF])

    def _update(self, context, state):
        cmd = float(self.get_input_port(0).Eval(context)[0])
        old = context.get_abstract_state(0).get_value()
        if cmd == 0.0 and old.proc is not None and not old.proc.st.finished:
            # spindle off and no finished cycle to clear: nothing turns, nothing is read (the
            # torque output holds its last reading instead of the idle transducer noise)
            return EventStatus.DidNothing()
        case = self.get_input_port(2).Eval(context)
        lat = float(self.get_input_port(1).Eval(context)[0])
        slot = _Slot(old.proc, old.hole_id)
        if slot.proc is None or case.hole_id != slot.hole_id:
            slot.proc = TighteningProcess(case, lat, self._rng(case.hole_id), self._params)
            slot.hole_id = case.hole_id
        elif slot.proc.st.phase == "idle" and cmd > 0:
            # the plant's misalignment at the moment the thread starts decides cross-threading
            slot.proc = TighteningProcess(case, lat, self._rng(case.hole_id), self._params)
        torque, angle = slot.proc.advance(self._period, cmd)
        state.get_mutable_abstract_state(0).set_value(slot)
        step = float(slot.proc.st.samples_s[-1]) if slot.proc.st.samples_s else 0.0
        state.get_mutable_discrete_state().get_mutable_vector(0).SetFromVector([torque, angle, step])

    def _status(self, context, out):
        slot = context.get_abstract_state(0).get_value()
        xd = context.get_discrete_state(self._out).get_value()
        if slot.proc is None:
            out.set_value(ProcessStatus("idle", False, None, "", float(xd[1]), float(xd[0])))
            return
        st = slot.proc.st
        out.set_value(ProcessStatus(st.phase, bool(st.finished), st.outcome, str(slot.hole_id), float(xd[1]), float(xd[0])))
