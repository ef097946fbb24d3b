"""PNG of a panel as the cell sees it: plate, {F} axes, every hole's bore and countersink with
its id and size, so an imported drawing can be checked by eye before it is planned."""
from __future__ import annotations

from .outputs import atomic_output

SIZE_COLOURS = {"M2": "tab:blue", "M2.5": "tab:cyan", "M3": "tab:green", "M3.5": "tab:olive",
                "M4": "tab:orange", "M5": "tab:red"}


def plot_panel(panel, path, title=None, flag="--output"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Rectangle

    W, H = panel.width_mm, panel.height_mm
    fig, ax = plt.subplots(figsize=(12, min(12 * max(H, 1) / max(W, 1), 12) + 1.2))
    ax.add_patch(Rectangle((0, 0), W, H, fill=False, lw=1.5, color="0.2"))
    L = 0.06 * max(W, H)
    ax.annotate("", (L, 0), (0, 0), arrowprops=dict(arrowstyle="->", color="k", lw=1.2))
    ax.annotate("", (0, L), (0, 0), arrowprops=dict(arrowstyle="->", color="k", lw=1.2))
    ax.text(L, -0.02 * H, "X_F", fontsize=8, va="top")
    ax.text(-0.01 * W, L, "Y_F", fontsize=8, ha="right")
    n = len(panel.holes)
    fs = 7 if n <= 80 else 5 if n <= 300 else 3
    for h in panel.holes:
        c = SIZE_COLOURS.get(h.size, "0.3")
        ax.add_patch(Circle((h.x_mm, h.y_mm), h.countersink_mm / 2, fill=False, lw=0.8, color=c))
        ax.add_patch(Circle((h.x_mm, h.y_mm), h.bore_mm / 2, fill=True, alpha=0.6, color=c))
        ax.annotate(f"{h.id} {h.size}", (h.x_mm, h.y_mm), xytext=(0, 6),
                    textcoords="offset points", ha="center", fontsize=fs)
    sizes = sorted({h.size for h in panel.holes}, key=lambda s: float(s[1:]))
    handles = [Line2D([], [], marker="o", ls="", color=SIZE_COLOURS.get(s, "0.3"),
                      label=f"{s}: {sum(h.size == s for h in panel.holes)} holes") for s in sizes]
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8,
                  title="bore (filled), countersink (ring)", title_fontsize=8)
    pad = 0.04 * max(W, H)
    ax.set_xlim(-pad, W + pad)
    ax.set_ylim(-pad, H + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x_F (mm)")
    ax.set_ylabel("y_F (mm)")
    ax.set_title(title or f"{panel.name}: {W:g} x {H:g} x {panel.thickness_mm:g} mm, {n} holes")
    fig.tight_layout()
    try:
        return atomic_output(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png", flag=flag)
    finally:
        plt.close(fig)
