"""What ``quality fit`` checks in the teaching runs themselves, and the taught release.

Why: the accept region is only as honest as the runs it was taught from.

* Exact copies (``distinct_curves``): 40 copies of one good run gave "expected false rejects
  0.0 %" and a region no other good run fitted (every real good run rejected). Each distinct
  curve counts once; too few distinct runs are refused.
* Two screw sizes among the good runs (``torque_clusters``): 20 good runs plus 20 with three times
  the torque taught one 1.4-4.5 Nm shut-off window that let over-torque NOKs through. ``fit`` says
  so: one templates file per screw type.
* The release (``release_record``, ``released``): every real CS351 run falls to <= 10 % of its
  peak after the shut-off; a trace cut at its peak (a truncated export) was judged ok. Whether
  the taught good runs release is recorded at fit; a run that does not, judged against runs that
  all did, is ``unknown``. Controllers whose exports end at the shut-off teach runs that do not
  release, and the test is then off. Files written before this record: no test (as before).
"""
from __future__ import annotations

import numpy as np

from models.errors import InputError

from .curve import Curve

# A run has released when its torque after the peak falls below this share of the peak.
RELEASE_FRAC = 0.5
# Fewest distinct good runs a fit with exact copies among them still accepts.
MIN_DISTINCT_GOOD = 3
# Two consecutive shut-off torques (sorted) this far apart, with at least MIN_CLUSTER runs on each
# side, are two screw types rather than one's scatter (the real CS351 good runs: 1.40-1.58 Nm).
CLUSTER_RATIO = 1.5
MIN_CLUSTER = 2
RELEASE_REASON = "the trace ends at its peak: no shut-off seen (the taught runs all release)"


def end_fraction(curve: Curve) -> float:
    """The lowest torque after the peak as a share of the peak (1.0: the trace ends at its peak).
    The curve is taken as oriented (``conformal.orient``)."""
    t = np.asarray(curve.torque_Nm, dtype=float)
    k = int(np.argmax(t))
    if t[k] <= 0:
        return 1.0
    return float(max(0.0, np.min(t[k:])) / t[k])


def release_record(good: list[Curve]) -> dict | None:
    """How far the taught good runs fall after their peak: the largest share of the peak any of
    them ends at (``largest_end_frac``), the limit the verdict tests against and how many runs."""
    if not good:
        return None
    fr = [end_fraction(c) for c in good]
    return {"largest_end_frac": float(round(max(fr), 6)), "limit_frac": RELEASE_FRAC, "n": len(fr)}


def released(curve: Curve, release: dict | None) -> bool:
    """False when every taught good run released (fell below the limit after its peak) and this
    oriented curve does not; True otherwise, and always for files without the record."""
    if not release:
        return True
    lim = float(release["limit_frac"])
    if float(release["largest_end_frac"]) >= lim:
        return True                 # some taught good run ends near its peak: exports that end at the shut-off
    return end_fraction(curve) < lim


def _key(c: Curve) -> bytes:
    a = np.ascontiguousarray(c.angle_deg, dtype=float)
    t = np.ascontiguousarray(c.torque_Nm, dtype=float)
    return a.size.to_bytes(8, "little") + a.tobytes() + t.tobytes()


def distinct_curves(curves: list[Curve], what: str = "teaching") -> tuple[list[Curve], list[str]]:
    """(each distinct curve once, in order; notes). Exact copies are the same angle and torque
    samples; the same curve under two labels is refused (it cannot be both)."""
    seen: dict[bytes, Curve] = {}
    out, dup = [], []
    for c in curves:
        k = _key(c)
        first = seen.get(k)
        if first is None:
            seen[k] = c
            out.append(c)
            continue
        if (first.label or "") != (c.label or ""):
            raise InputError(c.source or what, "label", f"the same curve as {first.source} but labelled {c.label!r}, "
                                                        f"not {first.label!r}: a run cannot be both")
        dup.append((c, first))
    notes = []
    if dup:
        c, first = dup[0]
        notes.append(f"note: {len(dup)} of the {len(curves)} {what} runs are exact copies of another (e.g. {c.source} "
                     f"= {first.source}); each distinct curve is taught and counted once ({len(out)} runs)")
    return out, notes


def check_distinct_good(n_given: int, n_distinct: int, source: str) -> None:
    if n_distinct < n_given and n_distinct < MIN_DISTINCT_GOOD:
        raise InputError(source, "input", f"{n_given} good runs but only {n_distinct} distinct curve(s): copies of one run "
                                          f"teach no scatter; give at least {MIN_DISTINCT_GOOD} distinct good runs")


def torque_clusters(good: list[Curve]) -> str | None:
    """A note when the good runs' shut-off torques fall in two groups far apart (a mix of screw
    types), else None."""
    pk = np.sort([float(np.max(c.torque_Nm)) for c in good])
    if pk.size < 2 * MIN_CLUSTER or pk[0] <= 0:
        return None
    ratio = pk[1:] / pk[:-1]
    cand = [i for i in range(MIN_CLUSTER - 1, pk.size - MIN_CLUSTER) if ratio[i] >= CLUSTER_RATIO]
    if not cand:
        return None
    i = max(cand, key=lambda j: ratio[j])
    return (f"note: the good runs' shut-off torques fall in two groups far apart ({i + 1} runs at "
            f"{pk[0]:.3g}-{pk[i]:.3g} Nm, {pk.size - i - 1} at {pk[i + 1]:.3g}-{pk[-1]:.3g} Nm): a mix of screw "
            f"types or programs teaches one window over both and lets a wrong torque through; teach one "
            f"templates file per screw type")


STEPLESS_NOTE = ("note: the good runs have no step column: a failure the controller judges by its steps (a stop "
                 "in its pre-tightening step, seen on real CS351 runs) looks like a whole tightening and cannot "
                 "be told from a good run by the curve alone (measured: 0-16 of 182 real NOK runs judged ok on "
                 "five draws of 40 good runs taught this way, 0 as JSON with steps); export the step column, or "
                 "teach from many more good runs")


def stepless_note(good) -> str | None:
    """The note above when no good teaching run carries a step column (a plain angle,torque
    export), else None."""
    if good and all(c.step is None for c in good):
        return STEPLESS_NOTE
    return None

