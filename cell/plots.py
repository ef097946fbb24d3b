"""The run's figures: what engineers look at first (PNG, written atomically to DIR/plots)."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np


from .records import atomic_write


def _save(fig, path: Path):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write(path, buf.getvalue())


def write_plots(out, panel, report, records, events=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(out) / "plots"
    d.mkdir(parents=True, exist_ok=True)
    _curves(plt, d, out, records)
    _frechet(plt, d, records)
    _positioning(plt, d, records)
    _plan_map(plt, d, panel, report, records)
    _drift(plt, d, panel, records)
    plt.close("all")


def board_track(records):
    """The loose board's pose over the run, (t s, dx mm, dy mm, yaw deg) rows, from the tracks
    the log's hole records carry (``plate_drift.track``); None for a fixtured plate."""
    rows = [p for r in records for p in ((r.get("plate_drift") or {}).get("track") or [])]
    for r in records:         # and the pose at the end of each hole (the track only logs motion)
        pd, t = r.get("plate_drift") or {}, (r.get("timings") or {}).get("t_end_s")
        if pd.get("pose_after") is not None and t is not None:
            rows.append([float(t), *map(float, pd["pose_after"])])
    if not any(r.get("plate_drift") for r in records):
        return None
    return np.array(sorted(rows) or [[0.0, 0.0, 0.0, 0.0]], float).reshape(-1, 4)


def max_hole_displacement_mm(panel, track):
    """For each pose of ``track``: the largest displacement of any hole from its placed position."""
    P = panel.xy()
    c = np.array([panel.width_mm / 2, panel.height_mm / 2])
    out = []
    for _, dx, dy, th in track:
        a = np.radians(th)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        Q = (P - c) @ R.T + c + [dx, dy]
        out.append(float(np.hypot(*(Q - P).T).max()) if len(P) else 0.0)
    return np.array(out)


def _drift(plt, d, panel, records):
    """The loose board over the run: its centre's displacement (mm) and turn (deg), the largest
    hole displacement, and each hole's drift when its screw started."""
    tr = board_track(records)
    if tr is None:
        return
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.4))
    a1.step(tr[:, 0], tr[:, 1], where="post", label="centre dx (mm)")
    a1.step(tr[:, 0], tr[:, 2], where="post", label="centre dy (mm)")
    a1.step(tr[:, 0], max_hole_displacement_mm(panel, tr), where="post", label="largest hole displacement (mm)", color="k")
    ax = a1.twinx()
    ax.step(tr[:, 0], tr[:, 3], where="post", color="tab:red", ls="--", label="turn (deg)")
    ax.set_ylabel("turn (deg)", color="tab:red")
    a1.set_xlabel("simulated time (s)")
    a1.set_ylabel("mm")
    a1.legend(loc="upper left", fontsize=8)
    a1.set_title("board pose on its carrier over the run")
    ids = [r["hole_id"] for r in records]
    vals = [((r.get("plate_drift") or {}).get("hole_mm") or 0.0) for r in records]
    a2.bar(range(len(ids)), vals, color=["tab:green" if r["result"] == "ok" else "tab:red" for r in records])
    a2.set_xticks(range(len(ids)), ids, rotation=90, fontsize=7)
    a2.set_ylabel("hole drift at its screw (mm)")
    a2.set_xlabel("holes in screw order (green ok, red failed)")
    fig.tight_layout()
    _save(fig, d / "drift.png")


def drift_comparison(runs: dict, out_png):
    """Board pose over the run for several run folders (e.g. both screw orders), one figure:
    largest hole displacement (mm) and turn (deg) against simulated time."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from models.panel import load_panel

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, folder in runs.items():
        folder = Path(folder)
        records = [json.loads(x) for x in (folder / "log.jsonl").read_text().splitlines() if x.strip()]
        records = [r for r in records if r.get("type") == "hole"]
        tr = board_track(records)
        if tr is None:
            tr = np.zeros((1, 4))
        panel = load_panel(folder / "panel.yaml")
        a1.step(tr[:, 0], max_hole_displacement_mm(panel, tr), where="post", label=label)
        a2.step(tr[:, 0], tr[:, 3], where="post", label=label)
    a1.set_ylabel("largest hole displacement (mm)")
    a2.set_ylabel("board turn (deg)")
    a2.set_xlabel("simulated time (s)")
    a1.legend(fontsize=8)
    a1.set_title("loose board: drift over the run by screw order")
    fig.tight_layout()
    _save(fig, Path(out_png))
    plt.close(fig)


def main(argv=None):
    """``python -m cell.plots drift -o OUT.png LABEL=RUN_DIR ...``: the drift comparison."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m cell.plots")
    ap.add_argument("what", choices=["drift"])
    ap.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    ap.add_argument("-o", "--out", required=True)
    a = ap.parse_args(argv)
    drift_comparison(dict(x.split("=", 1) for x in a.runs), a.out)



def _curves(plt, d, out, records):
    """Angle-torque curves of every screwed hole, per size, in degrees and Nm (Figs. 17-18):
    coloured by verdict, labelled by hole and curve file, steps named, the size's target torque."""
    from models.screw_sizes import screw_size
    from quality.plots import plot_curves
    from quality.readers import read_csv_curve

    sizes = sorted({r["size"] for r in records if r.get("curve_file")}, key=lambda s: float(s[1:]))
    if not sizes:
        return
    fig, axes = plt.subplots(1, len(sizes), figsize=(4.6 * len(sizes), 4.0), squeeze=False)
    for ax, size in zip(axes[0], sizes):
        rs = [r for r in records if r["size"] == size and r.get("curve_file")]
        plot_curves(ax, [read_csv_curve(Path(out) / r["curve_file"]) for r in rs],
                    verdicts=[(r.get("verdict") or {}).get("label") for r in rs],
                    labels=[f"{r['hole_id']} ({Path(r['curve_file']).name})" for r in rs],
                    target_Nm=screw_size(size).target_torque_Nm, title=f"{size}: angle-torque")
    _save(fig, d / "curves.png")


FRECHET_MARKERS = "osD^v<>ph*"


def _frechet(plt, d, records):
    """Frechet distance of each screw to every template (the paper's Fig. 19). Each class has
    its own marker, size and a small sideways offset, hollow markers over filled ones, so that
    equal distances to two templates never hide one class under the other."""
    rs = [r for r in records if (r.get("verdict") or {}).get("distances")]
    if not rs:
        return
    labels = sorted({k for r in rs for k in r["verdict"]["distances"]}, key=lambda k: (k != "ok", k))
    fig, ax = plt.subplots(figsize=(max(6, 0.25 * len(rs) + 3), 3.8))
    x = np.arange(len(rs))
    n = len(labels)
    for i, lab in enumerate(labels):
        y = [r["verdict"]["distances"].get(lab, np.nan) for r in rs]
        dx = 0.5 * (i - (n - 1) / 2) / max(n, 1)
        ax.plot(x + dx, y, ls="-" if lab == "ok" else "--", lw=0.8, alpha=0.6, marker=FRECHET_MARKERS[i % len(FRECHET_MARKERS)],
                ms=7 - 3.5 * i / max(n - 1, 1), mfc="none" if i else None, mew=1.0, label=lab, zorder=3 + i)
    ax.set_yscale("log")
    ax.set_xticks(x)
    ax.set_xticklabels([r["hole_id"] for r in rs], rotation=90, fontsize=6)
    ax.set_ylabel("Frechet distance to template")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    _save(fig, d / "frechet.png")


def _positioning(plt, d, records):
    """True and measured positioning error per precise iteration (the paper's Fig. 26)."""
    rs = [r for r in records if r.get("iterations")]
    if not rs:
        return
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in rs:
        it = r["iterations"]
        ax.plot(range(len(it)), [i["true_mm"] if i["true_mm"] is not None else np.nan for i in it], "-", color="tab:blue", alpha=0.35, lw=0.8)
        ax.plot(range(len(it)), [i["measured_mm"] for i in it], ":", color="tab:orange", alpha=0.35, lw=0.8)
    fe = [r["final_error_mm"] for r in rs if r.get("final_error_mm") is not None]
    if fe:
        ax.plot(np.full(len(fe), max(len(r["iterations"]) for r in rs)), fe, "k.", ms=4, label="screwdriver axis (true)")
    ax.plot([], [], "-", color="tab:blue", label="camera, true")
    ax.plot([], [], ":", color="tab:orange", label="camera, measured")
    ax.axhline(0.05, color="tab:red", lw=0.8, ls="--", label="0.05 mm")
    ax.set_yscale("log")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("precise positioning photo")
    ax.set_ylabel("error (mm)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    _save(fig, d / "positioning.png")


def _plan_map(plt, d, panel, report, records):
    """The plate, photos and route, with each hole's result."""
    from matplotlib.patches import Circle, Rectangle

    plan = report.get("plan") or {}
    fig, ax = plt.subplots(figsize=(11, 11 * panel.height_mm / panel.width_mm + 1.0))
    ax.add_patch(Rectangle((0, 0), panel.width_mm, panel.height_mm, fill=False, lw=1.2, color="0.2"))
    fov = plan.get("fov_mm") or (0.0, 0.0)
    for k, ph in enumerate(plan.get("photos", [])):
        cx, cy = ph["center_mm"]
        ax.add_patch(Rectangle((cx - fov[0] / 2, cy - fov[1] / 2), *fov, fill=False, lw=0.5, color="tab:blue", alpha=0.5))
    res = {r["hole_id"]: r for r in records}
    for h in panel.holes:
        r = res.get(h.id)
        colour = "0.6" if r is None else ("tab:green" if r["result"] == "ok" else "tab:red")
        ax.add_patch(Circle((h.x_mm, h.y_mm), h.countersink_mm / 2, color=colour, alpha=0.8))
    seq = [s for s in plan.get("sequence", []) if s in res]
    if seq:
        xy = np.array([[panel.hole(s).x_mm, panel.hole(s).y_mm] for s in seq])
        ax.plot(xy[:, 0], xy[:, 1], "-", lw=0.6, color="k", alpha=0.6)
    ax.set_xlim(-5, panel.width_mm + 5)
    ax.set_ylim(-5, panel.height_mm + 5)
    ax.set_aspect("equal")
    s = report["summary"]
    ax.set_title(f"{panel.name}: {s['ok']} ok (green), {s['failed']} failed (red), grey not done", fontsize=10)
    ax.set_xlabel("X_F (mm)")
    ax.set_ylabel("Y_F (mm)")
    _save(fig, d / "plan_map.png")


if __name__ == "__main__":
    main()
