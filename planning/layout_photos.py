"""From chosen photo centres to photos: each hole to its nearest covering centre, each photo
re-centred on its own holes, and the Fig. 1 risk of every photo (landing tolerance, constellation
self-similarity)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Photo:
    """One sub-area: where the camera looks and the holes it is responsible for."""
    center_mm: tuple[float, float]
    hole_ids: tuple[str, ...]
    hole_index: tuple[int, ...]
    landing_tolerance_mm: float   # see constellation_ambiguity
    ambiguity: float              # 0 = unique constellation .. 1 = a shifted copy matches all holes
    ambiguity_shift_mm: float     # length of the worst shift (nan if none)


def assign_nearest(xy, a, b, centres):
    """Each hole goes to the covering photo whose centre is nearest (edge holes image worse).
    Only centres within hypot(a_i, b_i) can cover hole i: a KD-tree finds them, so memory stays
    linear in the holes."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    owner = np.full(len(xy), -1, dtype=int)
    if len(centres) == 0:
        if len(xy):
            raise RuntimeError("hole 0 is covered by no photo")
        return owner
    near = cKDTree(centres).query_ball_point(xy, r=np.hypot(a, b) + 1e-6)
    for i, ks in enumerate(near):
        if not ks:
            continue
        ks = np.asarray(ks, dtype=int)
        c = centres[ks]
        ok = (np.abs(c[:, 0] - xy[i, 0]) <= a[i] + 1e-7) & (np.abs(c[:, 1] - xy[i, 1]) <= b[i] + 1e-7)
        if ok.any():
            d = np.where(ok, np.hypot(c[:, 0] - xy[i, 0], c[:, 1] - xy[i, 1]), np.inf)
            j = np.flatnonzero(d == d.min())
            owner[i] = int(ks[j].min())          # ties: the lowest centre index, as argmin did
    if np.any(owner < 0):
        raise RuntimeError(f"hole {int(np.flatnonzero(owner < 0)[0])} is covered by no photo")
    return owner


def constellation_ambiguity(xy, sizes, members, fov_mm, center, match_tol_mm=1.0, max_shift_mm=None, tree=None):
    """Fig. 1 risk of one photo, as two numbers.

    * ``landing_tolerance_mm``: the largest camera landing error e for which the servo's rule
      "the hole nearest the image centre is the target" still picks the right hole for every
      hole of this photo: min over its holes of min(half the distance to the nearest other panel
      hole, the distance the hole can move before it leaves the field of view).
    * ``ambiguity``: self-similarity of the constellation. For every shift t (a difference
      p_j - p_i between a hole of the photo and any same-size panel hole with |t| <= max_shift,
      default min(W, H)/2), the fraction of the photo's holes that land within ``match_tol_mm``
      of a same-size hole after the shift. The maximum over t: 0 means no shifted copy of the
      pattern fits anything but itself, 1 means a position error of |t| would be invisible
      (a regular grid with pitch |t|). ``ambiguity_shift_mm`` is that |t|.
    """
    xy = np.asarray(xy, dtype=float)
    sizes = np.asarray(sizes)
    members = np.asarray(members, dtype=int)
    W, H = fov_mm
    if max_shift_mm is None:
        max_shift_mm = 0.5 * min(W, H)
    tree = cKDTree(xy) if tree is None else tree
    P = xy[members]
    if len(xy) > 1:
        dnn, _ = tree.query(P, k=2)
        half_nn = 0.5 * dnn[:, 1]
    else:
        half_nn = np.full(len(P), np.inf)
    in_view = np.minimum(W / 2 - np.abs(P[:, 0] - center[0]), H / 2 - np.abs(P[:, 1] - center[1]))
    landing = float(np.min(np.minimum(half_nn, in_view))) if len(P) else float("nan")
    if len(P) == 0:
        return landing, 0.0, float("nan")
    nb = tree.query_ball_point(P, r=max_shift_mm)
    shifts = []
    for i, js in enumerate(nb):
        js = [j for j in js if j != members[i] and sizes[j] == sizes[members[i]]]
        if js:
            shifts.append(xy[js] - P[i])
    if not shifts:
        return landing, 0.0, float("nan")
    T = np.unique(np.round(np.concatenate(shifts) / (0.5 * match_tol_mm)) * (0.5 * match_tol_mm), axis=0)
    Q = (P[None, :, :] + T[:, None, :]).reshape(-1, 2)
    dist, idx = tree.query(Q, k=1, distance_upper_bound=match_tol_mm)
    hit = np.isfinite(dist)
    idx = np.where(hit, idx, 0)
    hit &= sizes[idx] == np.tile(sizes[members], len(T))
    frac = hit.reshape(len(T), len(P)).mean(axis=1)
    # the worst shift; among equally bad ones the shortest (the smallest invisible error)
    norms = np.hypot(T[:, 0], T[:, 1])
    worst = np.flatnonzero(frac >= frac.max() - 1e-12)
    k = int(worst[np.argmin(norms[worst])])
    return landing, float(frac[k]), float(norms[k])


def _photos(panel_xy, sizes, ids, a, b, centres, fov_mm, match_tol_mm):
    owner = assign_nearest(panel_xy, a, b, centres)
    by_owner = np.argsort(owner, kind="stable")
    split = np.searchsorted(owner[by_owner], np.arange(len(centres) + 1))
    tree = cKDTree(panel_xy)
    photos = []
    x, y = panel_xy[:, 0], panel_xy[:, 1]
    for k, c in enumerate(centres):
        members = by_owner[split[k]:split[k + 1]]
        if members.size == 0:
            continue    # every hole is nearer another photo: this one is redundant
        # re-centre on the middle of its own holes, as far as they all stay covered
        lo_x, hi_x = np.max(x[members] - a[members]), np.min(x[members] + a[members])
        lo_y, hi_y = np.max(y[members] - b[members]), np.min(y[members] + b[members])
        mid = (0.5 * (x[members].min() + x[members].max()), 0.5 * (y[members].min() + y[members].max()))
        c = (float(np.clip(mid[0], lo_x, hi_x)), float(np.clip(mid[1], lo_y, hi_y)))
        land, amb, shift = constellation_ambiguity(panel_xy, sizes, members, fov_mm, c, match_tol_mm, tree=tree)
        photos.append(Photo((float(c[0]), float(c[1])), tuple(ids[i] for i in members),
                            tuple(int(i) for i in members), land, amb, shift))
    return photos
