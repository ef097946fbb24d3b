"""Whole-cell simulation speed: the real-time factor (RTF = simulated / wall-clock time; > 1 is
faster than real time) of ``default`` (the paper plate, full 10 MP camera) and ``fast`` (the
quarter-resolution camera the sweeps use), each beside the same run with full-frame rendering
(``servo.roi_half_mm: 0``), both measured in this one bench run; optionally beside the same
run on another checkout (``--old DIR``, e.g. the code before the speed-ups), in a child process.

The machine is shared, so each run is reported by CPU time too (``time.process_time``; a
child's from ``resource.getrusage``): ``RTF cpu`` = simulated / CPU seconds, and the ratios
between runs are what carries over to another machine. A per-phase profile (cProfile, CPU
timer, a fresh child process) of the first scenario says where the CPU goes: rendering, the
image model, perception, the plan, the rest of the controller's program, the report, the
500 Hz tool systems, the arm hardware and the rest (the plant's discrete step and the systems
framework, in C++); with ``--old`` the old checkout's profile is printed beside it.

``--step``: the station's CPU per 2 ms plant step with the arm holding still (no renders, no
controller: the plant, its SceneGraph and the 500 Hz systems), beside ``--old``'s, each in a
child process, alternated three times -- on a loaded machine the steadiest ratio there is.

``--frames``: a ledger of each ROI run's frames (full frames and windows: how many, and the
wall and CPU seconds of their render + image model) and the RTF the run would have if every
frame were free: what rendering alone can give, measured on the run itself.

``--quick``: 2 holes per scenario; the full run does every hole.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import pstats
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import bench_out, checkout_line, load_line, run_child  # noqa: E402  (puts this checkout first)

from cell.simulate import LOG, read_log, run_simulation  # noqa: E402

SCENARIOS = ("default", "fast")
FULL_FRAME = "servo: {roi_half_mm: 0.0}\n"      # the same scenario, every photo read out whole

# functions whose cumulative CPU time is one phase (file suffix, function name). Phases that
# run inside the controller's update (renders, perception, the plan) are taken out of its
# bucket, so no CPU second is counted twice.
PHASES = (
    ("render (RenderEngineVtk)", (("camera.py", "_clean"),)),
    ("image model (gain, noise, decals)", (("camera.py", "_calc"),)),
    ("perception (detect, register, markers)", (("holes.py", "detect_holes"), ("registration.py", "register_constellation"),
                                                ("marker.py", "find_marker_center"), ("marker.py", "find_dot_center"))),
    ("planning (plan_job: layout, IK, order)", (("job.py", "plan_job"),)),
    ("controller (program: its IK stops, moves)", (("controller.py", "_update"),)),
    ("report (cycle-time model replay)", (("report.py", "build_report"),)),
    ("tool systems (process, observers, truth)", (("screwdriver_process.py", "_update"), ("torque_observer.py", "_update"),
                                                  ("truth.py", "_update"))),
    ("arm hardware (repeatability, slide)", (("arm_systems.py", "_calc"), ("arm_systems.py", "_update"))),
)
INSIDE_CONTROLLER = PHASES[0][0], PHASES[1][0], PHASES[2][0], PHASES[3][0]

def scenario_file(out: Path, name: str, full_frame: bool) -> str:
    if not full_frame:
        return name
    p = out / f"{name}_full_frame.yaml"
    p.write_text(f"base: {name}\n{FULL_FRAME}")
    return str(p)


def summarise(report: dict, out: Path, wall: float, cpu: float) -> dict:
    s = report["summary"]
    holes = [r for r in read_log(out / LOG, warn=lambda m: None) if r.get("type") == "hole"]
    errs = [r.get("final_error_mm") for r in holes if r.get("final_error_mm") is not None]
    return {"holes": len(holes), "ok": s["ok"], "sim_s": s["sim_time_s"], "wall_s": wall, "cpu_s": cpu,
            "rtf": s["sim_time_s"] / wall, "rtf_cpu": s["sim_time_s"] / cpu, "max_error_mm": max(errs) if errs else None,
            "wrong": s.get("wrong_hole"), "error": s.get("error")}


@contextlib.contextmanager
def frame_ledger():
    """Every frame the camera model makes in this process, as (full frame?, wall s, CPU s) of
    its render + image model: ``CameraModel._calc`` is wrapped, for the bench only, while the
    block runs (the cycle-time prediction's imagined photos are not frames and are not counted)."""
    from cell.camera import CameraModel

    calc = CameraModel._calc
    frames = []

    def timed(self, context, output):
        w0, c0 = time.perf_counter(), time.process_time()
        calc(self, context, output)
        _, _, rows, cols = self._roi(context)
        frames.append(((rows, cols) == (self._h, self._w), time.perf_counter() - w0, time.process_time() - c0))

    CameraModel._calc = timed
    try:
        yield frames
    finally:
        CameraModel._calc = calc


def ledger_summary(frames, row: dict) -> dict:
    full = [f for f in frames if f[0]]
    win = [f for f in frames if not f[0]]
    frame_wall = sum(f[1] for f in frames)
    return {"full_frames": len(full), "full_wall_s": sum(f[1] for f in full), "full_cpu_s": sum(f[2] for f in full),
            "windows": len(win), "window_wall_s": sum(f[1] for f in win), "window_cpu_s": sum(f[2] for f in win),
            "rtf_frames_free": row["sim_s"] / max(row["wall_s"] - frame_wall, 1e-9)}


def timed_run(spec: str, max_holes: int | None, out: Path, ledger: bool = False) -> dict:
    """One run without playback or plots (what the bench measures is the cell simulation)."""
    sink = io.StringIO()
    with frame_ledger() if ledger else contextlib.nullcontext([]) as frames:
        w0, c0 = time.perf_counter(), time.process_time()
        with contextlib.redirect_stdout(sink):
            report = run_simulation(spec, out, playback=False, plots=False, progress=False, max_holes=max_holes, stream=sink)
        row = summarise(report, out, time.perf_counter() - w0, time.process_time() - c0)
    return {**row, "frames": ledger_summary(frames, row)} if ledger else row


def old_run(checkout: Path, spec: str, max_holes: int | None, out: Path) -> dict:
    """The same run on another checkout, in a child process (its CPU from getrusage)."""
    code = ("import sys, io, contextlib, json; from cell.simulate import run_simulation; sink = io.StringIO()\n"
            "with contextlib.redirect_stdout(sink):\n"
            f"    r = run_simulation({spec!r}, {str(out)!r}, playback=False, plots=False, progress=False, max_holes={max_holes!r}, stream=sink)\n"
            "print(json.dumps(r['summary'], default=str))")
    res, wall, cpu = run_child(checkout, ["-c", code], "old checkout run")
    report = {"summary": json.loads(res.stdout.strip().splitlines()[-1])}
    return summarise(report, out, wall, cpu)


PROFILE_CODE = """
import cProfile, contextlib, io, sys, time
from cell.simulate import run_simulation
prof = cProfile.Profile(time.process_time)
sink = io.StringIO()
with contextlib.redirect_stdout(sink):
    prof.enable()
    run_simulation(sys.argv[1], sys.argv[2], playback=False, plots=False, progress=False, max_holes=int(sys.argv[3]), stream=sink)
    prof.disable()
prof.dump_stats(sys.argv[4])
"""


def phase_profile(spec: str, max_holes: int, out: Path, checkout: Path | None = None) -> tuple[list, float]:
    """CPU seconds per phase (cumulative time of the phase's functions, the nested ones taken
    out) and the total, of one run of ``checkout`` (default this one) in a fresh child process:
    nothing is warm from an earlier run in this process (solvers, memo, imports)."""
    checkout = checkout or Path(__file__).resolve().parents[1]
    stats_file = out.parent / f"{out.name}.pstats"
    run_child(checkout, ["-c", PROFILE_CODE, spec, str(out), str(max_holes), str(stats_file)], "profile run")
    st = pstats.Stats(str(stats_file))
    total = max(v[3] for v in st.stats.values())
    sums = {}
    for (fname, _line, func), (_cc, _nc, _tt, ct, _callers) in st.stats.items():
        for label, keys in PHASES:
            if any(fname.endswith(f) and func == fn for f, fn in keys):
                sums[label] = sums.get(label, 0.0) + ct
    # the image model's cumulative time contains the render it asks for; the controller's
    # update contains the photos it reads, the perception and the plan it runs
    render = sums.get(PHASES[0][0], 0.0)
    sums[PHASES[1][0]] = max(0.0, sums.get(PHASES[1][0], 0.0) - render)
    ctrl = PHASES[4][0]
    sums[ctrl] = max(0.0, sums.get(ctrl, 0.0) - sum(sums.get(k, 0.0) for k in INSIDE_CONTROLLER))
    rows = [(label, sums.get(label, 0.0)) for label, _ in PHASES]
    rows.append(("the rest (plant step, framework, run loop)", max(0.0, total - sum(v for _, v in rows))))
    return rows, total


def frame_cost(scenario: str = "default", repeats: int = 3) -> dict:
    """CPU seconds of one camera frame (render + image model), full frame against the precise
    photos' window, each at a new arm pose (no cached render), best of ``repeats``."""
    import numpy as np
    from pydrake.systems.analysis import Simulator

    from cell.diagram import MakeCellDiagram
    from cell.scenario import load_scenario

    sc = load_scenario(scenario)
    cell = MakeCellDiagram(sc)
    sim = Simulator(cell.diagram)
    ctx = sim.get_mutable_context()
    plant = cell.station.GetSubsystemByName("plant")
    pc = plant.GetMyContextFromRoot(ctx)
    arm = plant.GetModelInstanceByName("arm")
    cam = cell.station.GetSubsystemByName("camera.model")
    cc = cam.GetMyMutableContextFromRoot(ctx)
    H, W = sc.camera.height, sc.camera.width
    roi = cell.program.centred_roi(cell.program.cfg.precise_roi_mm) or (0, 0, H, W)
    out, k = {"full": [], "window": []}, 0
    for _ in range(repeats + 1):           # the first of each warms the renderer up
        for name, r in (("full", (0, 0, H, W)), ("window", roi)):
            k += 1
            plant.SetPositions(pc, arm, cell.q_start + 1e-7 * k)
            cc.SetDiscreteState(np.array([float(k), 0.0, *map(float, r)]))
            c0 = time.process_time()
            cam.GetOutputPort("rgb_image").Eval(cc)
            out[name].append(time.process_time() - c0)
    return {"window": roi, "full_s": min(out["full"][1:]), "window_s": min(out["window"][1:]), "size": (H, W)}


STEP_CODE = """
import json, time, numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from cell.scenario import load_scenario
from cell.station import MakeCellStation
q = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
sc = load_scenario(%r)
b = DiagramBuilder()
st = b.AddSystem(MakeCellStation(sc))
b.Connect(b.AddSystem(ConstantVectorSource(q)).get_output_port(), st.GetInputPort("arm.position_commanded"))
sim = Simulator(b.Build())
ctx = sim.get_mutable_context()
sctx = st.GetMyContextFromRoot(ctx)
for name in ("slide.extend", "laser.trigger", "driver.spindle_command", "camera.trigger"):
    st.GetInputPort(name).FixValue(sctx, [0.0])
plant = st.GetSubsystemByName("plant")
plant.SetPositions(plant.GetMyContextFromRoot(ctx), plant.GetModelInstanceByName("arm"), q)
sim.Initialize()
sim.AdvanceTo(0.2)
c0 = time.process_time()
sim.AdvanceTo(%r + 0.2)
print(json.dumps({"cpu_s": time.process_time() - c0, "steps": round(%r / sc.plant_config.time_step)}))
"""


def step_cost(checkout: Path, scenario: str = "default", sim_s: float = 4.0) -> float:
    """CPU microseconds per plant step of the idle station of ``checkout`` (a child process)."""
    res, _, _ = run_child(checkout, ["-c", STEP_CODE % (scenario, sim_s, sim_s)], "step cost run")
    r = json.loads(res.stdout.strip().splitlines()[-1])
    return 1e6 * r["cpu_s"] / r["steps"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 holes per scenario")
    ap.add_argument("--max-holes", type=int, default=None, help="holes per scenario (default: 2 quick, all full)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated (default: default,fast)")
    ap.add_argument("--old", metavar="DIR", help="also run each scenario on this checkout (e.g. the code before)")
    ap.add_argument("--no-full-frame", action="store_true", help="skip the full-frame comparison runs")
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--step", action="store_true", help="also the idle station's CPU per plant step (beside --old's)")
    ap.add_argument("--step-only", action="store_true", help="only that")
    ap.add_argument("--frames", action="store_true", help="also a ledger of each ROI run's frames and the RTF with every frame free")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON (always written to the run folder)")
    args = ap.parse_args(argv)
    max_holes = args.max_holes if args.max_holes is not None else (2 if args.quick else None)
    if args.step or args.step_only:
        here = Path(__file__).resolve().parents[1]
        scen = args.scenarios.split(",")[0]
        runs = {"this checkout": []} | ({f"old ({args.old})": []} if args.old else {})
        for _ in range(3):                   # alternated, so both see the same load
            for label in runs:
                runs[label].append(step_cost(here if label == "this checkout" else Path(args.old).resolve(), scen))
        print(f"Idle station, {scen}: CPU per 2 ms plant step (median of 3, alternated)")
        med = {k: sorted(v)[1] for k, v in runs.items()}
        for k, v in med.items():
            print(f"  {k:<40} {v:>7.0f} us  ({', '.join(f'{x:.0f}' for x in runs[k])})  x {v / med['this checkout']:.2f}")
        if args.step_only:
            return 0
    tmp = bench_out("simulate", fresh=True)   # the runs' records are kept: out/bench/simulate/<stamp>/
    print(checkout_line("cell"))
    print(load_line())
    print(f"runs in {tmp}")
    rows = []
    for scen in args.scenarios.split(","):
        variants = [("ROI read-out", False)] + ([] if args.no_full_frame else [("full frame", True)])
        for label, full in variants:
            r = timed_run(scenario_file(tmp, scen, full), max_holes, tmp / f"{scen}-{'full' if full else 'roi'}",
                          ledger=args.frames and not full)
            rows.append({"scenario": scen, "variant": label, **r})
            print(f"  ran {scen} ({label}): {r['holes']} holes, {r['cpu_s']:.0f} s CPU", flush=True)
        if args.old:
            # like with like: this checkout in a child process too (interpreter start and every
            # import counted, as the old checkout's are), the two alternated
            here = Path(__file__).resolve().parents[1]
            for label, where in (("this, child", here), ("old checkout", Path(args.old).resolve())):
                r = old_run(where, scen, max_holes, tmp / f"{scen}-{'old' if where != here else 'child'}")
                rows.append({"scenario": scen, "variant": label, **r})
                print(f"  ran {scen} ({label} {where}): {r['holes']} holes, {r['cpu_s']:.0f} s CPU", flush=True)
    print(f"\nWhole-cell simulation speed ({max_holes or 'all'} holes per scenario; RTF = simulated / wall time, "
          "RTF cpu = simulated / CPU time; x = CPU time of the row against the ROI read-out's; with --old the "
          "fair ratio is old checkout against 'this, child', both child processes)")
    head = (f"{'scenario':<9} {'variant':<13} {'holes':>5} {'ok':>3} {'max mm':>7} {'sim s':>7} {'wall s':>7} {'CPU s':>7} "
            f"{'RTF':>6} {'RTF cpu':>7} {'x CPU':>6}")
    print(head)
    print("-" * len(head))
    base = {}
    for r in rows:
        base.setdefault(r["scenario"], r["cpu_s"])
        me = r["max_error_mm"]
        print(f"{r['scenario']:<9} {r['variant']:<13} {r['holes']:>5} {r['ok']:>3} {me if me is None else round(me, 4)!s:>7} "
              f"{r['sim_s']:>7.1f} {r['wall_s']:>7.1f} {r['cpu_s']:>7.1f} {r['rtf']:>6.2f} {r['rtf_cpu']:>7.2f} "
              f"{r['cpu_s'] / base[r['scenario']]:>6.2f}" + (f"  stopped: {r['error']}" if r["error"] else ""))
    if args.frames:
        print("\nFrames of each ROI run: render + image model, wall / CPU s (the wall time the run would take with "
              "every frame free gives the last column)")
        print(f"{'scenario':<9} {'full frames':>11} {'wall s':>7} {'CPU s':>7} {'windows':>8} {'wall s':>7} {'CPU s':>7} "
              f"{'RTF':>6} {'RTF, frames free':>17}")
        for r in rows:
            if "frames" in r:
                f = r["frames"]
                print(f"{r['scenario']:<9} {f['full_frames']:>11} {f['full_wall_s']:>7.1f} {f['full_cpu_s']:>7.1f} "
                      f"{f['windows']:>8} {f['window_wall_s']:>7.1f} {f['window_cpu_s']:>7.1f} {r['rtf']:>6.2f} "
                      f"{f['rtf_frames_free']:>17.2f}")
    (tmp / "rows.json").write_text(json.dumps(rows, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    fc = frame_cost(args.scenarios.split(",")[0])
    print(f"\nOne frame, render + image model (CPU, best of 3): full {fc['size'][1]} x {fc['size'][0]} "
          f"{fc['full_s']:.3f} s, precise window {fc['window'][3]} x {fc['window'][2]} {fc['window_s']:.3f} s "
          f"({fc['full_s'] / fc['window_s']:.1f}x)")
    if not args.no_profile:
        scen = args.scenarios.split(",")[0]
        n = max_holes or 2
        phases, total = phase_profile(scen, n, tmp / "profile")
        old = phase_profile(scen, n, tmp / "profile-old", Path(args.old).resolve()) if args.old else None
        print(f"\nWhere the CPU goes: {scen}, {n} holes, ROI read-out (cProfile with a CPU timer, each in a fresh "
              f"process; this checkout {total:.1f} s" + (f", old {old[1]:.1f} s)" if old else ")"))
        for k, (label, v) in enumerate(phases):
            line = f"  {label:<46} {v:>7.1f} s  {100 * v / total:>5.1f} %"
            if old:
                ov = old[0][k][1]
                line += f"    old {ov:>7.1f} s  {100 * ov / old[1]:>5.1f} %   x {ov / v if v > 0 else float('nan'):.2f}"
            print(line)
    return 0 if all(r["holes"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
