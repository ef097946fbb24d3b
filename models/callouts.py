"""Thread and diameter callouts on a drawing (``M3``, ``4x M4``, ``2x %%c3 H7``, ``%%c3.4 THRU FOR
M3``) and the circles they name: which circle is which size's tapped hole, which a plain hole
(a dowel, a clearance hole) that must never be screwed, and the sign of wrong drawing units."""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .screw_sizes import SCREW_SIZES

# A thread callout: an optional count ("4x", "4 x", "4\u00d7", JIS "4-", "4 HOLES"), M<size>, an
# optional "x<pitch>" (or "x<depth>"). Not part of a longer token: not after a letter, digit,
# '.', '#', '/' or '-' (a part number "4711-M3"), not a scale ("M1:1") and not followed by
# "-<digits>" unless those are a tolerance class ("M3-6H"; "M4-2231" is a part number).
CALLOUT = re.compile(r"(?<![A-Za-z0-9.#/\-])(?:(\d{1,3})\s*(?:[xX\u00d7]\s*|-\s*|(?:HOLES?|PLCS?|PLACES)\s+))?"
                     r"M\s?(\d+(?:[.,]\d+)?)(?:\s*[xX\u00d7]\s*(\d+(?:[.,]\d+)?))?"
                     r"(?![\d.,])(?!\s*:\s*\d)(?!-\d+(?![\d.,]*[A-Za-z]))")
# a count written after the size: "M3 (4x)", "M3 - 4 PLCS", "M3 4 HOLES"
TRAILING_COUNT = re.compile(r"^[^()\n]*?(?:\(\s*(\d{1,3})\s*[xX\u00d7]?\s*\)|(?<![\d.,])(\d{1,3})\s*"
                            r"(?:PLCS?\.?|PLACES|HOLES?)(?![A-Za-z]))")
# an inch (unified) thread: "#8-32", "1/4-20", "... UNC", "UNF", "UNEF", "-2B"
INCH = re.compile(r"(?<![\w.])#\d{1,2}\s*-\s*\d{2,3}(?!\d)|(?<![\w./])\d{1,2}/\d{1,2}\s*-\s*\d{1,3}(?![\d.])"
                  r"|\b(?:UNC|UNF|UNEF|UNS|UNJC|UNJF|NPTF?)\b|-\s*[123][AB]\b")
# an ISO fit beside a number ("2.5 H7", "2,5H7", "3 m6"): a reamed hole for a dowel or a pin
FIT = re.compile(r"\d(?:[.,]\d+)?\s*(?:[A-HJKMNPRSU-WYZa-hjkmnpru-wyz]|JS|js|Js|ZA|ZB|ZC|za|zb|zc)(?:[5-9]|1[01])(?![\w.,])")
PLAIN_WORD = re.compile(r"\b(?:REAM(?:ED)?|DOWEL(?:S|\s*PIN)?|PINS?)\b", re.IGNORECASE)


EDGE_EPS_MM = 1e-6     # a drawing's precision: a diameter this close to the tolerance's edge is on it


def _near(a, b, tol) -> bool:
    """|a - b| within tol, the edge included to EDGE_EPS_MM: the 2.1 mm shop tap drill of M2.5
    is 0.05000000000000027 from its 2.05 mm bore, which is 0.05 on the drawing. (A 2.0 mm
    circle, as near the M2.5 bore, is the M2 thread: ``_size_for_bore`` says so.)"""
    return abs(a - b) <= tol + EDGE_EPS_MM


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


LEADING_COUNT = re.compile(r"^\s*(\d{1,3})\s*(?:[xX\u00d7](?![A-Za-z])|-(?=\s*\S)|(?:HOLES?|PLCS?|PLACES)\b)")
DIAMETER = re.compile(r"(?:%%[cC]|[\u00d8\u00f8\u2300\u2205]|\bDIA\.?)\s*(\d+(?:[.,]\d+)?)")
CLEARANCE_FOR = re.compile(r"\bFOR\s*$", re.IGNORECASE)


@dataclass
class Callout:
    text: object            # the drawing's Text it is written in
    count: int
    size: str | None        # "M3"; "M4x0.5" for a fine pitch (no screwcell size); None when plain
    kind: str               # "thread", "plain" (dowel, fit, clearance hole) or "inch"
    label: str              # the text as one line (what the notes quote)
    multi: bool = False     # one of several callouts in one text
    explicit: bool = True   # the count is written ("2x", "(2x)", "2 HOLES"), not the default 1

    @property
    def anchor(self):
        """Where the callout points: a leader's arrow or a dimension's circle, else the text."""
        return self.text.arrow if self.text.arrow is not None else (self.text.x, self.text.y)


def _count(line, m=None):
    """(count, explicit): a count before the callout ("4x", "4-", "4 HOLES") or after it in
    the same line ("(4x)", "- 4 PLCS")."""
    if m is not None and m.group(1):
        return int(m.group(1)), True
    lead = LEADING_COUNT.match(line) if m is None else None
    if lead:
        return int(lead.group(1)), True
    trail = TRAILING_COUNT.match(line[m.end():] if m is not None else line)
    if trail:
        return int(trail.group(1) or trail.group(2)), True
    return 1, False


def _thread_size(m):
    """"M3" from a callout match; "M4x0.5" when it names a pitch other than the size's coarse
    one (a coarse screw cross-threads a fine hole). A second number of half the diameter or
    more is a depth ("M3x6"), not a pitch."""
    d = float(m.group(2).replace(",", "."))
    size = f"M{d:g}"
    if m.group(3):
        p = float(m.group(3).replace(",", "."))
        coarse = SCREW_SIZES[size].pitch_mm if size in SCREW_SIZES else None
        if p < 0.5 * d and (coarse is None or abs(p - coarse) > 1e-6):
            return f"{size}x{p:g}"
    return size


def _plain_marked(line) -> bool:
    return bool(DIAMETER.search(line) or FIT.search(line) or PLAIN_WORD.search(line))


def _callouts(texts):
    """The callouts of the drawing's texts, one per thread callout ("M3", "4x M4", "4-M3",
    "M3 (4x)"; kind "thread") and one per plain note: a diameter, fit, ream or dowel callout
    without a thread ("2x %%c3 H7", "2x 2.5 H7", "DOWEL PIN 2.5 m6") or a clearance note
    ("%%c3.4 THRU FOR M3"), a hole that must not be screwed (kind "plain"), or an inch thread
    ("4x #8-32 UNC", kind "inch": no metric size). A text of several lines (MTEXT paragraphs)
    with thread callouts gives each line its own callout; its other lines count only when
    they have a count of their own and a plain or inch marker (a "CSK 90\u00b0" line is a detail)."""
    out = []
    for t in texts:
        label = " ".join(t.text.split())
        lines = [l for l in t.text.splitlines() if l.strip()] or [t.text]
        flat = "\n".join(lines)
        per_line, offset = [], 0
        for line in lines:
            start = flat.index(line, offset)
            offset = start + len(line)
            threads = [m for m in CALLOUT.finditer(line)
                       if not CLEARANCE_FOR.search(" ".join(flat[:start + m.start()].split()) + " ")]
            per_line.append((line, threads))
        if not any(th for _, th in per_line):
            count, explicit = _count(lines[0])
            if any(INCH.search(l) for l in lines):
                out.append(Callout(t, count, None, "inch", label, explicit=explicit))
            elif any(_plain_marked(l) or CALLOUT.search(l) for l in lines):
                out.append(Callout(t, count, None, "plain", label, explicit=explicit))
            continue
        mine = []
        for line, threads in per_line:
            one = " ".join(line.split()) if len(lines) > 1 else label
            for m in threads:
                mine.append(Callout(t, _count(line, m)[0], _thread_size(m), "thread", one))
            if not threads:
                count, explicit = _count(line)
                if explicit and INCH.search(line):
                    mine.append(Callout(t, count, None, "inch", one))
                elif explicit and _plain_marked(line):
                    mine.append(Callout(t, count, None, "plain", one))
        for c in mine:
            c.multi = len(mine) > 1
            c.label = c.label if c.multi else label
        out += mine
    return out


def _fits_group(grp, size, tol) -> bool:
    return size in SCREW_SIZES and any(_fits_callout(c.d, size, tol) for c in grp)


def _assign_callouts(groups, texts, notes, tol=0.05, doubt=None):
    """Callouts per cluster index: {i: (size, text)} for thread callouts and {i: text} for
    plain ones (dowels, fits, clearance holes, inch threads). A callout takes the nearest
    cluster within reach of its anchor (a leader's arrow, a dimension's circle, else the
    text); one of several callouts in one text the nearest that fits its size. ``Nx`` takes
    the N nearest clusters of that cluster's diameter not taken by another callout. Circles
    of an ``Nx``-called diameter that no callout takes are returned as ``extra`` {i: text}:
    refused by the caller unless they are tap-drill bores, since which of them are the tapped
    holes the drawing does not say. ``doubt`` (filled when given) {i: text}: circles of the
    diameter a plain callout without a count names that no callout takes: refused by the
    caller if they are bores (one dowel called, which of the others are dowels too?).

    A thread callout beside no circle takes the nearest free circle that fits its size within
    twice the reach; failing that, a free circle that would be its size or another (2.5 mm:
    the M3 bore and the M2.5 thread) is an error rather than a guess."""
    sizes, plain, extra = {}, {}, {}
    doubt = {} if doubt is None else doubt
    if not groups:
        return sizes, plain, extra
    centres = np.array([[g[0].x, g[0].y] for g in groups])
    outer = np.array([g[-1].d for g in groups])
    inner = np.array([g[0].d for g in groups])
    reach = np.maximum(5.0 * outer, 10.0)
    calls = sorted(_callouts(texts), key=lambda c: c.kind == "thread")    # plain ones claim first
    per_d, lost, plain_d = {}, [], {}

    def take_for(c, g0, dist):
        label, count, size = c.label, c.count, c.size
        if c.kind == "thread" and g0 in plain:
            raise InputError(None, f"callout {label!r}", f"the circle nearest it, at ({centres[g0, 0]:.2f}, "
                                                         f"{centres[g0, 1]:.2f}) mm, is also called {plain[g0]!r}")
        same = [int(i) for i in np.flatnonzero(np.abs(inner - inner[g0]) < 1e-6)]
        free = sorted((i for i in same if i not in plain and i not in sizes or i == g0), key=lambda i: dist[i])
        take = free[:count]
        if count > 1 and len(take) < count:
            notes.append(f"callout {label!r} names {count} holes; the drawing has {len(take)} "
                         f"circles of {inner[g0]:.3f} mm for it: applied to those {len(take)}")
        for i in take:
            if c.kind != "thread":
                plain.setdefault(i, label)
                continue
            if i in sizes and sizes[i][0] != size:
                raise InputError(None, f"callout {label!r}",
                                 f"circle at ({centres[i, 0]:.2f}, {centres[i, 1]:.2f}) mm already called {sizes[i][0]}")
            sizes[i] = (size, label)
        if c.kind == "thread" and count > 1:
            per_d.setdefault(round(float(inner[g0]), 6), []).append(label)
        if c.kind == "plain" and not c.explicit:
            plain_d.setdefault(round(float(inner[g0]), 6), label)

    for c in calls:
        ax, ay = c.anchor
        dist = np.hypot(centres[:, 0] - ax, centres[:, 1] - ay)
        near = np.flatnonzero(dist <= reach)
        if c.multi and c.kind == "thread":
            fitting = [i for i in near if _fits_group(groups[i], c.size, tol)]
            near = np.array(fitting, int) if fitting else near
        if not len(near):
            if c.kind == "thread":
                lost.append((c, dist))
            else:
                notes.append(f"callout {c.label!r} at ({ax:.2f}, {ay:.2f}) mm is beside no circle: ignored")
            continue
        take_for(c, int(near[np.argmin(dist[near])]), dist)
    for c, dist in lost:            # a thread callout a little out of reach of its circle
        ax, ay = c.anchor
        cand = [i for i in np.flatnonzero(dist <= 2 * reach) if i not in sizes and i not in plain
                and _fits_group(groups[i], c.size, tol)]
        if cand:
            g0 = int(min(cand, key=lambda i: dist[i]))
            notes.append(f"callout {c.label!r} at ({ax:.2f}, {ay:.2f}) mm taken for the {inner[g0]:.3f} mm circle "
                         f"at ({centres[g0, 0]:.2f}, {centres[g0, 1]:.2f}) mm, {dist[g0]:.1f} mm away, the nearest "
                         "of its size")
            take_for(c, g0, dist)
            continue
        notes.append(f"callout {c.label!r} at ({ax:.2f}, {ay:.2f}) mm is beside no circle: ignored")
        for i in range(len(groups)):
            if i in sizes or i in plain or not _fits_group(groups[i], c.size, tol):
                continue
            other = next((s for s in (_size_for_bore(x.d, tol) for x in groups[i]) if s), None)
            if other and other != c.size:
                raise InputError(None, f"callout {c.label!r}",
                                 f"it is beside no circle, and the {inner[i]:.3f} mm circle at ({centres[i, 0]:.2f}, "
                                 f"{centres[i, 1]:.2f}) mm is the {other} tap-drill bore and also the {c.size} "
                                 f"thread: which it is the drawing does not say (put the callout beside its "
                                 "hole, or point a leader at it)")
    for i in range(len(groups)):
        if i in sizes or i in plain:
            continue
        labels = per_d.get(round(float(inner[i]), 6))
        if labels:
            extra[i] = labels[0]
        label = plain_d.get(round(float(inner[i]), 6))
        if label:
            doubt[i] = label
    return sizes, plain, extra
