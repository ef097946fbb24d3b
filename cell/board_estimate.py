"""The loose board's motion as the controller estimates it from its own measurements.

``BoardEstimate`` keeps the board's rigid motion in the framed plate frame {F} (rotation and
translation since the start), fitted to each hole's measured position (the servo's converged
camera stop, the holes of every sub-area photo) and to the screws already tight (a tight screw
does not move: the board turns about it). Geometry only: the steps that take the photos are in
``cell.steps.drift``.
"""
from __future__ import annotations

import math

import numpy as np


def _kabsch(P, Q, w=None):
    """(theta, t) of the rigid 2-D map P -> Q (rows), least squares."""
    P, Q = np.asarray(P, float), np.asarray(Q, float)
    w = np.ones(len(P)) if w is None else np.asarray(w, float)
    if len(P) == 1:
        return 0.0, Q[0] - P[0]
    cp, cq = (w[:, None] * P).sum(0) / w.sum(), (w[:, None] * Q).sum(0) / w.sum()
    a, b = P - cp, Q - cq
    s = (w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])).sum()
    c = (w * (a * b).sum(1)).sum()
    th = math.atan2(s, c)
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return th, cq - R @ cp


class BoardEstimate:
    """The board's motion since the start, T: p_now = R(theta) p0 + t (mm, in the framed {F}),
    fitted to holes measured before and after it moved. Every hole keeps its position at the
    start (``x0``: its first measurement mapped back by the estimate of then), so the plate
    frame's own error (framing, arm) cancels: only motion is estimated. A tight screw holds its
    place (the board turns about it), so it pairs its start position with where it was tightened."""

    def __init__(self):
        self.theta, self.t = 0.0, np.zeros(2)
        self.x0 = {}               # hole id -> position at the start (epoch 0 coordinates)
        self.now = {}              # hole id -> measured since the last tightening
        self.pins = {}             # hole id -> measured position when tightened (it stays there)
        self.epoch = 0             # tightenings so far
        self.first = {}            # hole id -> (drawing, measured) before the first tightening
        self.bias = (0.0, np.zeros(2))   # drawing -> start position: the plate frame's own error (rigid)

    def __call__(self, p):
        c, s = math.cos(self.theta), math.sin(self.theta)
        p = np.asarray(p, float)
        return np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]]) + self.t

    def inverse(self, q):
        c, s = math.cos(self.theta), math.sin(self.theta)
        d = np.asarray(q, float) - self.t
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])

    def predict(self, hid, drawing):
        """Where hole ``hid`` is now: its start position moved by the estimate (the drawing
        for a hole not seen yet)."""
        return self(self.x0.get(hid, np.asarray(drawing, float)))

    def observe(self, hid, m, drawing=None):
        """A measurement of hole ``hid`` now (mm, framed {F}). Before the first tightening it
        also measures the plate frame's own error; a hole first seen after the board may have
        moved starts where that error puts its drawing position, so it measures the motion."""
        m = np.asarray(m, float)
        self.now[hid] = m
        if self.epoch == 0 and drawing is not None:
            self.first[hid] = (np.asarray(drawing, float), m)
            pairs = list(self.first.values())
            self.bias = _kabsch([p for p, _ in pairs], [q for _, q in pairs]) if len(pairs) > 1 else (0.0, m - pairs[0][0])
        if hid not in self.x0:
            if self.epoch == 0 or drawing is None:
                self.x0[hid] = self.inverse(m)
                return
            th, t = self.bias
            c, s = math.cos(th), math.sin(th)
            d = np.asarray(drawing, float)
            self.x0[hid] = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]]) + t
        self.refit()

    def refit(self):
        pairs = [(self.x0[k], q) for k, q in self.pins.items()]
        pairs += [(self.x0[k], q) for k, q in self.now.items() if k in self.x0 and k not in self.pins]
        if len(pairs) >= 2:
            self.theta, self.t = _kabsch([p for p, _ in pairs], [q for _, q in pairs])
        elif pairs:       # one point: the turn stays as estimated, the translation follows it
            p, q = pairs[0]
            self.t = self.t + q - self(p)

    def moved(self):
        """A tightening happened: what was measured before it is stale (tight screws are not)."""
        self.now = {}
        self.epoch += 1

    def reframed(self, X_old, X_new):
        """The plate was framed again, as it lies now: the new {F} holds the motion so far, so
        the start positions become today's positions in it and the estimate starts afresh."""
        M = (X_new.inverse() @ X_old).GetAsMatrix4()
        R_M, t_M = M[:2, :2], M[:2, 3] * 1e3
        conv = lambda q: R_M @ np.asarray(q, float) + t_M          # noqa: E731
        self.x0 = {k: conv(self(v)) for k, v in self.x0.items()}
        self.pins = {k: conv(v) for k, v in self.pins.items()}
        self.now = {}
        self.theta, self.t = 0.0, np.zeros(2)
        pairs = [(d, self.x0[k]) for k, (d, _) in self.first.items() if k in self.x0]
        if len(pairs) > 1:
            self.bias = _kabsch([p for p, _ in pairs], [q for _, q in pairs])
