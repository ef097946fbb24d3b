"""Constellation registration: which drawing hole is each hole in the photo (paper Fig. 1, 2.3).

The paper's Figure-1 failure: the arm lands a few mm off, the camera centre is nearer hole 2
than hole 1, and hole 2 is taken for the target. Picking "the detection nearest to where the
target should be" is exactly that failure, so identity is decided from the whole photo instead:
the detected constellation is registered to the drawing's predicted constellation by one rigid
2-D correction (translation + small rotation, scale fixed to 1; with ``max_scale`` also a bounded
scale and shear, the recovery when the rigid model is refused), and the mapping is refused when
another correction within the prior bound explains the photo (nearly) as well.

Method:

1. Hypotheses. For each rotation on a grid over +-max_rotation (fine enough that the grid error
   over the constellation's extent stays within one gate) and each (complete detection, drawing
   hole of the same size) pair, the translation that superimposes the pair. Translations beyond
   the hard prior bound are dropped. Every hypothesis is scored optimistically with a lenient
   gate (coarse score) and grouped by the mapping it implies.
2. Refinement, best coarse first (branch and bound: a group is refined only while its coarse
   score, an upper bound of its refined score, can still come within ``margin`` of the best
   refined score): one-to-one assignment (scipy's linear_sum_assignment) inside the gate, a
   weighted rigid least-squares fit (2-D Kabsch about the image centre), repeated.
3. Score of a refined hypothesis: each complete detection on a same-size drawing hole earns up
   to 1 (less as its residual approaches the gate); a complete detection on no hole costs
   ``spurious_penalty``; one on a hole of another size costs ``size_conflict_penalty``; a drawing
   hole that lands wholly inside the frame with no detection costs ``missing_penalty`` (holes can
   be occluded or missing, so this is not fatal); a border-cut detection earns a little when it
   matches and costs nothing when it does not (its centre and size are not trusted).
4. Decision: the best hypothesis is accepted unless a *distinct* hypothesis (one that maps some
   detection to a different hole, or shares no mapping) scores within ``margin`` of it, fewer
   than ``min_matched`` complete holes match, or a complete hole sits on a drawing hole of
   another size (a wrong drawing, a wrong size call or a wrong registration: never guess).

The prior is used only as a hard bound, never as a preference: ranking hypotheses by how close
they are to where the arm thinks it is would reintroduce the Figure-1 failure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from models.screw_sizes import SCREW_SIZES

from .registration_fit import _apply, _distinct, _inside, _refine, _rot, _scale_of

_NO_SIZE = -1


@dataclass
class Registration:
    """The result of ``register_constellation``.

    ``mapping[i]`` is the drawing hole id of detection i (None: spurious, border-cut without a
    partner, or everything when refused). The correction maps the caller's predicted pixel
    positions to where the holes really are: p' = R(theta) (p - centre) + centre + translation.
    """
    mapping: list
    refused: bool
    reason: str
    rotation_rad: float = 0.0
    translation_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    scale: float = 1.0                      # image scale over the prediction's (1: fixed, ``max_scale`` 0)
    deformation: np.ndarray | None = None   # 2 x 2 K, p' = R K (p - c) + c + t (None: K = scale x I)
    centre_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    residuals_px: np.ndarray = field(default_factory=lambda: np.zeros(0))   # per detection, NaN if unmatched
    rms_px: float = float("nan")
    score: float = float("-inf")
    second_score: float = float("-inf")     # best distinct alternative; -inf if none within the bound
    n_matched: int = 0                      # all matched detections
    n_matched_complete: int = 0
    missing_ids: list = field(default_factory=list)     # drawing holes wholly in frame, not detected
    unmatched_detections: list = field(default_factory=list)
    size_conflicts: int = 0
    n_hypotheses: int = 0
    n_refined: int = 0
    second_translation_px: np.ndarray | None = None
    second_rotation_rad: float | None = None
    proposed_mapping: list = field(default_factory=list)  # the best hypothesis even when refused

    @property
    def margin(self) -> float:
        """Best minus second-best distinct score (inf when there is no alternative)."""
        return float(self.score - self.second_score)

    @property
    def ratio(self) -> float:
        """Second-best distinct score over the best (0: unique, near 1: ambiguous)."""
        if not np.isfinite(self.second_score) or self.score <= 0:
            return 0.0 if not np.isfinite(self.second_score) else float("nan")
        return float(max(self.second_score, 0.0) / self.score)

    def detection_for(self, hole_id) -> int | None:
        """Index of the detection mapped to ``hole_id`` (None if unmatched or refused)."""
        if self.refused:
            return None
        for i, h in enumerate(self.mapping):
            if h == hole_id:
                return i
        return None

    def correct(self, predicted_px) -> np.ndarray:
        """Apply the correction to predicted pixel positions (N x 2, row/col)."""
        p = np.asarray(predicted_px, dtype=float).reshape(-1, 2)
        return _apply(p, self.rotation_rad, self.translation_px, self.centre_px,
                      self.scale if self.deformation is None else self.deformation)

    def to_json(self) -> dict:
        f = lambda v: None if v is None or not np.isfinite(v) else round(float(v), 4)
        return {
            "refused": self.refused, "reason": self.reason, "mapping": list(self.mapping),
            "rotation_deg": f(math.degrees(self.rotation_rad)),
            "translation_px": [f(v) for v in self.translation_px], "scale": f(self.scale), "rms_px": f(self.rms_px),
            "score": f(self.score), "second_score": f(self.second_score), "margin": f(self.margin),
            "n_matched": self.n_matched, "n_matched_complete": self.n_matched_complete,
            "missing_ids": list(self.missing_ids), "size_conflicts": self.size_conflicts,
            **({} if self.deformation is None else {"deformation": [[f(v) for v in row] for row in self.deformation]}),
        }


@dataclass(frozen=True)
class TargetCheck:
    ok: bool
    detection_index: int | None
    reason: str
    complete: bool = False
    offset_from_centre_px: np.ndarray | None = None   # target detection minus image centre (row, col)


def _size_codes(sizes, table):
    out = np.empty(len(sizes), dtype=int)
    for k, s in enumerate(sizes):
        if s is None:
            out[k] = _NO_SIZE
        else:
            out[k] = table.setdefault(str(s).strip().upper(), len(table))
    return out


def _det_centre(d):
    """The rim centre when measured (it lies in the plate face, like the drawing), else the bore's."""
    r, c = getattr(d, "countersink_row_px", float("nan")), getattr(d, "countersink_col_px", float("nan"))
    if r is not None and c is not None and np.isfinite(r) and np.isfinite(c):
        return (float(r), float(c)), True
    return (float(d.row_px), float(d.col_px)), False


def register_constellation(detections, drawing, predicted_px, mm_per_px, image_shape, *,
                           max_offset_mm: float = 7.5, max_rotation_deg: float = 2.5,
                           gate_mm: float = 0.35, margin: float = 2.0, min_matched: int = 1, min_score: float = 0.5,
                           spurious_penalty: float = 0.5, missing_penalty: float = 0.5,
                           size_conflict_penalty: float = 1.0, incomplete_weight: float = 0.3,
                           max_size_conflicts: int = 0, max_scale: float = 0.0) -> Registration:
    """Map the holes detected in one photo to drawing holes with one rigid 2-D correction.

    detections: DetectedHole-likes (row_px, col_px, size, complete; countersink_row_px/col_px
        used when finite). Border-cut (``complete=False``) holes only support a hypothesis.
    drawing: the drawing holes that could be in view (objects with ``.id`` and ``.size``, e.g.
        ``models.panel.Hole``; ``.countersink_mm`` used when present). Pass every hole whose
        predicted position may fall in the frame under the prior bound (the whole panel is fine):
        a hole left out looks like an empty spot to this function.
    predicted_px: N x 2 (row, col) predicted pixel positions of ``drawing`` from the caller's
        pose estimate and the pixel<->mm affine.
    mm_per_px: image scale at the plate face; image_shape: (rows, cols).
    max_offset_mm: hard bound on the prediction's translation error at the image centre (arm
        absolute error + framing + plate placement); max_rotation_deg: bound on its rotation.
    gate_mm: how far a complete detection may lie from its corrected drawing hole (detection
        noise + affine scale error + residual parallax); well below half the closest hole pitch.
    margin: the best hypothesis must beat every distinct one by this score: about two holes'
        worth, so that up to three undetected holes (``missing_penalty`` each) cannot make a
        shifted lattice win.
    min_score: the net evidence (matches minus penalties) the accepted mapping needs.
    max_scale: bound on the prediction's linear error (0: fixed, the rigid model, the default).
        The prediction's pixel<->mm affine was measured at the nine-point stop through the
        nominal kinematics; at 6-8 mm of arm error it is off by 1-4 % of scale and 1-2 % of
        shear, and a camera standing a few mm higher or lower elsewhere sees the constellation
        1-3 % larger or smaller: the holes at the frame's edge then lie beyond the gate. With a
        bound the scale is a third grid of hypotheses; the refinement fits scale and rotation
        from three matched holes and the full linear map K (p' = R K (p - c) + c + t, each
        entry of K - I within the bound) from four (``Registration.scale``, ``.deformation``).
        Then at least three complete holes must match: two holes fit any scale exactly, which
        leaves them no evidence to check the mapping by (docs/registration.md, "Scale error").
    """
    H, W = int(image_shape[0]), int(image_shape[1])
    centre = np.array([(H - 1) / 2.0, (W - 1) / 2.0])
    n = len(detections)
    ids = [h.id for h in drawing]
    M = np.asarray(predicted_px, dtype=float).reshape(-1, 2)
    if len(M) != len(ids):
        raise ValueError(f"predicted_px has {len(M)} rows for {len(ids)} drawing holes")
    table: dict = {}
    msize = _size_codes([h.size for h in drawing], table)
    dsize = _size_codes([d.size for d in detections], table)
    cs_mm = np.array([getattr(h, "countersink_mm", None) or SCREW_SIZES[str(h.size).strip().upper()].countersink_mm
                      for h in drawing], dtype=float)
    m_rad = 0.5 * cs_mm / mm_per_px
    gate = gate_mm / mm_per_px
    bound = max_offset_mm / mm_per_px
    tmax = math.radians(max_rotation_deg)
    empty = Registration(mapping=[None] * n, refused=True, reason="", centre_px=centre,
                         residuals_px=np.full(n, np.nan), proposed_mapping=[None] * n)

    if n == 0:
        empty.reason = "no holes detected"
        return empty
    D = np.empty((n, 2))
    has_rim = np.zeros(n, bool)
    for i, d in enumerate(detections):
        D[i], has_rim[i] = _det_centre(d)
    complete = np.array([bool(d.complete) for d in detections])
    if not complete.any():
        empty.reason = "no complete hole in the photo (all cut by the border)"
        return empty
    # Per-detection trust: weight of its evidence and its gate (bore-only centres carry parallax,
    # border-cut centres are unreliable).
    w = np.where(complete, np.where(has_rim, 1.0, 0.8), incomplete_weight)
    g = np.where(complete, np.where(has_rim, 1.0, 2.0), 3.0) * gate

    # Drawing holes that can reach the frame under the bound.
    r_from_c = np.hypot(*(M - centre).T)
    smax = max(0.0, float(max_scale))
    reach = bound + (tmax + smax) * r_from_c + m_rad + 3 * gate
    keep = ((M[:, 0] >= -reach) & (M[:, 0] <= H - 1 + reach) & (M[:, 1] >= -reach) & (M[:, 1] <= W - 1 + reach))
    kidx = np.flatnonzero(keep)
    if len(kidx) == 0:
        empty.reason = "no drawing hole can be in view within the prior bound"
        return empty
    Mk, msk, mrk = M[kidx], msize[kidx], m_rad[kidx]
    m = len(kidx)
    # Same-size compatibility (a detection without a size is compatible with any hole).
    compat = (dsize[:, None] == msk[None, :]) | (dsize[:, None] == _NO_SIZE)

    # ---- 1. hypotheses on a rotation grid ------------------------------------------------
    Dc = D[complete]
    extent = float(np.max(np.hypot(*(Dc[:, None] - Dc[None]).transpose(2, 0, 1)))) if len(Dc) > 1 else 0.0
    extent = max(extent, 1.0)
    n_theta = 1 if tmax == 0 else max(3, 2 * int(math.ceil(tmax / (2 * gate / extent))) + 1)
    thetas = np.linspace(-tmax, tmax, n_theta) if n_theta > 1 else np.zeros(1)
    step = thetas[1] - thetas[0] if n_theta > 1 else 0.0
    n_scale = 1 if smax == 0 else max(3, 2 * int(math.ceil(smax / (2 * gate / extent))) + 1)
    scales = np.linspace(1.0 - smax, 1.0 + smax, n_scale) if n_scale > 1 else np.ones(1)
    s_step = scales[1] - scales[0] if n_scale > 1 else 0.0
    cgate = g + 0.5 * (step + s_step) * extent + 0.5 * gate   # lenient gate of the coarse stage
    Mrel = Mk - centre
    ci = np.flatnonzero(complete)
    pi, pj = np.nonzero(compat[ci])
    pi = ci[pi]
    K = min(3, m)          # countersinks never overlap, so a gate holds one hole; 3 is ample
    g_max = float(cgate.max())
    HT, HTt, HS, coarse, nearest = [], [], [], [], []
    for th, sc_ in ((th, sc_) for sc_ in scales for th in thetas):
        Mth = sc_ * Mrel @ _rot(th).T + centre
        t = D[pi] - Mth[pj]
        ok = np.hypot(t[:, 0], t[:, 1]) <= bound + gate
        if not ok.any():
            continue
        T = np.unique(np.round(t[ok] / gate).astype(np.int64), axis=0) * gate     # (nk, 2)
        nk = len(T)
        # coarse (optimistic) score of each translation: detections near a compatible hole
        dd, jj = cKDTree(Mth).query((D[None] - T[:, None]).reshape(-1, 2), k=K, distance_upper_bound=g_max)
        dd, jj = dd.reshape(nk, n, K), jj.reshape(nk, n, K)
        jc = np.minimum(jj, m - 1)
        near = (dd <= cgate[None, :, None]) & compat[np.arange(n)[None, :, None], jc] & (jj < m)
        first = np.argmax(near, axis=2)
        hit_det = near.any(axis=2)                                        # (nk, n)
        near_j = np.where(hit_det, np.take_along_axis(jc, first[..., None], 2)[..., 0], -1)
        hole_hit = np.zeros((nk, m + 1), bool)
        hole_hit[np.repeat(np.arange(nk), n), np.where(near_j >= 0, near_j, m).ravel()] = True
        inside_c = _inside(Mth[None] + T[:, None], mrk + 2 * gate, H, W)   # optimistic: stricter "inside"
        sc = (np.where(hit_det, w, 0.0) - np.where(~hit_det & complete, spurious_penalty * w, 0.0)).sum(1)
        sc -= missing_penalty * (inside_c & ~hole_hit[:, :m]).sum(1)
        HT.append(np.full(nk, th)); HTt.append(T); HS.append(np.full(nk, sc_)); coarse.append(sc)
        nearest.append(near_j)
    if not HT:
        empty.reason = "no drawing hole of a detected size within the prior bound"
        return empty
    HT, HTt, HS, coarse, nearest = map(np.concatenate, (HT, HTt, HS, coarse, nearest))
    nh = len(HT)
    # Group by implied mapping (complete detections only); keep the best of each group.
    order = np.lexsort((np.abs(HS - 1.0), np.abs(HT), -coarse))
    groups: dict = {}
    for h in order:
        key = nearest[h, complete].tobytes()
        if key not in groups:
            groups[key] = h
    reps = sorted(groups.values(), key=lambda h: (-coarse[h], abs(HT[h]), abs(HS[h] - 1.0)))

    # ---- 2./3. refine and score, branch and bound -----------------------------------------
    ctx = (D, Mk, msk, mrk, compat, complete, w, g, centre, H, W, gate,
           spurious_penalty, missing_penalty, size_conflict_penalty, cgate)
    refined = []
    best_fine = -np.inf
    for h in reps:
        if coarse[h] < best_fine - margin - 1e-9:
            break
        r = _refine(HT[h], HTt[h], ctx, bound, tmax, scale=HS[h], smax=smax)
        if r is None:
            continue
        refined.append(r)
        best_fine = max(best_fine, r["score"])
    if not refined:
        empty.reason = "no consistent correction within the prior bound"
        empty.n_hypotheses = nh
        return empty
    refined.sort(key=lambda r: (-r["score"], abs(r["theta"]), abs(_scale_of(r["scale"]) - 1.0)))
    best = refined[0]
    second = None
    for r in refined[1:]:
        if _distinct(best["assign"], r["assign"], complete):
            second = r
            break

    assign = best["assign"]
    mapping = [ids[kidx[j]] if j >= 0 else None for j in assign]
    res = Registration(
        mapping=mapping, refused=False, reason="ok", rotation_rad=float(best["theta"]),
        translation_px=best["t"].copy(), scale=_scale_of(best["scale"]),
        deformation=None if np.ndim(best["scale"]) == 0 else np.asarray(best["scale"], float).copy(),
        centre_px=centre, residuals_px=best["resid"],
        rms_px=float(np.sqrt(np.nanmean(best["resid"][complete & (assign >= 0)] ** 2)))
        if np.any(complete & (assign >= 0)) else float("nan"),
        score=float(best["score"]), second_score=float(second["score"]) if second else float("-inf"),
        n_matched=int((assign >= 0).sum()), n_matched_complete=int((complete & (assign >= 0)).sum()),
        missing_ids=[ids[kidx[j]] for j in best["missing"]],
        unmatched_detections=[int(i) for i in np.flatnonzero(assign < 0)],
        size_conflicts=int(best["conflicts"]), n_hypotheses=nh, n_refined=len(refined),
        second_translation_px=second["t"].copy() if second else None,
        second_rotation_rad=float(second["theta"]) if second else None, proposed_mapping=list(mapping))
    reason = None
    need = max(min_matched, 3) if smax > 0 else min_matched
    if res.n_matched_complete < need:
        reason = f"too few matched holes ({res.n_matched_complete} complete < {need})"
    elif res.score < min_score:
        reason = (f"weak evidence: score {res.score:.2f} < {min_score} ({res.n_matched_complete} matched, "
                  f"{len(res.missing_ids)} missing, {len(res.unmatched_detections)} unmatched)")
    elif res.size_conflicts > max_size_conflicts:
        reason = f"size conflict: {res.size_conflicts} complete hole(s) lie on drawing holes of another size"
    elif second is not None and res.margin < margin:
        dt = np.asarray(second["t"]) - best["t"]
        reason = (f"ambiguous: a correction {np.hypot(*dt) * mm_per_px:.2f} mm away explains the photo "
                  f"about as well (score {second['score']:.2f} vs {best['score']:.2f}, margin < {margin})")
    if reason is not None:
        res.refused, res.reason = True, reason
        res.mapping = [None] * n
    return res


def target_identity_check(result: Registration, target_id, detections, image_centre_px,
                          chosen_index: int | None = None) -> TargetCheck:
    """Confirm which detection is ``target_id`` before servoing on it.

    The target is the detection the registration mapped to ``target_id``, never "the hole nearest
    the image centre". If the caller has chosen a detection (``chosen_index``, e.g. the one the
    servo is tracking), it must be that one. A border-cut target is not ok (its centre is not
    trustworthy): re-centre and photograph again.
    """
    if result.refused:
        return TargetCheck(False, None, f"registration refused: {result.reason}")
    k = result.detection_for(target_id)
    if k is None:
        why = "predicted in frame but not detected (occluded or missing)" if target_id in result.missing_ids \
            else "not matched in this photo (out of view or not detected)"
        return TargetCheck(False, None, f"target {target_id}: {why}")
    d = detections[k]
    off = np.array([d.row_px, d.col_px], float) - np.asarray(image_centre_px, float)
    if chosen_index is not None and chosen_index != k:
        other = result.mapping[chosen_index] if 0 <= chosen_index < len(result.mapping) else None
        return TargetCheck(False, k, f"the chosen detection {chosen_index} is {other or 'no drawing hole'}, "
                           f"not the target {target_id} (detection {k})", bool(d.complete), off)
    if not d.complete:
        return TargetCheck(False, k, f"target {target_id} is cut by the border: re-centre", False, off)
    return TargetCheck(True, k, "ok", True, off)
