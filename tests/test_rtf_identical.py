"""#16 speed-ups that must not change a single number: each optimised function against the
direct computation it replaced, compared bit for bit (np.array_equal, not allclose)."""
import math

import numpy as np
import pytest

from models.arm import UR5E_DH, dh_fixed_part, fixed_parts, fk_flange, perturb_dh
from models.end_effector import WORKING_DISTANCE


def _rz_direct(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _fk_direct(dh, q):
    """models.arm.fk_flange as it was: every fixed part rebuilt, Rz from nested lists."""
    T = np.eye(4)
    for row, qi in zip(dh, q):
        T = T @ _rz_direct(qi + row.theta_offset) @ dh_fixed_part(row)
    return T


@pytest.mark.parametrize("perturbed", [False, True])
def test_cached_fk_is_the_direct_formula_bit_for_bit(perturbed):
    rng = np.random.default_rng(7)
    dh = perturb_dh(UR5E_DH, rng, 1e-4, 1e-3) if perturbed else UR5E_DH
    for _ in range(300):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        assert np.array_equal(fk_flange(dh, q), _fk_direct(dh, q))
    # a list of rows (not cached: it could change) gives the same too
    q = rng.uniform(-3, 3, 6)
    assert np.array_equal(fk_flange(list(dh), q), _fk_direct(dh, q))


def test_fixed_parts_are_shared_and_read_only():
    parts, offsets = fixed_parts(UR5E_DH)
    assert fixed_parts(UR5E_DH)[0] is parts          # computed once per table
    assert offsets == tuple(r.theta_offset for r in UR5E_DH)
    for P, row in zip(parts, UR5E_DH):
        assert np.array_equal(P, dh_fixed_part(row))
        with pytest.raises(ValueError):
            P[0, 0] = 1.0


@pytest.fixture(scope="module")
def solver():
    from planning.ik import StopIk

    return StopIk(plate_size_m=(0.5, 0.2, 0.005))


def _residual_direct(s, frame, q, target):
    """StopIk._pose_residual as it was (goal recomputed, np.r_)."""
    from planning.ik import STOP_ORIENTATION

    T_tool = _fk_direct(s.dh, q) @ s.offsets[frame]
    X_WF = s.X_WF.GetAsMatrix4()
    p_goal = X_WF[:3, :3] @ target + X_WF[:3, 3]
    R_goal = X_WF[:3, :3] @ STOP_ORIENTATION[frame]
    R_err = R_goal @ T_tool[:3, :3].T
    w = 0.5 * np.array([R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0], R_err[1, 0] - R_err[0, 1]])
    return np.r_[p_goal - T_tool[:3, 3], w]


def test_pose_residual_with_the_goal_once_is_the_old_residual(solver):
    rng = np.random.default_rng(3)
    for frame in ("camera_optical", "driver_axis"):
        target = np.array([0.2, 0.1, 0.15])
        goal = solver._goal(frame, target)
        for _ in range(50):
            q = rng.uniform(-3, 3, 6)
            old = _residual_direct(solver, frame, q, target)
            assert np.array_equal(solver._pose_residual(frame, q, target, goal), old)
            assert np.array_equal(solver._pose_residual(frame, q, target), old)


def test_memoised_stop_equals_a_fresh_solve(solver):
    from planning.ik import StopIk

    fresh = StopIk(plate_size_m=(0.5, 0.2, 0.005))      # its own, empty memo
    seed = solver.camera((250.0, 100.0)).q
    for point in ((120.0, 60.0), (300.5, 150.25)):
        a = solver.camera(point, seed)
        b = solver.camera(point, seed)                   # from the memo
        c = fresh._solve_stop("camera_optical", np.array([point[0] * 1e-3, point[1] * 1e-3, WORKING_DISTANCE]), seed.copy(), point)
        for r in (b, c):
            assert np.array_equal(a.q, r.q)
            assert (a.clearance_m, a.position_error_m, a.angle_error_rad, a.used_collision_constraint) == \
                   (r.clearance_m, r.position_error_m, r.angle_error_rad, r.used_collision_constraint)
        b.q[:] = 0.0                                     # a caller's change never reaches the memo
        assert np.array_equal(solver.camera(point, seed).q, a.q)
    # a different seed is a different problem, not a memo hit
    other = solver.camera((120.0, 60.0), seed + 1e-3)
    assert np.array_equal(other.q, fresh._solve_stop("camera_optical", np.array([0.12, 0.06, WORKING_DISTANCE]), seed + 1e-3,
                                                     (120.0, 60.0)).q)


def test_shared_solver_is_one_per_exact_pose():
    from pydrake.math import RigidTransform

    from planning.ik import _solver_for, shared_stop_ik
    from models.robot import default_plate_pose

    X = default_plate_pose(0.5, 0.2, 0.005)
    a = shared_stop_ik(X, (0.5, 0.2, 0.005))
    assert shared_stop_ik(RigidTransform(X.GetAsMatrix4()), (0.5, 0.2, 0.005)) is a
    assert _solver_for(X, (0.5, 0.2, 0.005)) is a
    moved = RigidTransform(X.rotation(), X.translation() + [1e-13, 0.0, 0.0])
    assert shared_stop_ik(moved, (0.5, 0.2, 0.005)) is not a          # exact bytes, never rounded


# ---------------------------------------------------------------- 500 Hz tool states: their own copy
def test_tool_states_are_their_own_deep_copy_and_runs_match_fresh_copies(monkeypatch):
    """A _Rec, a _Bank and a _Slot are never changed once they are in a context, so each is its
    own deep copy (Drake copies them twice every 2 ms). The same screw through process and
    observer with the old copies (a new object per copy) gives the identical curve and verdict."""
    import copy

    from cell import screwdriver_process as sp, torque_observer as to
    from quality.templates import default_synthetic_templates

    rec, bank, slot = to._Rec(), to._Bank({"M3": to._Rec()}), sp._Slot()
    assert copy.deepcopy(rec) is rec and copy.deepcopy(bank) is bank and copy.deepcopy(slot) is slot
    templates = default_synthetic_templates(("M3",), seed=1, cache=False)
    from test_quality_leafsystems import _run

    st_new, v_new = _run(templates, None, 0.0)
    monkeypatch.setattr(to._Rec, "__deepcopy__", lambda s, m: to._Rec(s.running, s.angle, s.torque, s.step, s.verdict))
    monkeypatch.setattr(to._Bank, "__deepcopy__", lambda s, m: to._Bank(s))
    monkeypatch.setattr(sp._Slot, "__deepcopy__", lambda s, m: sp._Slot(s.proc, s.hole_id))
    assert copy.deepcopy(rec) is not rec
    st_old, v_old = _run(templates, None, 0.0)
    assert st_new == st_old
    assert (v_new.label, v_new.sequence, v_new.p_value, v_new.reason) == (v_old.label, v_old.sequence, v_old.p_value, v_old.reason)
    assert np.array_equal(v_new.curve.angle_deg, v_old.curve.angle_deg)
    assert np.array_equal(v_new.curve.torque_Nm, v_old.curve.torque_Nm)


def test_fk_from_a_shared_prefix_is_the_full_fk():
    from models.arm import fk_flange_from, fk_prefixes

    rng = np.random.default_rng(11)
    dh = perturb_dh(UR5E_DH, rng, 1e-4, 1e-3)
    for _ in range(100):
        q = rng.uniform(-3, 3, 6)
        pre = fk_prefixes(dh, q)
        assert np.array_equal(pre[-1], _fk_direct(dh, q)) and np.array_equal(pre[0], np.eye(4))
        for k in range(6):
            qk = q.copy()
            qk[k] += 1e-7                  # a finite-difference column: joints before k unchanged
            assert np.array_equal(fk_flange_from(dh, qk, k, pre[k]), _fk_direct(dh, qk))


def _polish_direct(s, frame, q, target, iters=6):
    """StopIk._newton_polish as it was: a full direct FK per residual."""
    q = np.array(q, float)
    h = 1e-7
    for _ in range(iters):
        r = _residual_direct(s, frame, q, target)
        if np.linalg.norm(r[:3]) < 1e-10 and np.linalg.norm(r[3:]) < 1e-10:
            break
        J = np.empty((6, 6))
        for k in range(6):
            dq = np.zeros(6)
            dq[k] = h
            J[:, k] = -(_residual_direct(s, frame, q + dq, target) - r) / h
        step = np.linalg.lstsq(J, r, rcond=1e-8)[0]
        if np.linalg.norm(step) > 0.05:
            break
        q = q + step
    return q


def test_newton_polish_is_the_old_polish_bit_for_bit(solver):
    rng = np.random.default_rng(5)
    for frame, z in (("camera_optical", WORKING_DISTANCE), ("driver_axis", 0.0)):
        for _ in range(4):
            p = (rng.uniform(50, 450), rng.uniform(20, 180))
            target = np.array([p[0] * 1e-3, p[1] * 1e-3, z])
            q = solver.solve(frame, p, z).q + rng.normal(0.0, 2e-3, 6)   # near the stop, as the solver leaves it
            polished = solver._newton_polish(frame, q, target)
            assert np.array_equal(polished, _polish_direct(solver, frame, q, target))
            assert np.linalg.norm(_residual_direct(solver, frame, polished, target)) < 1e-9   # it did converge


def test_slide_output_cached_on_its_state_follows_every_update():
    """SlideCylinder's desired_state depends on its state only (cached between updates): read
    through a simulation it is the state after every 2 ms update, checked against the
    cylinder's law iterated by hand."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from cell.arm_systems import SlideCylinder

    stroke, vmax, amax, dt = 0.02, 0.1, 1.5, 0.002
    b = DiagramBuilder()
    slide = b.AddSystem(SlideCylinder(stroke, vmax))
    src = b.AddSystem(ConstantVectorSource([1.0]))
    b.Connect(src.get_output_port(), slide.get_input_port())
    sim = Simulator(b.Build())
    ctx = slide.GetMyContextFromRoot(sim.get_mutable_context())
    p = v = 0.0
    for k in range(400):                         # updates at 0, dt, 2 dt, ...
        sim.AdvanceTo(k * dt + 1e-4)
        if not (p == stroke and v == 0.0):        # the law, as SlideCylinder._update states it
            d = stroke - p
            v_stop = np.sign(d) * min(vmax, np.sqrt(2 * amax * abs(d)))
            v_new = v + np.clip(v_stop - v, -amax * dt, amax * dt)
            p_new = p + 0.5 * (v + v_new) * dt
            if abs(stroke - p_new) < 1e-7 and abs(v_new) < amax * dt:
                p_new, v_new = stroke, 0.0
            p, v = p_new, v_new
        assert np.array_equal(slide.get_output_port().Eval(ctx), [p, v])
    assert abs(p - stroke) < 1e-5 and abs(v) < 1e-3     # it arrived at the end stop
