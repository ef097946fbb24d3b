"""The laser attitude probe and the driver pixel's attitude gain (issue 15, docs/attitude.md).

- On a cell built without errors (the nominal DH table and tool, no camera mount error, zero
  noise) the probe's plane through three spots is the true plate's, so its attitude equals the
  true one (both components of the depth gradient and the depth) to 1e-9 at two stops, and the
  change between them likewise: nothing but the nominal kinematics of the J6 turn and the
  reading is used, so any error in the spot's placement would show.
- On the same cell the pinhole model of the nominal geometry (the half-turned tip, fitted to the
  driver pixel) gives the K the six presses identify (within 2 %: the presses are finite,
  0.5 deg and 2 mm); on a real cell (seed 36, 7.9 mm, its recorded frame) they differ by > 10 %
  (26 %: the true tip after the half turn is not where the nominal model puts it).
- The probe's cost: one J6 half turn under the ruckig limits, by hand.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from servo_attitude import coupon_stop, gain_K, nominal_tip, probe_attitude, probe_cost, ray_gain, tip_ray, true_attitude
from servo_truth import TrueCell
from test_servo_driver_pixel import X_WF_SEED36


def _error_free_cell(seed=36):
    c = TrueCell(seed, RigidTransform())
    c.truth = dataclasses.replace(c.truth, dh_true=c.truth.dh_nominal)
    c.X_TC, c.X_TL, c.X_TD = (c.kin.offsets[k].copy() for k in ("camera_optical", "laser_beam", "driver_axis"))
    # the estimate tilted 1 deg off the true plate and shifted: the camera stands tilted over it
    X = c.truth.X_WF_true.GetAsMatrix4() @ RigidTransform(RollPitchYaw(np.radians([1.0, -0.6, 0.3])),
                                                          [0.002, -0.001, 0.0015]).GetAsMatrix4()
    c.X_WF_est = RigidTransform(X)
    return c


def test_the_probe_recovers_the_true_attitude_on_an_error_free_cell():
    c = _error_free_cell()
    A = []
    for p in ((100.0, 60.0), (400.0, 150.0)):
        q = c.camera_q(p, 1)
        a_t = true_attitude(c, q)
        a_p, _ = probe_attitude(c, q, (0.0, 120.0, 240.0), rng=None)
        assert abs(a_t[0]) > 0.005 or abs(a_t[1]) > 0.005          # the camera does stand tilted
        np.testing.assert_allclose(a_p, a_t, atol=1e-9)
        A.append((a_p, a_t))
    np.testing.assert_allclose(A[1][0] - A[0][0], A[1][1] - A[0][1], atol=1e-9)
    # with the scenario's noise (0.035 mm a reading) the tilt is off by ~0.035 / 55 rad, not 0
    a_n, _ = probe_attitude(c, c.camera_q((100.0, 60.0), 1), (0.0, 120.0, 240.0), rng=np.random.default_rng(0))
    assert 1e-6 < np.abs(a_n - A[0][1]).max() < 0.005


def test_the_nominal_geometry_gives_the_identified_gain_on_an_error_free_cell_not_on_a_real_one():
    c = _error_free_cell()
    q_c, ray_c = coupon_stop(c, 1)
    a_c = true_attitude(c, q_c)
    K = gain_K(c, q_c, ray_c)
    Kn = ray_gain(lambda a: tip_ray(nominal_tip(c), ray_c, a_c, a), a_c)
    assert np.linalg.norm(Kn - K) / np.linalg.norm(K) < 0.02
    # pinhole, by hand: raising the plane by dh moves the tip's foot dh along its normal (-g, 1),
    # so the ray (x / z) changes by -(ray + g) dh / z: d ray / d(h / WD) = -(ray + g) WD / z
    np.testing.assert_allclose(K[:, 2], -(ray_c[:2] + a_c[:2]) / a_c[2], rtol=0.03)

    r = TrueCell(36, RigidTransform(np.array(X_WF_SEED36)))        # 7.9 mm: measured 26 % apart
    q_c, ray_c = coupon_stop(r, 1)
    a_c = true_attitude(r, q_c)
    K = gain_K(r, q_c, ray_c)
    Kn = ray_gain(lambda a: tip_ray(nominal_tip(r), ray_c, a_c, a), a_c)
    assert np.linalg.norm(Kn - K) / np.linalg.norm(K) > 0.1


def test_a_j6_half_turn_costs_the_s_curve_and_the_settling_in_ticks():
    """180 deg under v = pi rad/s, a = 12 rad/s^2, j = 90 rad/s^3 (UR5E_LIMITS, J6): both limits
    reached, T = d / v + v / a + a / j = 1 + 0.2618 + 0.1333 = 1.3951 s; still 0.145 s after a
    1.395 s move (ARM_STILL_S); 1.5401 s -> 78 ticks of 20 ms = 1.56 s. A reading: 2 ticks."""
    t, rows = probe_cost([("move", 180.0)])
    T = math.pi / math.pi + math.pi / 12.0 + 12.0 / 90.0
    assert abs(T - 1.3951) < 1e-4
    assert abs(t - math.ceil((T + 0.145) / 0.02) * 0.02) < 1e-9
    t2, _ = probe_cost([("read", 0.0), ("move", 180.0), ("read", 0.0)])
    assert abs(t2 - t - 0.08) < 1e-9
