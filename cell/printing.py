"""What a run prints: the progress line while it runs and the summary at the end."""
from __future__ import annotations

import math
import sys
import time


class Progress:
    """holes done / total with an ETA, on one terminal line (plain lines when not a tty).

    The ETA is for display only (wall clock; nothing in the simulation reads it). Framing and
    calibration take a large share of a short run, so the rate is taken over the holes only,
    from the first hole's start (the plan), and before any hole is done the ETA is the plan's
    predicted simulated time scaled by the run's real-time factor so far."""

    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.done = total, 0
        self.t0 = time.perf_counter()
        self.stream = stream
        self.tty = stream.isatty()
        self.phase = "starting"
        self._holes_t0 = None        # wall time when screwing started
        self._done0 = 0              # holes already done then (resume)
        self._predicted_s = None     # the plan's predicted simulated time for the remaining holes
        self._sim_t0 = None

    def screwing(self, predicted_sim_s=None, sim_t=None):
        """The plan is made: from here the rate is holes per wall second."""
        self._holes_t0, self._done0 = time.perf_counter(), self.done
        self._predicted_s, self._sim_t0 = predicted_sim_s, sim_t
        self.update(phase="screwing")

    def eta(self, sim_t=None) -> float:
        if self._holes_t0 is None:
            return float("nan")
        el = time.perf_counter() - self._holes_t0
        n = self.done - self._done0
        if n > 0:
            return el / n * (self.total - self.done)
        if self._predicted_s and sim_t is not None and self._sim_t0 is not None and sim_t > self._sim_t0 and el > 0:
            return self._predicted_s * el / (sim_t - self._sim_t0) - el
        return float("nan")

    def update(self, done=None, phase=None, sim_t=None):
        if done is not None:
            self.done = done
        if phase:
            self.phase = phase
        el = time.perf_counter() - self.t0
        eta = self.eta(sim_t)
        w = 30
        k = int(w * self.done / max(self.total, 1))
        bar = "#" * k + "-" * (w - k)
        sim = f" sim {sim_t:6.1f}s" if sim_t is not None else ""
        eta_s = f"ETA {max(eta, 0.0):5.0f}s" if math.isfinite(eta) else "ETA   --"
        line = f"[{bar}] {self.done}/{self.total} holes  {el:5.0f}s  {eta_s}{sim}  {self.phase}"
        if self.tty:
            self.stream.write("\r" + line[:120].ljust(120))
        elif done is not None or phase:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        if self.tty:
            self.stream.write("\n")


def print_summary(report, stream=sys.stdout):
    s = report["summary"]
    w = stream.write
    w(f"\nscrewcell simulate: {report['panel']} ({report['scenario']})\n")
    w(f"  {'size':<6}{'ok':>5}{'failed':>8}  why\n")
    for size in sorted(s["per_size"], key=lambda x: float(x[1:])):
        d = s["per_size"][size]
        why = ", ".join(f"{k} x{v}" for k, v in d["why"].items())
        w(f"  {size:<6}{d['ok']:>5}{d['failed']:>8}  {why}\n")
    w(f"  total {s['ok']} ok, {s['failed']} failed, {s['wrong_hole']} into a wrong hole, of {s['holes_done']} holes done\n")
    fe, ce, it = s["final_error_mm"], s["camera_error_mm"], s["precise_iterations"]
    if fe.get("n"):
        w(f"  screwdriver-axis error (true): mean {fe['mean']:.4f} mm, p95 {fe['p95']:.4f} mm, max {fe['max']:.4f} mm\n")
    if ce.get("n"):
        w(f"  camera centring error (true): mean {ce['mean']:.4f} mm, max {ce['max']:.4f} mm\n")
    if it.get("n"):
        w(f"  precise iterations: mean {it['mean']:.2f}, max {it['max']:.0f}\n")
    cal = report.get("calibration", {})
    if "frame_error" in cal:
        f = cal["frame_error"]
        w(f"  three-point frame error: {f['origin_mm']:.3f} mm / {f['angle_deg']:.4f} deg\n")
    if "affine" in cal and "scale_error_pct" in cal["affine"]:
        a = cal["affine"]
        w(f"  nine-point affine: rms {a['rms_mm']:.4f} mm, scale error {a['scale_error_pct']:+.3f} %, rotation error {a['rotation_error_deg']:+.4f} deg\n")
    if s.get("compute_time_s") is not None:
        w(f"  controller compute (simulated, latency model): {s['compute_time_s']:.1f} s of the cycle\n")
    w(f"  cycle time {s['sim_time_s']:.1f} s simulated in {s['wall_time_s']:.1f} s wall (real-time factor {s['real_time_factor']:.2f})\n")
    if s.get("error"):
        w(f"  stopped early: {s['error']}\n")
