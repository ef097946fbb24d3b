"""Small LeafSystems that make the simulated arm and slide behave like the real hardware."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem


class RepeatabilityNoise(LeafSystem):
    """Adds the arm's repeatability scatter to its joint set-point.

    A real arm approaching one commanded pose twice lands a few micrometres apart. The offset
    is redrawn while the command moves and frozen once it is still, so each approach gets
    one fresh, constant offset. ``sigma_rad`` is the per-joint 1-sigma offset.
    """

    def __init__(self, nq: int, sigma_rad: float, seed: int, period_s: float = 0.01):
        super().__init__()
        self._nq = nq
        self._sigma = float(sigma_rad)
        self._seed = int(seed)
        self._cmd = self.DeclareVectorInputPort("position_commanded", nq)
        # state = [offset (nq), last command (nq), draw counter]
        self._state = self.DeclareDiscreteState(2 * nq + 1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort("position_noisy", nq, self._calc)
        # the offset alone depends only on the state (cached between 100 Hz updates): the cell
        # adds it to the command in a C++ Adder instead of calling Python every plant step
        self.DeclareVectorOutputPort("offset", nq, lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).get_value()[:self._nq]),
                                     {self.xd_ticket()})

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        q = self._cmd.Eval(context)
        if x[-1] != 0 and np.array_equal(q, x[self._nq:2 * self._nq]):
            return EventStatus.DidNothing()      # the command holds still: the offset stays
        x = x.copy()
        moved = np.max(np.abs(q - x[self._nq:2 * self._nq])) > 1e-9
        if moved or x[-1] == 0:
            n = int(x[-1]) + 1
            rng = np.random.default_rng([self._seed, n])
            x[:self._nq] = rng.normal(0.0, self._sigma, self._nq)
            x[-1] = n
        x[self._nq:2 * self._nq] = q
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc(self, context, output):
        x = context.get_discrete_state(self._state).get_value()
        output.SetFromVector(self._cmd.Eval(context) + x[:self._nq])


class GravityCompensation(LeafSystem):
    """Feed-forward gravity torques from the true arm model.

    A real arm's joint servos integrate away any static load, so its encoders settle on the
    commanded angles; a PD actuator alone would sag. Using the *true* model here represents
    that integral action -- it is hardware behaviour, not controller knowledge.
    """

    def __init__(self, plant):
        super().__init__()
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        nx = plant.num_multibody_states()
        self._state = self.DeclareVectorInputPort("state", nx)
        self._B_inv = np.linalg.pinv(plant.MakeActuationMatrix())
        self.DeclareVectorOutputPort("actuation", plant.num_actuators(), self._calc)

    def _calc(self, context, output):
        self._plant.SetPositionsAndVelocities(self._ctx, self._state.Eval(context))
        tau_g = self._plant.CalcGravityGeneralizedForces(self._ctx)
        output.SetFromVector(-self._B_inv @ tau_g)


def make_gravity_compensation(plant):
    """``GravityCompensation`` in C++: Drake's ``InverseDynamics`` in gravity-compensation mode
    (tau = -tau_g(q)) mapped to actuation by B^+, in one Diagram with the same ports (input
    ``state``, output ``actuation``). The plant calls it every step; the Python system costs a
    Python call and a Python-side plant context update there, this one none, and gives the
    same numbers (tests/test_rtf_tick.py compares them)."""
    from pydrake.systems.controllers import InverseDynamics
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import MatrixGain

    b = DiagramBuilder()
    inv = b.AddNamedSystem("gravity", InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    gain = b.AddNamedSystem("B_pinv", MatrixGain(np.linalg.pinv(plant.MakeActuationMatrix())))
    b.Connect(inv.get_output_port_generalized_force(), gain.get_input_port())
    b.ExportInput(inv.get_input_port_estimated_state(), "state")
    b.ExportOutput(gain.get_output_port(), "actuation")
    d = b.Build()
    d.true_plant = plant          # InverseDynamics keeps a pointer to it: keep it alive with the diagram
    return d


class SlideCylinder(LeafSystem):
    """The screwdriver's pneumatic slide: a binary extend command; travel at constant speed
    with cushioned ends (a finite acceleration, as the cylinder's end cushions give), so the
    stop does not hammer the arm.

    Output ``desired_state`` [position, velocity] goes to the slide's PD actuator.
    """

    def __init__(self, stroke_m: float, speed_m_s: float, accel_m_s2: float = 1.5, period_s: float = 0.002):
        super().__init__()
        self._stroke = stroke_m
        self._vmax = speed_m_s
        self._amax = accel_m_s2
        self._dt = period_s
        self._extend = self.DeclareVectorInputPort("extend", 1)
        self._x = self.DeclareDiscreteState(2)           # position, velocity
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        # a function of the state alone: cached between the updates that move the slide (the
        # default prerequisites, every source, recomputed it in Python at every plant step)
        self.DeclareVectorOutputPort("desired_state", 2, self._calc, {self.xd_ticket()})

    def _update(self, context, discrete_state):
        p, v = context.get_discrete_state(self._x).get_value()
        target = self._stroke if self._extend.Eval(context)[0] > 0.5 else 0.0
        if p == target and v == 0.0:
            return EventStatus.DidNothing()      # resting on an end stop: nothing moves
        d = target - p
        # the fastest speed from which the cushion still stops on the target
        v_stop = np.sign(d) * min(self._vmax, np.sqrt(2 * self._amax * abs(d)))
        v_new = v + np.clip(v_stop - v, -self._amax * self._dt, self._amax * self._dt)
        p_new = p + 0.5 * (v + v_new) * self._dt
        if abs(target - p_new) < 1e-7 and abs(v_new) < self._amax * self._dt:
            p_new, v_new = target, 0.0
        discrete_state.get_mutable_vector(self._x).SetFromVector([p_new, v_new])

    def _calc(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._x).get_value())
