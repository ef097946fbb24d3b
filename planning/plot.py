"""PNG of a plan: the plate, its holes with ids, the photo footprints in their order, the
presenter feeders and the screw route, with a legend that says what each mark is."""
from __future__ import annotations

import numpy as np

from models.outputs import atomic_output


def plot_plan(panel, path, photos=(), photo_order=(), sequence=(), fov_mm=None, title=None,
              feeders=None, risky=(), flag="--plot", inputs=None, force=False):
    """Draw the plate outline, holes (countersink, labelled with their id), photo footprints
    with their order number (photos flagged as paper Fig. 1 risks hatched), presenter feeders
    (``{size: (x, y)}`` in {F} mm) and the screw route; write the PNG atomically to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Rectangle

    xs = [0.0, panel.width_mm] + [p[0] for p in (feeders or {}).values()]
    ys = [0.0, panel.height_mm] + [p[1] for p in (feeders or {}).values()]
    if fov_mm is not None:
        for ph in photos:
            xs += [ph.center_mm[0] - fov_mm[0] / 2, ph.center_mm[0] + fov_mm[0] / 2]
            ys += [ph.center_mm[1] - fov_mm[1] / 2, ph.center_mm[1] + fov_mm[1] / 2]
    pad = 0.1 * (fov_mm[0] if fov_mm else 10)
    span_x, span_y = max(xs) - min(xs) + 2 * pad, max(ys) - min(ys) + 2 * pad
    fig, ax = plt.subplots(figsize=(12, min(12 * max(span_y, 1) / max(span_x, 1), 14) + 1.2))
    ax.add_patch(Rectangle((0, 0), panel.width_mm, panel.height_mm, fill=False, lw=1.5, color="0.2"))
    cmap = plt.get_cmap("tab20")
    owner = {}
    risky = set(risky or ())
    rank = {p: k for k, p in enumerate(photo_order)} if len(photo_order) else {k: k for k in range(len(photos))}
    for k, ph in enumerate(photos):
        for hid in ph.hole_ids:
            owner[hid] = k
        if fov_mm is not None:
            W, H = fov_mm
            cx, cy = ph.center_mm
            ax.add_patch(Rectangle((cx - W / 2, cy - H / 2), W, H, fill=True, alpha=0.08, color=cmap(k % 20)))
            ax.add_patch(Rectangle((cx - W / 2, cy - H / 2), W, H, fill=False, lw=0.8, color=cmap(k % 20),
                                   hatch="//" if k in risky else None))
        ax.plot(*ph.center_mm, "+", color="k", ms=8)
        ax.annotate(str(rank.get(k, k) + 1), ph.center_mm, xytext=(3, 3), textcoords="offset points", fontsize=7,
                    fontweight="bold")
    n = len(panel.holes)
    fs = 6 if n <= 60 else 4 if n <= 250 else 0
    for h in panel.holes:
        c = cmap(owner[h.id] % 20) if h.id in owner else "0.4"
        ax.add_patch(Circle((h.x_mm, h.y_mm), h.countersink_mm / 2, fill=False, lw=0.8, color=c))
        if fs:
            ax.annotate(h.id, (h.x_mm, h.y_mm), xytext=(0, -2 - h.countersink_mm), textcoords="offset points",
                        ha="center", va="top", fontsize=fs, color="0.25")
    if len(sequence):
        xy = np.array([[panel.hole(i).x_mm, panel.hole(i).y_mm] for i in sequence])
        ax.plot(xy[:, 0], xy[:, 1], "-", lw=0.6, color="tab:red", alpha=0.8)
        ax.plot(*xy[0], "o", color="tab:green", ms=6)
    for size, (fx, fy) in sorted((feeders or {}).items()):
        ax.plot(fx, fy, "s", color="tab:purple", ms=9)
        ax.annotate(f"feeder {size}", (fx, fy), xytext=(6, -3), textcoords="offset points", fontsize=7,
                    color="tab:purple")
    handles = [Line2D([], [], marker="o", ls="", mfc="none", color="0.3", label="hole (countersink), id below")]
    if len(photos):
        handles += [Patch(facecolor=cmap(0), alpha=0.3, label="photo footprint, number = photo order"),
                    Line2D([], [], marker="+", ls="", color="k", label="photo centre (camera stop)")]
    if risky:
        handles.append(Patch(facecolor="none", edgecolor="0.3", hatch="//",
                             label="fully ambiguous photo (paper Fig. 1 risk)"))
    if len(sequence):
        handles += [Line2D([], [], color="tab:red", lw=0.8, label="screw route"),
                    Line2D([], [], marker="o", ls="", color="tab:green", label="first hole")]
    if feeders:
        handles.append(Line2D([], [], marker="s", ls="", color="tab:purple", label="presenter feeder"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_xlabel("x_F (mm)")
    ax.set_ylabel("y_F (mm)")
    ax.set_title(title or panel.name)
    fig.tight_layout()
    try:
        return atomic_output(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png", flag=flag,
                             inputs=inputs, force=force)
    finally:
        plt.close(fig)
