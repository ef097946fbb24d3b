"""A drawing's annotation text as plain text with a point: AutoCAD's escapes decoded, MTEXT
formatting stripped, a diameter dimension's ``<>`` replaced by its measured value, a leader's
text anchored at its arrow (where the callout points), for ``models.callouts``."""
from __future__ import annotations

import math
import re

UNICODE_ESCAPE = re.compile(r"\\[Uu]\+([0-9A-Fa-f]{4})")
DIAMETER_DIM, RADIUS_DIM = 3, 4


def decode_text(s: str) -> str:
    """AutoCAD's text escapes made plain: ``\\U+2205`` (a Unicode code point, as AutoCAD writes
    the diameter sign), ``%%c`` / ``%%d`` / ``%%p`` (diameter, degree, plus-minus)."""
    def uni(m):
        cp = int(m.group(1), 16)
        return chr(cp) if cp <= 0x10FFFF and not 0xD800 <= cp <= 0xDFFF else m.group(0)
    s = UNICODE_ESCAPE.sub(uni, str(s))
    return re.sub(r"%%([cCdDpP])", lambda m: {"c": "\u00d8", "d": "\u00b0", "p": "\u00b1"}[m.group(1).lower()], s)


def _mtext_plain(s: str) -> str:
    from ezdxf.tools.text import plain_mtext

    return decode_text(plain_mtext(decode_text(s), split=False))


def _dimension_text(e):
    """(text, arrow) of a diameter or radius DIMENSION -- its text override with ``<>`` the
    measured value (``2x <> H7`` on a 2.5 mm diameter reads ``2x \u00d82.5 H7``), the measured
    value alone when there is no override -- and the centre of the circle it measures; None for
    other dimensions (a linear dimension's number is no callout) or a suppressed text."""
    kind = int(e.dxf.get("dimtype", 0) or 0) & 0x0F
    if kind not in (DIAMETER_DIM, RADIUS_DIM):
        return None
    raw = e.dxf.get("text", "") or ""
    if raw.strip() == "" and raw != "":
        return None                       # " " suppresses the text
    m = float(e.get_measurement())
    value = ("\u00d8" if kind == DIAMETER_DIM else "R") + f"{m:.6g}"
    text = raw.replace("<>", value) if raw else value
    p = e.dxf.defpoint
    if kind == DIAMETER_DIM:
        q = e.dxf.get("defpoint4", p)
        centre = ((p.x + q.x) / 2, (p.y + q.y) / 2)
    else:
        centre = (p.x, p.y)
    return _mtext_plain(text), centre


LEADER_TEXT_HEIGHTS = 3.0    # a text this many character heights (or 3 mm) from a leader's tail is its text


def _attach_leaders(leaders, mtexts, texts):
    """A classic LEADER's text points where its arrow is: the MTEXT it names (its annotation
    handle) or else the TEXT/MTEXT nearest its tail, within a few character heights, gets the
    arrow point as its anchor."""
    for arrow, tail, handle in leaders:
        t = mtexts.get(handle) if handle else None
        if t is None:
            free = [t for t in texts if t.arrow is None and t.kind in ("TEXT", "MTEXT")]
            dist = [math.dist(tail, (t.x, t.y)) for t in free]
            best = min(range(len(free)), key=dist.__getitem__, default=None)
            if best is None or dist[best] > max(LEADER_TEXT_HEIGHTS * free[best].height, 3.0):
                continue
            t = free[best]
        if t.arrow is None:
            t.arrow, t.kind = arrow, "LEADER+" + t.kind
