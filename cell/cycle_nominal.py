"""The nominal cell: the program's own steps answered from the drawing, with no simulation,
so that the cycle-time prediction of framing, the nine-point and the offset calibration follows
the procedure the controller really runs (``cell.cycle_inputs.fixed_phases``)."""
from __future__ import annotations

import numpy as np

from planning.cycle_time import CellTiming, Clock

from .controller import Compute, Emit, Frame, LaserReading, Move, Phase, Photo, Reverse, Slide, Tighten, Wait


class NominalCell:
    """Answers the program's actions from the drawn cell, with no simulation: the laser sees
    the nominal plate, the camera the nominal coupon marker and the marks the bit pressed."""

    def __init__(self, program, timing: CellTiming, scenario):
        from .station import coupon_layout_F

        self.b = program
        self.clock = Clock(timing)
        self.q = None
        self.X = program.X_WF_prior
        self.frame = 0
        self.marks_W = []
        self.marker_W = self.X @ np.r_[coupon_layout_F(program.panel)["marker"] * 1e-3, 0.0]
        self.range = (scenario.laser.min_range_m, scenario.laser.max_range_m)
        self.f = program.cfg.focal_x_px

    def run(self, steps, q_start):
        self.q = np.asarray(q_start, float)
        result = None
        try:
            action = next(steps)
            while True:
                result = self.do(action)
                action = steps.send(result)
        except StopIteration:
            pass
        return self.clock.phases

    def do(self, a):
        c = self.clock
        if isinstance(a, Phase):
            c.phase = a.name
        elif isinstance(a, Move):
            c.move(self.q, a.q, a.settle_s)
            self.q = np.asarray(a.q, float)
        elif isinstance(a, LaserReading):
            c._book("laser", c.c.tick_s)
            return self.laser()
        elif isinstance(a, Photo):
            c.photo()
            self.frame += 1
            return Frame(self.image(), self.frame)
        elif isinstance(a, Slide):
            if a.extend and c.phase == "offset_calibration":
                self.marks_W.append(self.b.kin.tool_pose_W("driver_axis", self.q)[:3, 3].copy())
            c.slide_rest(c.c.slide_full_s())
        elif isinstance(a, Wait):
            c.wait(a.duration_s)
        elif isinstance(a, Compute):
            c.compute(a.duration_s)
        elif isinstance(a, (Tighten, Reverse, Emit)):
            pass
        return None

    def laser(self):
        T = self.b.kin.tool_pose_W("laser_beam", self.q)
        o, d = T[:3, 3], T[:3, 2]
        R, t = self.X.rotation().matrix(), self.X.translation()
        o_F, d_F = R.T @ (o - t), R.T @ d
        if abs(d_F[2]) < 1e-9:
            return -1.0
        r = -o_F[2] / d_F[2]
        x, y = (o_F + r * d_F)[:2] * 1e3
        p = self.b.panel
        if not (0.0 <= x <= p.width_mm and 0.0 <= y <= p.height_mm):      # past the edge: the fixture below
            r = (-p.thickness_mm * 1e-3 - o_F[2]) / d_F[2]
        return float(r) if self.range[0] <= r <= self.range[1] else -1.0

    def image(self):
        b = self.b
        img = np.full((b.rows, b.cols), 225, np.uint8)
        T = b.kin.tool_pose_W("camera_optical", self.q)
        R, t = T[:3, :3], T[:3, 3]
        for p_W, disc_mm in [(self.marker_W, 6.0)] + [(m, 0.8) for m in self.marks_W]:
            pc = R.T @ (np.asarray(p_W) - t)
            if pc[2] <= 0:
                continue
            col, row = b.centre[1] + self.f * pc[0] / pc[2], b.centre[0] + self.f * pc[1] / pc[2]
            r_px = 0.5 * disc_mm * 1e-3 * self.f / pc[2]
            r0, r1 = int(max(0, row - r_px - 2)), int(min(b.rows, row + r_px + 3))
            c0, c1 = int(max(0, col - r_px - 2)), int(min(b.cols, col + r_px + 3))
            if r0 >= r1 or c0 >= c1:
                continue
            yy, xx = np.mgrid[r0:r1, c0:c1]
            img[r0:r1, c0:c1][np.hypot(yy - row, xx - col) <= r_px] = 10
        return img
