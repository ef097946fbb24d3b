"""Confidence intervals on success rates, shared by the sweep's figures (``cell.sweep_report``) and
the judgement's expected false-reject rate (``quality.expected_rejects``).

Why Wilson: rates near 0 or 1 from tens of trials, where the textbook normal interval
p +- z sqrt(p(1-p)/n) collapses to zero width; the Wilson score interval (Wilson 1927; Newcombe
1998, method 3) keeps its coverage there.
"""
from __future__ import annotations

import math

Z95 = 1.959963984540054       # the standard normal's 97.5 % quantile


def wilson_interval(k: int, n: int, z: float = Z95) -> list[float] | None:
    """Wilson score interval of k successes in n trials: [low, high], or None for n = 0."""
    if not n:
        return None
    if not (0 <= k <= n):
        raise ValueError(f"{k} successes out of {n}")
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    # exact ends: 0 successes has low 0, all successes high 1 (rounding would miss them by 1 ulp)
    return [0.0 if k == 0 else max(0.0, centre - half), 1.0 if k == n else min(1.0, centre + half)]
