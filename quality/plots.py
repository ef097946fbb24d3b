"""Angle-torque figures a process engineer reads: Nm and degrees, step names, the taught window,
the target, and each curve's file name with its verdict.

``plot_curves(ax, ...)`` draws into any matplotlib axes (used by ``quality plot`` and meant for the
simulation's curves.png); ``write_curves_png`` writes the ``quality plot`` figure atomically.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .conformal import orient
from .normalise import detect_phases

VERDICT_COLOURS = {"ok": "tab:green", "unknown": "tab:orange"}
MAX_LEGEND = 14


def _label_of(v) -> str | None:
    if v is None:
        return None
    if isinstance(v, str):
        return v
    if isinstance(v, dict):
        return v.get("label")
    return getattr(v, "label", None)


def _p_of(v):
    if isinstance(v, dict):
        return v.get("p_value")
    return getattr(v, "p_value", None)


def _judged_windows(verdicts):
    """(shut-off torque window, angle window) the verdicts were judged against (their own record:
    the alpha and the edges of that call), or None when no verdict carries them."""
    for v in verdicts or ():
        ex = v if isinstance(v, dict) else getattr(v, "extra", None) or {}
        tw, aw = ex.get("taught_peak_window_Nm"), ex.get("taught_angle_window_deg")
        if tw is not None and aw is not None:
            return tuple(tw), tuple(aw)
    return None


def plot_curves(ax, curves, verdicts=None, ts=None, labels=None, target_Nm: float | None = None,
                title: str | None = None, alpha: float | None = None) -> None:
    """Curves (along their own direction) in degrees and Nm, coloured by verdict (green ok,
    orange unknown, red a failure class), each labelled with its file name (or ``labels``);
    controller steps (or detected phases) marked and named; the taught window of the
    templates (shut-off torque x angle to shut-off) as a box -- the window the verdicts were
    judged against (at their alpha), else the one at ``alpha`` (default the file's); the target as
    a line (``target_Nm``, else the taught median shut-off torque)."""
    verdicts = list(verdicts) if verdicts is not None else [None] * len(curves)
    named = set()
    for i, (c, v) in enumerate(zip(curves, verdicts)):
        oc = orient(c)[0]
        a = oc.angle_deg - oc.angle_deg[0]
        t = oc.torque_Nm
        lab = _label_of(v)
        colour = VERDICT_COLOURS.get(lab, "tab:red") if lab else "0.4"
        name = labels[i] if labels is not None else (Path(c.source).name if c.source else f"curve {i}")
        p = _p_of(v)
        text = f"{name}: {lab}" + (f" (p={p:.2g})" if p is not None else "") if lab else name
        ax.plot(a, t, lw=0.9, color=colour, alpha=0.85, label=text if i < MAX_LEGEND else None)
        step = oc.step if oc.step is not None else detect_phases(t, angle=a)
        names = tuple(oc.step_names) if oc.step is not None and oc.step_names else ("rundown", "final rise")
        names = names + tuple(f"step {j + 1}" for j in range(len(names), int(step.max()) + 1))
        for b in np.nonzero(np.diff(step) != 0)[0] + 1:
            ax.plot(a[b], t[b], "|", color="k", ms=8, mew=1.0)
            s = int(step[b])
            if s not in named and s < len(names):
                ax.annotate(names[s], (a[b], t[b]), textcoords="offset points", xytext=(2, 8), fontsize=7, rotation=60)
                named.add(s)
    if ts is not None and ts.acceptance:
        from .conformal import radius
        acc = ts.acceptance
        a_sig = float(acc["alpha"] if alpha is None else alpha)
        cols = acc["component_scores"]
        from .conformal import tail_weights
        r = [radius([x for x in col if x is not None], a_sig / len(cols), w)[0]
             for col, w in zip(cols, tail_weights(acc.get("margin", 0.0), len(cols)))]
        from .conformal import feature_window
        tw = feature_window(acc, 0, r[1]) if len(r) > 1 else None
        aw = feature_window(acc, 1, r[2]) if len(r) > 2 else None
        from .edges import edges_for
        E = edges_for(acc, a_sig, r, len(cols))      # per-side edges, as the verdict judges
        if E is not None and len(E) > 2:
            tw = (feature_window(acc, 0, E[1][0])[0], feature_window(acc, 0, E[1][1])[1])
            aw = (feature_window(acc, 1, E[2][0])[0], feature_window(acc, 1, E[2][1])[1])
        judged = _judged_windows(verdicts)
        if judged is not None:
            tw, aw = judged
        if tw and aw and all(np.isfinite(tw)) and all(np.isfinite(aw)):
            from matplotlib.patches import Rectangle
            thr = acc.get("angle_threshold_Nm")
            at = "" if thr is None else f" (angle to {thr:.3g} Nm)"
            ax.add_patch(Rectangle((aw[0], tw[0]), aw[1] - aw[0], tw[1] - tw[0], fill=False, ls="--", lw=1.2,
                                   color="tab:blue", label=f"taught window {tw[0]:.3g}-{tw[1]:.3g} Nm, "
                                                           f"{aw[0]:.0f}-{aw[1]:.0f} deg{at}"))
            if thr is not None:
                ax.plot([aw[0], aw[1]], [thr, thr], color="tab:blue", lw=2.0, alpha=0.6)
        if target_Nm is None:
            target_Nm = acc["feature_median"][0]
            tlabel = f"taught shut-off (median) {target_Nm:.3g} Nm"
        else:
            tlabel = f"target {target_Nm:.3g} Nm"
        ax.axhline(target_Nm, color="tab:blue", lw=0.8, ls=":", label=tlabel)
    elif target_Nm is not None:
        ax.axhline(target_Nm, color="tab:blue", lw=0.8, ls=":", label=f"target {target_Nm:.3g} Nm")
    ax.set_xlabel("angle along the run (deg)")
    ax.set_ylabel("torque (Nm)")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="upper left")


def write_curves_png(path, curves, verdicts, ts, target_Nm: float | None = None, alpha: float | None = None) -> None:
    """The ``quality plot`` figure: curves with windows (left), p-value per curve (right);
    ``alpha``: the significance the verdicts were judged at (default the templates file's)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [2.2, 1]})
    plot_curves(ax, curves, verdicts, ts, target_Nm=target_Nm, title=f"{ts.screw_type}: curves, taught window, verdicts",
                alpha=alpha)
    names = [Path(c.source).name if c.source else str(i) for i, c in enumerate(curves)]
    ps = [(_p_of(v) if _p_of(v) is not None else np.nan) for v in verdicts]
    cols = [VERDICT_COLOURS.get(_label_of(v), "tab:red") for v in verdicts]
    y = np.arange(len(curves))
    bx.barh(y, ps, color=cols)
    alpha = alpha if alpha is not None else (ts.acceptance or {}).get("alpha")
    if alpha:
        bx.axvline(alpha, color="k", lw=0.8, ls="--", label=f"alpha {alpha:g}")
        bx.legend(fontsize=7)
    bx.set_xscale("log")
    bx.set_yticks(y)
    bx.set_yticklabels(names, fontsize=6)
    bx.invert_yaxis()
    bx.set_xlabel("conformal p-value (log)")
    fig.tight_layout()
    out = Path(path)
    tmp = out.with_name(out.name + f".tmp{os.getpid()}.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, out)
