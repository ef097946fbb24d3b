"""The screw program the cell controller runs: the paper's steps composed per photo and hole.

1. Three-point framing with the laser (``cell.steps.framing``).
2. Nine-point calibration (``cell.steps.nine_point``), or a saved one on resume.
3. Offset calibration (``cell.steps.offset``).
4. The plan (``planning.plan_job``): photos, photo order, screw order.
5. Per photo: the sub-area photo and its registration; per hole approximate and precise
   positioning (``cell.steps.positioning``), then feeding, the offset move, tightening and
   the verdict (``cell.steps.screwing``).

The program yields actions (``cell.controller``) and receives their results. It publishes its
results on ``controller.events``: the framing, the calibration (with the nine-point data a
resumed run refits), the plan, and one record per finished hole. Truth is never read here.
"""
from __future__ import annotations

import numpy as np

from models.panel import Panel

from .controller import Emit, Move
from .steps.base import ControllerConfig, ProgramBase, ProgramError, flip_j6  # noqa: F401 (re-exported)
from .steps.framing import three_point_framing
from .steps.nine_point import nine_point_calibration
from .steps.offset import offset_calibration
from .steps.positioning import approximate, precise, subarea_photo
from .steps.screwing import feed, screw


class CellProgram(ProgramBase):
    def __init__(self, config: ControllerConfig, panel: Panel, X_WF_prior, skip_holes=(), saved_calibration=None, log=None):
        super().__init__(config, panel, X_WF_prior, log)
        self.skip = set(skip_holes)
        self.saved = saved_calibration

    def home_q(self):
        """The start pose: camera over the plate centre by the nominal plate pose."""
        return self.kin.solver(self.X_WF_prior).camera((self.panel.width_mm / 2, self.panel.height_mm / 2)).q

    def run(self, controller=None):
        q_home = self.home_q()
        yield Move(q_home, label="home")
        yield from three_point_framing(self, q_home)
        yield Emit({"type": "framing", **self.k.framing})
        yield from nine_point_calibration(self, self.saved)
        yield from offset_calibration(self)
        k = self.k
        yield Emit({"type": "calibration", "affine": k.affine.to_json(), "offset_mm": k.offset_mm.tolist(),
                    "offset_flipped_mm": k.offset_flipped_mm.tolist(), "offset_check_mm": k.offset_check_mm,
                    "nine_point": {"pixels": k.cal_pixels, "points": k.cal_points},
                    "cal_q_centre": None if k.cal_q_centre is None else np.asarray(k.cal_q_centre).tolist()})
        plan = yield from self.make_plan()
        yield Emit({"type": "plan", "photos": [{"center_mm": list(p.center_mm), "holes": list(p.hole_ids),
                                                 "ambiguity": float(p.ambiguity)} for p in plan.photos],
                    "photo_order": list(map(int, plan.photo_order)), "sequence": list(plan.sequence),
                    "cycle_time_s": plan.cycle_time_s, "baseline_cycle_time_s": plan.baseline_cycle_time_s,
                    "photos_lower_bound": plan.photos_lower_bound, "optimal": plan.optimal,
                    "fov_mm": list(self.cfg.fov_mm), "holes_todo": len(self.todo(plan))})
        order = {h: i for i, h in enumerate(plan.sequence)}
        todo = self.todo(plan)
        board = getattr(self.cfg, "board", None)
        if board is not None and not board.fixtured:    # a loose board: its order, drift checks (cell.steps.drift)
            from .steps.drift import loose_board_holes
            from .steps.positioning import SubareaView

            yield from loose_board_holes(self, plan, todo, {"work_hole": self.work_hole, "framing": three_point_framing,
                                                            "view": SubareaView})
            yield Emit({"type": "done", "compute_s": self.compute_s})
            return
        for pi in plan.photo_order:
            photo = plan.photos[pi]
            members = sorted((h for h in photo.hole_ids if h in todo), key=order.get)
            if not members:
                continue
            view = yield from subarea_photo(self, pi, photo.center_mm)
            carry = view.notes
            for hid in members:
                rec = yield from self.work_hole(view, hid, carry)
                carry = []
                yield Emit(rec)
        yield Emit({"type": "done", "compute_s": self.compute_s})

    def todo(self, plan):
        chosen = [h for h in plan.sequence if not self.cfg.holes or h in set(self.cfg.holes)]
        limit = self.cfg.max_holes or len(chosen)
        return [h for h in chosen[:limit] if h not in self.skip]

    def make_plan(self):
        from planning.job import plan_job
        from planning.sequence import Feeder

        feeder = None
        if self.cfg.feed == "presenter":
            feeder = Feeder("presenter", {f.size: tuple(f.position_mm) for f in self.cfg.feeders})
        self.k.plan = plan_job(self.panel, X_WF=self.k.X_WF, fov_mm=self.cfg.fov_mm, margin_mm=self.cfg.fov_margin_mm, feeder=feeder)
        yield from self.compute("plan", self.lat.plan(len(self.panel.holes)))
        return self.k.plan

    def work_hole(self, view, hid, carry=()):
        hole = self.panel.hole(hid)
        self.notes = list(carry)
        c0 = self.compute_s
        rec = {"notes": self.notes, "type": "hole", "id": hid, "size": hole.size, "photo": view.index, "iterations": [],
               "precise_iterations": 0, "result": "failed", "reason": "", "verdict": None, "distances": {},
               "final_measured_mm": None}
        yield from self._hole_steps(view, hole, rec)
        rec["compute_s"] = self.compute_s - c0
        return rec

    def _hole_steps(self, view, hole, rec):
        target = yield from approximate(self, view, hole, rec)
        if target is None:
            return
        q = yield from precise(self, hole, target, rec)
        if q is None:
            return
        self.last_camera_q = q       # the converged camera stop: where the hole was found (cell.steps.drift)
        if (yield from feed(self, hole, q, rec)):
            yield from screw(self, hole, q, rec)
