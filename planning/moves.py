"""Moves between stops: time-optimal, jerk-limited, rest-to-rest joint trajectories (ruckig).

The Community edition of ruckig sends intermediate waypoints to a cloud API, so every move is
planned state to state (rest to rest). ``move_duration`` is the same minimum time in closed
form (vectorised numpy), used as the sequence cost: a rest-to-rest move of one joint over a
distance d under (v, a, j) limits is the classic seven-phase S-curve, and a synchronised
multi-joint move lasts as long as its slowest joint (the others are stretched).
"""
from __future__ import annotations

import numpy as np

from models.arm import UR5E_LIMITS


def _limits(limits):
    L = UR5E_LIMITS if limits is None else limits
    return (np.asarray(L.velocity, float), np.asarray(L.acceleration, float), np.asarray(L.jerk, float))


def scurve_time(d, v, a, j):
    """Minimum rest-to-rest time over distance |d| with velocity, acceleration, jerk limits.

    Cases: (1) v and a reached: T = d/v + v/a + a/j; (2) a reached, v not: peak speed
    vp = a/2 (sqrt(a^2/j^2 + 4 d/a) - a/j), T = 2 (vp/a + a/j); (3) neither: T = 4 (d/2j)^(1/3);
    when v < a^2/j the acceleration limit is never reached: T = d/v + 2 sqrt(v/j) if the speed
    limit is reached, else case (3)."""
    d = np.abs(np.asarray(d, dtype=float))
    v, a, j = (np.broadcast_to(np.asarray(x, float), d.shape) for x in (v, a, j))
    T = np.empty_like(d)
    t_tri = 4.0 * np.cbrt(d / (2.0 * j))                       # jerk-only profile
    reach_a = v * j >= a * a
    # -- acceleration limit reachable
    d_full = v * (v / a + a / j)                                # distance to reach v and stop
    vp = 0.5 * a * (np.sqrt((a / j) ** 2 + 4.0 * d / a) - a / j)
    case1 = reach_a & (d >= d_full)
    case2 = reach_a & ~case1 & (vp >= a * a / j)
    T = np.where(case1, d / np.where(v > 0, v, 1) + v / a + a / j, t_tri)
    T = np.where(case2, 2.0 * (vp / a + a / j), T)
    # -- acceleration limit never reached (v < a^2/j)
    t1 = np.sqrt(v / j)
    d_v = 2.0 * v * t1
    case4 = ~reach_a & (d >= d_v)
    T = np.where(case4, d / np.where(v > 0, v, 1) + 2.0 * t1, T)
    return np.where(d <= 0, 0.0, T)


def move_duration(q0, q1, limits=None):
    """Duration of the synchronised rest-to-rest ruckig move q0 -> q1 (closed form).
    Broadcasts: q0 (..., 6), q1 (..., 6) -> (...)."""
    v, a, j = _limits(limits)
    d = np.asarray(q1, float) - np.asarray(q0, float)
    return scurve_time(d, v, a, j).max(axis=-1)


def duration_matrix(Q_from, Q_to=None, limits=None):
    """(n, m) matrix of move durations between two sets of joint configurations."""
    Q_from = np.asarray(Q_from, float)
    Q_to = Q_from if Q_to is None else np.asarray(Q_to, float)
    return move_duration(Q_from[:, None, :], Q_to[None, :, :], limits)


def ruckig_trajectory(q0, q1, limits=None):
    """The ruckig offline (Trajectory) solution of the rest-to-rest move q0 -> q1."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    q0 = np.asarray(q0, float)
    q1 = np.asarray(q1, float)
    n = q0.size
    v, a, j = _limits(limits)
    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.current_position = q0.tolist()
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = q1.tolist()
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = v[:n].tolist()
    inp.max_acceleration = a[:n].tolist()
    inp.max_jerk = j[:n].tolist()
    traj = Trajectory(n)
    res = otg.calculate(inp, traj)
    if res not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig failed ({res}) for {q0} -> {q1}")
    return traj


def sample_trajectory(traj, dt=0.004):
    """(t, q, qd, qdd) sampled from a ruckig trajectory at step dt (always includes the end)."""
    T = traj.duration
    ts = np.unique(np.r_[np.arange(0.0, T, dt), T])
    q, qd, qdd = [], [], []
    for t in ts:
        p, v, a = traj.at_time(float(t))
        q.append(p)
        qd.append(v)
        qdd.append(a)
    return ts, np.array(q), np.array(qd), np.array(qdd)


def plan_move(q0, q1, limits=None, dt=0.01, t0=0.0):
    """Time-optimal jerk-limited rest-to-rest move as a Drake trajectory.

    Returns (PiecewisePolynomial, duration): a cubic Hermite spline through ruckig's positions
    and velocities every ``dt`` seconds (positions match ruckig to ~1e-7 rad at dt = 0.01),
    starting at time ``t0``, ready for a TrajectorySource."""
    from pydrake.trajectories import PiecewisePolynomial

    q0 = np.asarray(q0, float)
    q1 = np.asarray(q1, float)
    if np.allclose(q0, q1, atol=1e-12):
        pp = PiecewisePolynomial.ZeroOrderHold([t0, t0 + 1e-3], np.column_stack([q0, q1]))
        return pp, 0.0
    traj = ruckig_trajectory(q0, q1, limits)
    ts, q, qd, _ = sample_trajectory(traj, dt)
    pp = PiecewisePolynomial.CubicHermite(ts + t0, q.T, qd.T)
    return pp, float(traj.duration)
