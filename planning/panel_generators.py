"""Synthetic panels for tests and benchmarks: uniform, clustered and edge-heavy hole layouts.

Holes never overlap (countersinks keep ``gap_mm`` of material between them) and keep the plate's
edge clearance, so every generated panel passes ``models.panel.validate_panel``.
"""
from __future__ import annotations

import numpy as np

from models.panel import EDGE_CLEARANCE_MM, Hole, Panel, validate_panel
from models.screw_sizes import SCREW_SIZES

DEFAULT_SIZES = ("M2", "M2.5", "M3", "M4", "M5")


def _place(rng, n, width, height, sizes, propose, gap_mm, max_tries):
    """Rejection sampling with a spatial hash (cell = largest countersink + gap)."""
    cell = max(SCREW_SIZES[s].countersink_mm for s in sizes) + gap_mm
    buckets: dict[tuple[int, int], list[int]] = {}
    xy, rad, names = [], [], []
    tries = 0
    while len(xy) < n:
        tries += 1
        if tries > max_tries:
            raise ValueError(f"could only place {len(xy)} of {n} holes on {width} x {height} mm")
        size = sizes[rng.integers(len(sizes))]
        r = 0.5 * SCREW_SIZES[size].countersink_mm
        x, y = propose()
        lo = r + EDGE_CLEARANCE_MM
        if not (lo <= x <= width - lo and lo <= y <= height - lo):
            continue
        ci, cj = int(x // cell), int(y // cell)
        ok = True
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for k in buckets.get((ci + di, cj + dj), ()):
                    if np.hypot(xy[k][0] - x, xy[k][1] - y) - rad[k] - r < gap_mm:
                        ok = False
                        break
                if not ok:
                    break
            if not ok:
                break
        if not ok:
            continue
        buckets.setdefault((ci, cj), []).append(len(xy))
        xy.append((x, y))
        rad.append(r)
        names.append(size)
    return xy, names


def _panel(name, width, height, thickness, xy, names):
    holes = tuple(
        Hole(f"h{i:04d}", round(float(x), 3), round(float(y), 3), s, SCREW_SIZES[s].countersink_mm)
        for i, ((x, y), s) in enumerate(zip(xy, names))
    )
    return validate_panel(Panel(name, float(width), float(height), float(thickness), holes), name)


def uniform_panel(n, width_mm=500.0, height_mm=200.0, seed=0, sizes=DEFAULT_SIZES, gap_mm=1.0,
                  thickness_mm=5.0) -> Panel:
    """Holes uniformly at random over the plate."""
    rng = np.random.default_rng(seed)
    xy, names = _place(rng, n, width_mm, height_mm, sizes,
                       lambda: (rng.uniform(0, width_mm), rng.uniform(0, height_mm)), gap_mm, 200 * n + 1000)
    return _panel(f"uniform{n}_s{seed}", width_mm, height_mm, thickness_mm, xy, names)


def clustered_panel(n, width_mm=500.0, height_mm=200.0, seed=0, n_clusters=None, sigma_mm=15.0,
                    sizes=DEFAULT_SIZES, gap_mm=1.0, thickness_mm=5.0) -> Panel:
    """Holes in Gaussian clusters (connector footprints, PCB mounting groups)."""
    rng = np.random.default_rng(seed)
    k = n_clusters or max(2, n // 25)
    centres = np.column_stack([rng.uniform(0.1, 0.9, k) * width_mm, rng.uniform(0.1, 0.9, k) * height_mm])

    def propose():
        c = centres[rng.integers(k)]
        return tuple(c + rng.normal(0.0, sigma_mm, 2))

    xy, names = _place(rng, n, width_mm, height_mm, sizes, propose, gap_mm, 400 * n + 1000)
    return _panel(f"clustered{n}_s{seed}", width_mm, height_mm, thickness_mm, xy, names)


def edge_heavy_panel(n, width_mm=500.0, height_mm=200.0, seed=0, band_mm=12.0, edge_fraction=0.7,
                     sizes=DEFAULT_SIZES, gap_mm=1.0, thickness_mm=5.0) -> Panel:
    """Most holes in a band along the plate's border (cover screws), the rest uniform inside."""
    rng = np.random.default_rng(seed)

    def propose():
        if rng.random() < edge_fraction:
            side = rng.integers(4)
            t = rng.uniform(0, 1)
            u = rng.uniform(0, band_mm)
            if side == 0:
                return t * width_mm, u
            if side == 1:
                return t * width_mm, height_mm - u
            if side == 2:
                return u, t * height_mm
            return width_mm - u, t * height_mm
        return rng.uniform(0, width_mm), rng.uniform(0, height_mm)

    xy, names = _place(rng, n, width_mm, height_mm, sizes, propose, gap_mm, 400 * n + 1000)
    return _panel(f"edge{n}_s{seed}", width_mm, height_mm, thickness_mm, xy, names)


def grid_panel(nx, ny, pitch_mm=10.0, margin_mm=10.0, size="M3", thickness_mm=5.0) -> Panel:
    """A regular hole grid: the paper's Fig. 11 plate, and the worst case for ambiguity."""
    xy = [(margin_mm + i * pitch_mm, margin_mm + j * pitch_mm) for j in range(ny) for i in range(nx)]
    w = 2 * margin_mm + (nx - 1) * pitch_mm
    h = 2 * margin_mm + (ny - 1) * pitch_mm
    return _panel(f"grid{nx}x{ny}", w, h, thickness_mm, xy, [size] * len(xy))


GENERATORS = {"uniform": uniform_panel, "clustered": clustered_panel, "edge": edge_heavy_panel}
