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

from dataclasses import replace

from .controller import Emit, Move, Phase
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
        yield from self.timed(self._run())

    def timed(self, steps):
        """The steps as the process runs them: ``paper`` as they are; ``fast`` ends every move
        when the encoders say the arm is in position and still (no fixed settling wait)."""
        proc = self.cfg.proc
        result = None
        try:
            action = next(steps)
            while True:
                if isinstance(action, Move) and proc.name != "paper":
                    if action.settle_s > 0:
                        action = replace(action, settle_s=0.0, in_position_rad=proc.in_position_rad)
                    if action.label == "photo" and not proc.photo_still:
                        action = replace(action, still=False)
                result = yield action
                action = steps.send(result)
        except StopIteration as e:
            return e.value

    def _run(self):
        q_home = self.home_q()
        yield Phase("home")
        yield Move(q_home, label="home")
        yield Phase("framing")
        yield from three_point_framing(self, q_home)
        yield Emit({"type": "framing", **self.k.framing})
        yield Phase("nine_point")
        yield from nine_point_calibration(self, self.saved)
        yield Phase("offset_calibration")
        yield from offset_calibration(self)
        if self.cfg.attitude == "probe":
            from .steps.attitude import driver_stop
            from .steps.attitude_reference import coupon_reference

            yield from coupon_reference(self)
            self.attitude_stop = driver_stop      # the offset move reads the laser on its half turn
        yield Phase("plan")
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
        board = getattr(self.cfg, "board", None)
        if board is not None and not board.fixtured:    # a loose board: its order, drift checks (cell.steps.drift)
            from .steps.drift import loose_board_holes
            from .steps.positioning import SubareaView

            yield from loose_board_holes(self, plan, self.todo(plan), {"work_hole": self.work_hole,
                                                                       "framing": three_point_framing,
                                                                       "view": SubareaView})
            yield Emit({"type": "done", "compute_s": self.compute_s})
            return
        # holes in plan order, each photo taken before its first hole (for a plan grouped by
        # photos, as the paper's and the layout's, that is photo by photo)
        from planning.job import hole_photo

        photo_of = hole_photo(plan.photos)
        views = {}
        if self.batch_holes() > 1:
            yield from self._batched_holes(plan, photo_of, views)
            yield Emit({"type": "done", "compute_s": self.compute_s})
            return
        for hid in self.todo(plan):
            view, carry = yield from self._view(plan, views, photo_of[hid])
            rec = yield from self.work_hole(view, hid, carry)
            yield Emit(rec)
        yield Emit({"type": "done", "compute_s": self.compute_s})

    def todo(self, plan):
        chosen = [h for h in plan.sequence if not self.cfg.holes or h in set(self.cfg.holes)]
        limit = self.cfg.max_holes or len(chosen)
        return [h for h in chosen[:limit] if h not in self.skip]

    def make_plan(self):
        from planning.job import plan_job
        from planning.sequence import Feeder

        from .cycle_inputs import cell_timing, view_counts

        feeder = None
        if self.cfg.feed == "presenter":
            feeder = Feeder("presenter", {f.size: tuple(f.position_mm) for f in self.cfg.feeders})
        cycle = cell_timing(self.cfg, self.panel)
        view_counts(cycle, self.cfg, self.panel, [])
        self.k.plan = plan_job(self.panel, X_WF=self.k.X_WF, fov_mm=self.cfg.fov_mm, margin_mm=self.cfg.fov_margin_mm, feeder=feeder,
                             sequence=self.cfg.sequence, photos_on_holes=self.cfg.proc.photos_on_holes, cycle=cycle)
        yield from self.compute("plan", self.lat.plan(len(self.panel.holes)))
        return self.k.plan

    def _view(self, plan, views, pi):
        """Sub-area photo ``pi``, taken on its first need; returns (view, the notes its taking
        left, which go with the first hole recorded from it, else none)."""
        if pi in views:
            return views[pi], []
        yield Phase("photo")
        views[pi] = yield from subarea_photo(self, pi, plan.photos[pi].center_mm)
        return views[pi], views[pi].notes

    def _record(self, view, hid, carry=()):
        hole = self.panel.hole(hid)
        self.holes_started += 1
        self.notes = list(carry)
        return hole, {"notes": self.notes, "type": "hole", "id": hid, "size": hole.size, "photo": view.index,
                      "iterations": [], "precise_iterations": 0, "result": "failed", "reason": "", "verdict": None,
                      "distances": {}, "final_measured_mm": None}

    def work_hole(self, view, hid, carry=()):
        hole, rec = self._record(view, hid, carry)
        c0 = self.compute_s
        yield from self._hole_steps(view, hole, rec)
        rec["compute_s"] = self.compute_s - c0
        return rec

    def batch_holes(self) -> int:
        """Holes positioned per J6 half turn (``Process.batch_holes``; one with presenter feeding,
        whose pick puts the driver between holes, and on a loose board)."""
        from .cycle_inputs import _cell_process

        return max(1, int(_cell_process(self.cfg).batch_holes))

    def _batched_holes(self, plan, photo_of, views):
        """Holes in plan order, in batches: each hole of a batch positioned (its sub-area photo on
        first need, approximate and precise positioning) and its verified camera stop kept; then
        one half turn onto the last of them and the driver back along the batch (``screw`` with
        ``leg_sign``). A hole not found fails at once; the batch's others go on."""
        from planning.cycle_time import turn_sign

        todo = self.todo(plan)
        K = self.batch_holes()
        for b0 in range(0, len(todo), K):
            kept = []
            for hid in todo[b0:b0 + K]:
                view, carry = yield from self._view(plan, views, photo_of[hid])
                hole, rec = self._record(view, hid, carry)
                c0 = self.compute_s
                yield Phase("approximate")
                target = yield from approximate(self, view, hole, rec)
                q = None
                if target is not None:
                    yield Phase("precise")
                    q = yield from precise(self, hole, target, rec)
                rec["compute_s"] = self.compute_s - c0
                last_ok = q is not None
                if q is None:
                    yield Emit(rec)
                    continue
                self.q = self.last_camera_q = q
                kept.append((hole, q, rec, self.notes))
            if kept and not last_ok:
                # the batch's last hole failed: back over the last kept one first, so that the
                # half turn (and the slide timed on it) starts where it is planned from
                self.q = kept[-1][1]
                yield Move(self.q, label="precise")
            sign = None
            for hole, q, rec, notes in reversed(kept):
                self.notes = notes
                c0 = self.compute_s
                yield Phase("screw")
                q_cam = q
                yield from screw(self, hole, q, rec, leg_sign=sign)
                if sign is None:
                    sign = turn_sign(q_cam, self.q)
                rec["compute_s"] += self.compute_s - c0
                yield Emit(rec)

    def _hole_steps(self, view, hole, rec):
        yield Phase("approximate")
        target = yield from approximate(self, view, hole, rec)
        if target is None:
            return
        on_the_way = self.cfg.feed == "presenter" and self.cfg.proc.slide_overlap
        if on_the_way:          # fast: the screw picked on the way to the hole
            yield Phase("feed")
            if not (yield from feed(self, hole, None, rec)):
                return
        yield Phase("precise")
        q = yield from precise(self, hole, target, rec)
        if q is None:
            return
        self.last_camera_q = q       # the converged camera stop: where the hole was found (cell.steps.drift)
        yield Phase("feed")
        if on_the_way or (yield from feed(self, hole, q, rec)):
            yield Phase("screw")
            yield from screw(self, hole, q, rec)
