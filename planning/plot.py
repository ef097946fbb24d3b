"""PNG of a plan: the plate, its holes, the photo footprints and the screw route."""
from __future__ import annotations

import os
import tempfile

import numpy as np


def plot_plan(panel, path, photos=(), photo_order=(), sequence=(), fov_mm=None, title=None):
    """Draw the plate outline, holes (by countersink), photo footprints with their order number
    and the screw route; write the PNG atomically to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    fig, ax = plt.subplots(figsize=(12, 12 * max(panel.height_mm, 1) / max(panel.width_mm, 1) + 1.2))
    ax.add_patch(Rectangle((0, 0), panel.width_mm, panel.height_mm, fill=False, lw=1.5, color="0.2"))
    cmap = plt.get_cmap("tab20")
    owner = {}
    rank = {p: k for k, p in enumerate(photo_order)} if len(photo_order) else {k: k for k in range(len(photos))}
    for k, ph in enumerate(photos):
        for hid in ph.hole_ids:
            owner[hid] = k
        if fov_mm is not None:
            W, H = fov_mm
            cx, cy = ph.center_mm
            ax.add_patch(Rectangle((cx - W / 2, cy - H / 2), W, H, fill=True, alpha=0.08, color=cmap(k % 20)))
            ax.add_patch(Rectangle((cx - W / 2, cy - H / 2), W, H, fill=False, lw=0.8, color=cmap(k % 20)))
        ax.plot(*ph.center_mm, "+", color="k", ms=8)
        ax.annotate(str(rank.get(k, k) + 1), ph.center_mm, xytext=(3, 3), textcoords="offset points", fontsize=7)
    for h in panel.holes:
        c = cmap(owner[h.id] % 20) if h.id in owner else "0.4"
        ax.add_patch(Circle((h.x_mm, h.y_mm), h.countersink_mm / 2, fill=False, lw=0.8, color=c))
    if len(sequence):
        xy = np.array([[panel.hole(i).x_mm, panel.hole(i).y_mm] for i in sequence])
        ax.plot(xy[:, 0], xy[:, 1], "-", lw=0.6, color="tab:red", alpha=0.8)
        ax.plot(*xy[0], "o", color="tab:green", ms=6)
    ax.set_aspect("equal")
    ax.set_xlim(-0.1 * (fov_mm[0] if fov_mm else 10), panel.width_mm + 0.1 * (fov_mm[0] if fov_mm else 10))
    ax.set_xlabel("x_F (mm)")
    ax.set_ylabel("y_F (mm)")
    ax.set_title(title or panel.name)
    fig.tight_layout()
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=d)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
