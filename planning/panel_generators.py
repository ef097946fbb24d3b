"""Synthetic panels for tests and benchmarks: uniform, clustered and edge-heavy hole layouts.

Holes never overlap (countersinks keep ``gap_mm`` of material between them) and keep the plate's
edge clearance, so every generated panel passes ``models.panel.validate_panel``.
"""
from __future__ import annotations

import numpy as np

from models.panel import EDGE_CLEARANCE_MM, Hole, Panel, validate_panel
from models.screw_sizes import SCREW_SIZES

DEFAULT_SIZES = ("M2", "M2.5", "M3", "M4", "M5")


def _place(rng, n, width, height, sizes, propose, gap_mm, max_tries, fixed=((), ())):
    """Rejection sampling with a spatial hash (cell = largest countersink + gap); ``fixed``
    (xy, names) are holes already placed, which the new ones must clear too."""
    cell = max(SCREW_SIZES[s].countersink_mm for s in tuple(sizes) + tuple(fixed[1])) + gap_mm
    buckets: dict[tuple[int, int], list[int]] = {}
    xy, rad, names = [], [], []
    for (x, y), s in zip(*fixed):
        buckets.setdefault((int(x // cell), int(y // cell)), []).append(len(xy))
        xy.append((x, y))
        rad.append(0.5 * SCREW_SIZES[s].countersink_mm)
        names.append(s)
    n = n + len(xy)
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


def radar_panel(n, seed=0, sizes=("M2", "M2.5", "M3"), extra_fraction=0.04, edge_pitch_mm=30.0, margin_mm=20.0,
                gap_mm=1.0, thickness_mm=6.0) -> Panel:
    """A radar mounting plate with about ``n`` holes: a lattice of module footprints (T/R
    modules, each fastened by four screws at the corners of its footprint; footprint 14-30 x
    10-22 mm, 8-14 mm between modules, one screw size, all drawn from ``seed``), cover screws
    (M3) around the border every ``edge_pitch_mm``, and ``extra_fraction`` of the holes at
    random (brackets, connectors). The plate is sized to hold them, aspect about 3:2."""
    rng = np.random.default_rng(seed)
    w, h = round(rng.uniform(14, 30) * 2) / 2, round(rng.uniform(10, 22) * 2) / 2
    g = round(rng.uniform(8, 14) * 2) / 2
    size = sizes[rng.integers(len(sizes))]
    px, py = w + g, h + g
    n_extra = int(round(extra_fraction * n))
    m = max(1, (n - n_extra) // 4)
    for _ in range(3):                   # the border screws depend on the plate size
        cols = max(1, int(round(np.sqrt(m * 1.5 * py / px))))
        rows = int(np.ceil(m / cols))
        W, H = cols * px + 2 * margin_mm, rows * py + 2 * margin_mm
        n_edge = 2 * (int(W // edge_pitch_mm) + int(H // edge_pitch_mm))
        m = max(1, (n - n_extra - n_edge) // 4)
    cols = max(1, int(round(np.sqrt(m * 1.5 * py / px))))
    rows = int(np.ceil(m / cols))
    W, H = cols * px + 2 * margin_mm, rows * py + 2 * margin_mm
    xy, names = [], []
    for k in range(m):
        cx = margin_mm + (k % cols + 0.5) * px
        cy = margin_mm + (k // cols + 0.5) * py
        for sx in (-0.5, 0.5):
            for sy in (-0.5, 0.5):
                xy.append((cx + sx * w, cy + sy * h))
                names.append(size)
    inset = 6.0
    for x in np.arange(edge_pitch_mm / 2, W - inset, edge_pitch_mm)[: int(W // edge_pitch_mm)]:
        xy += [(float(x), inset), (float(x), H - inset)]
        names += ["M3", "M3"]
    for y in np.arange(edge_pitch_mm / 2, H - inset, edge_pitch_mm)[: int(H // edge_pitch_mm)]:
        xy += [(inset, float(y)), (W - inset, float(y))]
        names += ["M3", "M3"]
    n_extra = max(0, n - len(xy))
    extra, extra_names = _place(rng, n_extra, W, H, ("M2", "M3", "M4"),
                                lambda: (rng.uniform(0, W), rng.uniform(0, H)), gap_mm, 400 * n_extra + 1000,
                                fixed=(xy, names))
    return _panel(f"radar{n}_s{seed}", W, H, thickness_mm, extra, extra_names)


GENERATORS = {"uniform": uniform_panel, "clustered": clustered_panel, "edge": edge_heavy_panel}
