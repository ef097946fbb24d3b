"""``screwcell simulate``: the whole panel in one Drake simulation, with its records.

Outputs in the run folder:

* ``log.jsonl`` -- one line per finished hole, written, flushed and fsynced the moment the
  hole is done (the traceability record of a VDI/VDE 2862 category-A joint);
* ``curves/<hole>.csv`` -- each hole's angle-torque curve;
* ``report.json`` -- the summary, calibration figures and ``holes: [...]``;
* ``plots/`` -- curves against templates, Frechet distances per class, positioning error
  per iteration, and the plan map with each hole's result;
* ``playback.html`` -- a self-contained Meshcat recording (opens offline);
* ``run.json`` -- what was run; ``resolved_scenario.yaml`` -- the fully resolved scenario
  (``yaml_dump_typed``) and ``panel.yaml`` -- a self-contained copy of the panel, so that
  ``--resume DIR`` works from any directory and replays the same world even if the scenario
  or panel file has changed since.

This module is the run loop: a Drake ``Simulator`` (with the scenario's ``SimulatorConfig``
applied) and a monitor that logs each scored hole the moment the scorer publishes it on
``sim.scored_events``. Resume never redoes a finished hole: the log is the truth of what was
done. A last log line cut short by a kill is detected and dropped with a warning.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from models.errors import InputError

from .printing import Progress, print_summary  # noqa: F401 (stable import path)
from .records import LOG, RunLog, atomic_write, json_default, read_log, write_curve_csv  # noqa: F401
from .report import build_report, hole_record

_json_default = json_default
SCENARIO_FILE, PANEL_FILE = "resolved_scenario.yaml", "panel.yaml"   # not scenario.yaml: a sweep writes its spec there


# ---------------------------------------------------------------------------- run folder
def panel_yaml(panel) -> str:
    """A self-contained panel file (holes inline, countersinks explicit)."""
    import yaml

    data = {"panel": {"name": panel.name, "width_mm": panel.width_mm, "height_mm": panel.height_mm,
                      "thickness_mm": panel.thickness_mm,
                      "holes": [{"id": h.id, "x_mm": h.x_mm, "y_mm": h.y_mm, "size": h.size, "countersink_mm": h.countersink_mm}
                                for h in panel.holes]}}
    return yaml.safe_dump(data, sort_keys=False)


def _write_run_folder(out: Path, scenario, spec, panel, max_holes):
    from pydrake.common.yaml import yaml_dump_typed

    from .scenario import Scenario, scenario_label

    atomic_write(out / PANEL_FILE, panel_yaml(panel))
    scenario.panel = PANEL_FILE           # next to the scenario file in the run folder
    try:
        text = yaml_dump_typed(scenario, schema=Scenario)
    finally:
        scenario.panel = str((out / PANEL_FILE).resolve())
    atomic_write(out / SCENARIO_FILE, "# the fully resolved scenario of this run (screwcell simulate)\n" + text)
    atomic_write(out / "run.json", json.dumps({"scenario": scenario_label(spec), "scenario_file": SCENARIO_FILE, "panel_file": PANEL_FILE,
                                              "max_holes": max_holes, "started": time.strftime("%Y-%m-%dT%H:%M:%S")}, indent=2))


def _load_run_folder(out: Path):
    """(scenario, spec, max_holes) of a run folder; older folders name only the scenario spec."""
    from pydrake.common.yaml import yaml_load_typed

    from .scenario import Scenario, load_scenario

    run_json = out / "run.json"
    if not run_json.exists():
        raise InputError(str(out), "run.json", "not a screwcell run folder (nothing to resume)")
    meta = json.loads(run_json.read_text())
    sfile = out / meta.get("scenario_file", SCENARIO_FILE)
    if not sfile.is_file():      # a run folder from before the resolved scenario was kept
        return load_scenario(meta["scenario"]), meta["scenario"], meta.get("max_holes")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(sfile), defaults=Scenario())
    except Exception as e:
        raise InputError(str(sfile), None, f"unreadable run scenario: {str(e).splitlines()[0]}") from None
    scenario.panel = str((out / meta.get("panel_file", PANEL_FILE)).resolve())
    return scenario, meta["scenario"], meta.get("max_holes")


# ---------------------------------------------------------------------------- the run
def run_simulation(scenario_spec: str, out_dir, resume: bool = False, progress: bool = True,
                   playback: bool = True, plots: bool = True, max_holes: int | None = None, stream=sys.stderr,
                   meshcat: bool = False, meshcat_port: int | None = None) -> dict:
    """Simulate ``scenario_spec`` into ``out_dir``. ``meshcat`` shows the run live (the address
    is printed on ``stream``); ``playback`` writes the recording at the end either way."""
    from models.panel import load_panel

    from .scenario import load_scenario, panel_path, scenario_label
    from .station import sample_truth

    out = Path(out_dir)
    if resume:
        scenario, scenario_spec, max_holes = _load_run_folder(out)
    else:
        scenario = load_scenario(scenario_spec)
    scenario.latency.validate(scenario_label(scenario_spec))
    panel = load_panel(panel_path(scenario))
    sample_truth(scenario, panel)   # bad panels and faults fail here, before any work
    if max_holes:
        scenario.max_holes = int(max_holes)
    out.mkdir(parents=True, exist_ok=True)
    prior = read_log(out / LOG, warn=lambda m: print(m, file=stream)) if resume else []
    if not resume:
        for stale in (out / LOG, out / "report.json"):
            if stale.exists():
                stale.unlink()
        _write_run_folder(out, scenario, scenario_spec, panel, max_holes)
    done_ids = {r["hole_id"] for r in prior if r.get("type") == "hole"}
    saved_cal = _load_calibration(out) if resume else None
    return _run(scenario, scenario_spec, out, prior, done_ids, saved_cal, progress, playback, plots, stream,
                meshcat, meshcat_port)


def _load_calibration(out: Path):
    p = out / "calibration.json"
    if not p.exists():
        return None
    from perception.calibration import nine_point_affine

    data = json.loads(p.read_text())
    return nine_point_affine(np.array(data["pixels"]), np.array(data["points"]))


def _save_calibration(out, event):
    """The nine-point data (pixels and camera positions in {F}), so a resumed run refits the
    same affine instead of calibrating again."""
    data = event.get("nine_point") or {}
    if not data.get("pixels"):
        return
    atomic_write(out / "calibration.json", json.dumps({"pixels": data["pixels"], "points": data["points"],
                                                       "matrix": event["affine"]["matrix"]}, indent=2))


class _Monitor:
    """Called by the Simulator after every step: logs each newly scored event, keeps the
    progress line, and ends the simulation when the program is done."""

    def __init__(self, cell, ctx, out, log, records, prog, saved_cal, live):
        from pydrake.systems.framework import EventStatus

        self._EventStatus = EventStatus
        self.cell, self.out, self.log, self.records, self.prog = cell, out, log, records, prog
        self.saved_cal, self.live = saved_cal, live
        self.scored = cell.diagram.GetOutputPort("sim.scored_events")
        self.events, self.seen, self.finished = [], 0, False
        self.last_hole_t, self.last_hole_wall = None, time.perf_counter()
        self.next_progress_t = 0.0
        self.n_done = len(records)

    def __call__(self, context):
        evs = self.scored.Eval(context)
        t = context.get_time()
        for e in evs[self.seen:]:
            self.events.append(e)
            kind = e.get("type")
            if kind == "calibration" and self.saved_cal is None:
                _save_calibration(self.out, e)
            elif kind == "plan":
                self.last_hole_t = e.get("t_emit")
                if self.prog:   # the plan's prediction for the holes this run will do
                    n_plan = max(1, len(e.get("sequence", [])))
                    pred = e.get("cycle_time_s")
                    self.prog.screwing(pred * e.get("holes_todo", n_plan) / n_plan if pred else None, t)
            elif kind == "hole":
                rec = hole_record(e, self.out, self.last_hole_t, self.last_hole_wall)
                self.last_hole_t, self.last_hole_wall = e.get("t_emit"), time.perf_counter()
                self.log.append(rec)
                self.records.append(rec)
                self.n_done += 1
                if self.cell.visualizer is not None:
                    from .playback import show_screw

                    show_screw(self.cell.meshcat, self.cell.visualizer, rec, e.get("t_emit", t), live=self.live, truth=self.cell.truth)
                if self.prog:
                    self.prog.update(done=self.n_done, sim_t=t)
            elif kind == "done":
                self.finished = True
        self.seen = len(evs)
        if self.prog and t >= self.next_progress_t:
            self.prog.update(sim_t=t)
            self.next_progress_t = t + 0.5
        if self.finished:
            return self._EventStatus.ReachedTermination(None, "program done")
        return self._EventStatus.DidNothing()


def _run(scenario, spec, out, prior, done_ids, saved_cal, show_progress, playback, plots, stream, live=False, port=None):

    from .diagram import MakeCellDiagram, start_simulator

    meshcat = None
    if playback or live:
        from .playback import loopback_url, open_meshcat

        meshcat = open_meshcat(port if live else None)
        if live:
            print(f"meshcat: {loopback_url(meshcat)}", file=stream, flush=True)
    t_build = time.perf_counter()
    cell = MakeCellDiagram(scenario, meshcat=meshcat, skip_holes=done_ids, saved_calibration=saved_cal,
                           log=lambda m: print(f"screwcell: {m}", file=stream))
    truth = cell.truth
    panel = truth.panel
    n_total = min(len(panel.holes), scenario.max_holes or len(panel.holes))
    build_s = time.perf_counter() - t_build
    sim = start_simulator(cell, scenario.simulator_config)
    ctx = sim.get_mutable_context()
    cell.meshcat = meshcat
    if meshcat is not None:
        from .playback import add_screw_objects, find_visualizer

        cell.visualizer = find_visualizer(cell.station)
        if cell.visualizer is not None:
            cell.visualizer.StartRecording(set_transforms_while_recording=live)
        add_screw_objects(meshcat, truth)
    sim.Initialize()
    log = RunLog(out / LOG)
    prog = Progress(n_total, stream) if show_progress else None
    records = [r for r in prior if r.get("type") == "hole"]
    if prog:
        prog.update(done=len(records), phase="framing")
    monitor = _Monitor(cell, ctx, out, log, records, prog, saved_cal, live)
    sim.set_monitor(monitor)
    t_wall0 = time.perf_counter()
    error = None
    sim_limit = 240.0 + 60.0 * n_total
    try:
        sim.AdvanceTo(sim_limit)
        if not monitor.finished:
            mode = cell.diagram.GetOutputPort("controller.mode").Eval(ctx)
            error = f"simulation time limit {sim_limit:.0f} s reached in mode {mode!r}"
    except RuntimeError as e:   # the program gave up (e.g. no laser return): report it, keep the log
        error = str(e).splitlines()[-1] if str(e) else type(e).__name__
    finally:
        sim.clear_monitor()
        log.close()
        if prog:
            prog.close()
    wall = time.perf_counter() - t_wall0
    sim_t = ctx.get_time()
    report = build_report(scenario, spec, truth, monitor.events, records, sim_t, wall, build_s, error)
    atomic_write(out / "report.json", json.dumps(report, indent=2, default=json_default))
    if plots:
        from .plots import write_plots

        write_plots(out, truth.panel, report, records)
    if playback and cell.visualizer is not None:
        from .playback import publish

        publish(meshcat, cell.visualizer, truth, out / "playback.html")
    print_summary(report, stream=sys.stdout)
    return report
