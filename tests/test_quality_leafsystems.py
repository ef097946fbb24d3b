"""ScrewdriverProcess + TorqueCurveObserver in a small Drake diagram judge simulated screws."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.common.value import AbstractValue

from cell.screwdriver_process import ScrewdriverProcess
from cell.torque_observer import TorqueCurveObserver
from quality.process_model import ScrewCase, cross_thread_limit_mm
from quality.templates import default_synthetic_templates


@pytest.fixture(scope="module")
def templates():
    return default_synthetic_templates(("M3",), seed=1, cache=False)


def _run(templates, fault, lateral):
    from pydrake.systems.primitives import ConstantValueSource
    b = DiagramBuilder()
    proc = b.AddSystem(ScrewdriverProcess(seed=4))
    obs = b.AddSystem(TorqueCurveObserver(templates, size="M3"))
    cmd = b.AddSystem(ConstantVectorSource([1.0]))
    lat = b.AddSystem(ConstantVectorSource([lateral]))
    case = b.AddSystem(ConstantValueSource(AbstractValue.Make(ScrewCase("M3", fault, "h1"))))
    b.Connect(cmd.get_output_port(), proc.GetInputPort("spindle_command"))
    b.Connect(cmd.get_output_port(), obs.GetInputPort("spindle_command"))
    b.Connect(lat.get_output_port(), proc.GetInputPort("lateral_error_mm"))
    b.Connect(case.get_output_port(), proc.GetInputPort("screw_case"))
    b.Connect(proc.GetOutputPort("torque_Nm"), obs.GetInputPort("torque_Nm"))
    b.Connect(proc.GetOutputPort("angle_deg"), obs.GetInputPort("angle_deg"))
    b.Connect(proc.GetOutputPort("controller_step"), obs.GetInputPort("controller_step"))
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    # spindle command: run until the tool reports finished, then stop (command 0)
    cmd_ctx = cmd.GetMyMutableContextFromRoot(ctx)
    t = 0.0
    while t < 20.0:
        t += 0.05
        sim.AdvanceTo(t)
        st = proc.GetOutputPort("status").Eval(proc.GetMyContextFromRoot(ctx))
        if st.finished:
            break
    cmd.get_mutable_source_value(cmd_ctx).SetFromVector([0.0])
    sim.AdvanceTo(t + 0.01)
    v = obs.GetOutputPort("verdict").Eval(obs.GetMyContextFromRoot(ctx))
    return st, v


@pytest.mark.parametrize("fault,lateral,expect", [(None, 0.0, "ok"), ("missing_screw", 0.0, "free_spin"),
                                                  (None, 0.3, "cross_thread")])
def test_simulated_screw_is_judged_from_its_curve(templates, fault, lateral, expect):
    assert cross_thread_limit_mm("M3") == pytest.approx(0.25)  # half the M3 pitch (0.5 mm)
    st, v = _run(templates, fault, lateral)
    assert st.outcome == expect
    assert v.done and v.sequence == 1
    assert v.label == expect
    assert set(v.distances) == set(templates["M3"].labels)
    assert v.reverse_out == (expect != "ok")
    # the observer passes the whole verdict through: p-value, direction, reason
    assert v.p_value is not None and 0 < v.p_value <= 1 and v.reason and v.direction.startswith("as recorded")
    assert len(v.curve) > 20 and np.all(np.isfinite(v.curve.torque_Nm))
