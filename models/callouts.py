"""Thread and diameter callouts on a drawing (``M3``, ``4x M4``, ``2x %%c3 H7``, ``%%c3.4 THRU FOR
M3``) and the circles they name: which circle is which size's tapped hole, which a plain hole
(a dowel, a clearance hole) that must never be screwed, and the sign of wrong drawing units."""
from __future__ import annotations

import re

import numpy as np

from .errors import InputError
from .screw_sizes import SCREW_SIZES

CALLOUT = re.compile(r"(?<![A-Za-z0-9.])(?:(\d+)\s*[xX\u00d7]\s*)?M\s?(\d+(?:[.,]\d+)?)(?![\d.,])")


def _near(a, b, tol) -> bool:
    """|a - b| strictly inside tol (a float hair's breadth off the edge counts as on it: a
    2.0 mm circle is not the 2.05 mm M2.5 bore at tol 0.05)."""
    return abs(a - b) < tol - 1e-9


def _size_for_bore(d, tol):
    """The size whose tap-drill bore ``d`` is, within ``tol`` -- unless ``d`` is nearer some
    size's nominal (thread) diameter than that bore: then it is no bore without a callout."""
    hits = [s for s in SCREW_SIZES.values() if _near(s.bore_mm, d, tol)]
    if not hits:
        return None
    s = min(hits, key=lambda s: abs(s.bore_mm - d))
    if any(abs(o.d_mm - d) < abs(s.bore_mm - d) - 1e-9 for o in SCREW_SIZES.values()):
        return None
    return s.name


def _fits_callout(d, size, tol) -> bool:
    """A circle called ``size`` is that size's tap-drill bore or, as ISO drawings show a
    thread, its nominal diameter."""
    s = SCREW_SIZES[size]
    return _near(s.bore_mm, d, tol) or _near(s.d_mm, d, tol)


PLAUSIBLE_UNITS = (4, 5, 6, 1, 2, 14, 13)       # mm, cm, m, inch, ft, dm, um: what a drawing is in


def _units_that_fit(d_mm, k, fits) -> list:
    """Names of other drawing units in which a diameter drawn as ``d_mm`` (read at ``k`` mm per
    unit) would pass ``fits``: the sign of a drawing marked with the wrong units."""
    from .drawing import UNIT_MM, _unit_label

    return [_unit_label(c) for c in PLAUSIBLE_UNITS
            if abs(UNIT_MM[c] - k) > 1e-9 * k and fits(d_mm / k * UNIT_MM[c])]


LEADING_COUNT = re.compile(r"^\s*(\d+)\s*[xX\u00d7]")
DIAMETER = re.compile(r"(?:%%[cC]|[\u00d8\u00f8\u2300\u2205]|\bDIA\.?)\s*(\d+(?:[.,]\d+)?)")
CLEARANCE_FOR = re.compile(r"\bFOR\s*$", re.IGNORECASE)


def _callouts(texts):
    """(text, count, size, kind) per callout: kind "thread" (``M3``, ``4x M4``: a tapped hole)
    or "plain" (a diameter callout without a thread, ``2x %%c3 H7``, or a clearance note
    ``%%c3.4 THRU FOR M3``: a hole that must not be screwed; size None)."""
    out = []
    for t in texts:
        threads = [m for m in CALLOUT.finditer(t.text) if not CLEARANCE_FOR.search(t.text[:m.start()])]
        for m in threads:
            size = f"M{float(m.group(2).replace(',', '.')):g}"
            out.append((t, int(m.group(1)) if m.group(1) else 1, size, "thread"))
        if not threads and (DIAMETER.search(t.text) or CALLOUT.search(t.text)):
            lead = LEADING_COUNT.match(t.text)
            out.append((t, int(lead.group(1)) if lead else 1, None, "plain"))
    return out


def _assign_callouts(groups, texts, notes):
    """Callouts per cluster index: {i: (size, text)} for thread callouts and {i: text} for
    plain ones (dowels, clearance holes). A callout takes the nearest cluster within reach of
    its text; ``Nx`` the N nearest clusters of that cluster's diameter not taken by another
    callout. Circles of an ``Nx``-called diameter that no callout takes are returned as
    ``extra`` {i: text}: refused by the caller unless they are tap-drill bores, since which of
    them are the tapped holes the drawing does not say."""
    sizes, plain, extra = {}, {}, {}
    if not groups:
        return sizes, plain, extra
    centres = np.array([[g[0].x, g[0].y] for g in groups])
    outer = np.array([g[-1].d for g in groups])
    inner = np.array([g[0].d for g in groups])
    calls = sorted(_callouts(texts), key=lambda c: c[3] != "plain")    # plain ones claim first
    per_d = {}
    for t, count, size, kind in calls:
        label = " ".join(t.text.split())
        dist = np.hypot(centres[:, 0] - t.x, centres[:, 1] - t.y)
        reach = np.maximum(5.0 * outer, 10.0)
        near = np.flatnonzero(dist <= reach)
        if not len(near):
            notes.append(f"callout {label!r} at ({t.x:.2f}, {t.y:.2f}) mm is beside no circle: ignored")
            continue
        g0 = int(near[np.argmin(dist[near])])
        if kind == "thread" and g0 in plain:
            raise InputError(None, f"callout {label!r}", f"the circle nearest it, at ({centres[g0, 0]:.2f}, "
                                                         f"{centres[g0, 1]:.2f}) mm, is also called {plain[g0]!r}")
        same = [int(i) for i in np.flatnonzero(np.abs(inner - inner[g0]) < 1e-6)]
        free = sorted((i for i in same if i not in plain and i not in sizes or i == g0), key=lambda i: dist[i])
        take = free[:count]
        if count > 1 and len(take) < count:
            notes.append(f"callout {label!r} names {count} holes; the drawing has {len(take)} "
                         f"circles of {inner[g0]:.3f} mm for it: applied to those {len(take)}")
        for i in take:
            if kind == "plain":
                plain.setdefault(i, label)
                continue
            if i in sizes and sizes[i][0] != size:
                raise InputError(None, f"callout {label!r}",
                                 f"circle at ({centres[i, 0]:.2f}, {centres[i, 1]:.2f}) mm already called {sizes[i][0]}")
            sizes[i] = (size, label)
        if kind == "thread" and count > 1:
            per_d.setdefault(round(float(inner[g0]), 6), []).append(label)
    for i in range(len(groups)):
        labels = per_d.get(round(float(inner[i]), 6))
        if labels and i not in sizes and i not in plain:
            extra[i] = labels[0]
    return sizes, plain, extra
