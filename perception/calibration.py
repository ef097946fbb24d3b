"""Calibration maths of paper section 2.2: the three-point workpiece frame (Eqs. 1-4), the
nine-point pixel -> workpiece affine (Eqs. 5-7) and the camera displacement of Eq. 10.

Pure functions on measured numbers; the in-cell procedures that gather those numbers live in
``cell/``. Bad or degenerate input raises ``models.errors.InputError`` (source ``None``; the CLI
re-raises it with the file name), and degeneracy is reported as a condition number so the user
can see *how* degenerate the points are, not only that they are.

Conventions
-----------
* Pixels are (u, v) = (row, column), pixel (0, 0)'s centre at (0.0, 0.0), as in the paper's
  Table 1 (u = Row, v = Column).
* The nine-point matrix A (2x3) maps [u, v, 1] to (x, y) in mm, Eq. 6.
* In the paper's procedure the *camera* moves over a fixed marker and the recorded (x, y) is the
  flange position. A then maps "the pixel where the fixed marker appears" to "where the flange
  is", so moving the flange by A_lin @ (centre - pixel) brings whatever is at ``pixel`` to the
  image centre: that is exactly Eq. 10's sign, ``(u0/2 - u, v0/2 - v)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from models.errors import InputError

# Above this condition number the points are treated as collinear / coincident.
MAX_CONDITION = 1e4
# The robust outlier check needs this many points: at N = 5 the LMedS median residual is the
# 3rd smallest, which any exact 3-point fit makes zero, so it rejects a good point as readily as
# the bad one (measured on Table 1 subsets: 912 of 2520 planted outliers named right at N = 5,
# 177 good points rejected instead; at N = 6 none rejected wrongly, 35 of 2016 missed; N >= 7 all
# right). Below it the residuals are reported and nothing is rejected.
MIN_POINTS_OUTLIER_CHECK = 6
# A rejection must leave this many points, so that the refit still has redundancy (3 points fit
# an affine exactly: residual 0 whatever their errors).
MIN_POINTS_AFTER_REJECTION = 4


# --------------------------------------------------------------------------- three-point frame

def _as_points(points, name: str, ncols: int) -> np.ndarray:
    try:
        P = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as e:
        raise InputError(None, name, f"not numeric: {e}") from None
    if P.ndim != 2 or P.shape[1] != ncols:
        raise InputError(None, name, f"expected an (N, {ncols}) array, got shape {P.shape}")
    bad = np.argwhere(~np.isfinite(P))
    if bad.size:
        i, j = bad[0]
        raise InputError(None, name, f"row {i} column {j} is not finite ({P[i, j]})")
    return P


def _check_duplicates(P: np.ndarray, name: str) -> None:
    _, first, counts = np.unique(P, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = [int(i) for i in np.flatnonzero(np.all(P == P[first[counts > 1][0]], axis=1))]
        raise InputError(None, name, f"duplicate points at rows {dup}")


def _condition(M: np.ndarray) -> float:
    s = np.linalg.svd(M, compute_uv=False)
    return math.inf if s[-1] <= s[0] * 1e-15 else float(s[0] / s[-1])


def _frame(origin, x_dir, z_dir):
    from pydrake.math import RigidTransform, RotationMatrix

    x = x_dir / np.linalg.norm(x_dir)
    z = z_dir - x * (z_dir @ x)        # exact for three points; cleans round-off for LSQ
    z /= np.linalg.norm(z)
    y = np.cross(z, x)                 # Eq. 3: Y = Z x X (unit, since Z is unit and orthogonal to X)
    R = np.column_stack([x, y, z])     # Eq. 4
    return RigidTransform(RotationMatrix(R), np.asarray(origin, dtype=float))


def three_point_frame(a, b, c, max_condition: float = MAX_CONDITION):
    """{F} in {B} from three surface points (Eqs. 1-4): origin a, X along ab, Z = ab x ac.

    Raises InputError when a, b, c are collinear or near-coincident, naming the condition
    number of [ab, ac] (the ratio of its singular values: 1 for an isosceles right angle,
    infinite when the points are collinear or two coincide).
    """
    P = _as_points([a, b, c], "points", 3)
    a, b, c = P
    ab, ac = b - a, c - a                       # Eq. 1
    cond = _condition(np.column_stack([ab, ac]))
    if not cond <= max_condition:
        raise InputError(None, "points", f"a, b, c are collinear or near-coincident: condition "
                                         f"number of [ab, ac] is {cond:.3g} (limit {max_condition:.3g})")
    return _frame(a, ab, np.cross(ab, ac))      # Eq. 2


def three_point_frame_lsq(points, n_edge: int = 2, max_condition: float = MAX_CONDITION):
    """{F} in {B} from N >= 3 surface points: least-squares plane plus edge direction.

    ``points[0]`` is a (the origin) and ``points[:n_edge]`` lie along the X edge, in order from a;
    every point lies on the working plane. Z is the plane normal (SVD of the centred points),
    signed like ab x ac of the three-point method so both agree exactly for N = 3; X is the
    edge line (least squares through the edge points) projected into the plane; the origin is
    a projected onto the plane (and onto the edge line). Raises InputError when the points do not
    span a plane or the edge, naming the condition number.
    """
    P = _as_points(points, "points", 3)
    n = len(P)
    if n < 3:
        raise InputError(None, "points", f"need at least 3 points, got {n}")
    if not 2 <= n_edge <= n - 1:
        raise InputError(None, "n_edge", f"must be 2..{n - 1}, got {n_edge}")
    _check_duplicates(P, "points")
    centroid = P.mean(axis=0)
    _, s, Vt = np.linalg.svd(P - centroid)
    cond = math.inf if s[1] <= s[0] * 1e-15 else float(s[0] / s[1])
    if not cond <= max_condition:
        raise InputError(None, "points", f"points are collinear or near-coincident: condition "
                                         f"number of the plane fit is {cond:.3g} (limit {max_condition:.3g})")
    normal = Vt[2]
    edge = P[:n_edge]
    if n_edge == 2:
        x_dir = edge[1] - edge[0]
    else:
        _, _, Ve = np.linalg.svd(edge - edge.mean(axis=0))
        x_dir = Ve[0] * np.sign(Ve[0] @ (edge[-1] - edge[0]))
    x_dir = x_dir - normal * (x_dir @ normal)
    c = P[n_edge]                               # first off-edge point, plays c of Eq. 1
    if normal @ np.cross(x_dir, c - P[0]) < 0:
        normal = -normal
    origin = P[0] - normal * ((P[0] - centroid) @ normal)
    if n_edge > 2:
        e0 = edge.mean(axis=0) - normal * ((edge.mean(axis=0) - centroid) @ normal)
        xu = x_dir / np.linalg.norm(x_dir)
        origin = e0 + xu * ((origin - e0) @ xu)
    return _frame(origin, x_dir, normal)


LINE_TOLERANCE_MM = 5.0   # a probe point farther than this off its line is a probing mistake, not arm error


def check_probe_lines(points, X_BF, n_edge: int = 2, nominal_F=None, tol_mm: float = LINE_TOLERANCE_MM,
                      names=None, face_normal_B=(0.0, 0.0, 1.0)) -> dict:
    """Refuse probe points that do not lie on the lines they are meant for.

    ``points`` are the measured points in {B} (mm), ``X_BF`` the frame fitted to them (mm),
    rows ``[:n_edge]`` meant for the X edge line (a, b, ...), the rest for the plane. Checked:
    every point on the fitted plane, every edge point on the edge line, and -- when
    ``nominal_F`` gives where each point was meant to be in {F} (mm) -- each point's signed
    offset from the a-b line equal to the drawing's (c on the far side, or on the wrong edge,
    flips or skews the frame). With three points and no nominal positions the in-plane geometry
    is exact and cannot be checked. ``face_normal_B`` is the side the working face looks to
    (the robot probes it from there): a frame whose Z points away from it is flipped -- b on the
    wrong edge, or a and b swapped, puts c on the wrong side of the a-b line. Pass None to skip.
    Returns the residuals (mm); raises InputError past ``tol_mm``.
    """
    P = _as_points(points, "points", 3)
    names = names or (["a", "b", "c"] if len(P) == 3 else [f"row {i}" for i in range(len(P))])
    R = X_BF.rotation().matrix()
    local = (P - X_BF.translation()) @ R      # {F} coordinates, mm
    out = {"plane_mm": local[:, 2].tolist(), "edge_line_mm": local[:n_edge, 1].tolist()}
    if face_normal_B is not None and np.linalg.norm(face_normal_B) > 0:
        up = np.asarray(face_normal_B, float) / np.linalg.norm(face_normal_B)
        cos = float(R[:, 2] @ up)
        if cos < 0:
            c = names[min(n_edge, len(P) - 1)]
            raise InputError(None, f"points ({c})",
                             f"the frame comes out flipped (Z_F points {math.degrees(math.acos(max(-1.0, cos))):.0f} deg "
                             "away from the working face's normal): b is not on the a-b edge line as meant "
                             f"(wrong edge?) or a and b are swapped, so {c} lies on the wrong side of the a-b line")
    worst = int(np.argmax(np.abs(local[:, 2])))
    if abs(local[worst, 2]) > tol_mm:
        raise InputError(None, f"points ({names[worst]})",
                         f"the points are not on one plane: {names[worst]} is {abs(local[worst, 2]):.2f} mm off "
                         f"the fitted plane (tolerance {tol_mm:g} mm)")
    worst = int(np.argmax(np.abs(local[:n_edge, 1])))
    if abs(local[worst, 1]) > tol_mm:
        raise InputError(None, f"points ({', '.join(names[:n_edge])})",
                         f"the edge points are not on one line: up to {abs(local[worst, 1]):.2f} mm off the edge "
                         f"line fitted through them ({names[worst]}; tolerance {tol_mm:g} mm)")
    if nominal_F is not None:
        N = _as_points(nominal_F, "nominal", 2)
        e = N[min(n_edge, len(N)) - 1] - N[0]
        if np.linalg.norm(e) <= 0:
            raise InputError(None, "nominal", "the first two nominal points coincide")
        e = e / np.linalg.norm(e)
        off_nom = (N[:, 0] - N[0, 0]) * -e[1] + (N[:, 1] - N[0, 1]) * e[0]    # signed, left of a->b
        off = local[:, 1] - local[0, 1]
        out["nominal_offset_mm"] = (off - off_nom).tolist()
        for i in range(n_edge, len(P)):
            d = off[i] - off_nom[i]
            if abs(d) > tol_mm:
                side = " (on the other side of the a-b line: the frame would flip)" \
                    if off[i] * off_nom[i] < 0 else ""
                raise InputError(None, f"points ({names[i]})",
                                 f"lies {off[i]:.2f} mm from the a-b edge line, its drawing position {off_nom[i]:.2f} mm: "
                                 f"{abs(d):.2f} mm off the line it is meant for (tolerance {tol_mm:g} mm){side}")
    return out


# --------------------------------------------------------------------------- nine-point affine

@dataclass(frozen=True)
class AffineDecomposition:
    """Eq. 5's factors: H = T(tx, ty) . R(rotation) . Shear(shear) . S(scale_x, scale_y)."""
    scale_x: float
    scale_y: float
    rotation_deg: float
    shear_deg: float
    tx_mm: float
    ty_mm: float

    def as_dict(self) -> dict:
        return {k: float(getattr(self, k)) for k in
                ("scale_x", "scale_y", "rotation_deg", "shear_deg", "tx_mm", "ty_mm")}


@dataclass(frozen=True)
class AffineCalibration:
    """Result of ``nine_point_affine``. ``matrix`` is the calibration to use: the Eq. 7
    least-squares fit without the points the robust cross-check rejects (``outliers``); with no
    outliers it is the fit on all points. ``rms_mm``/``max_mm`` are its residuals on the points it
    was fitted to; ``residuals_mm`` has every point's residual under it (an outlier shows large).
    The ``all_points_*`` fields are the fit that includes the outliers, kept so both can be shown."""
    matrix: np.ndarray              # 2x3, without outliers
    residuals_mm: np.ndarray        # per point (all rows), |A [u v 1] - (x, y)| under ``matrix``
    rms_mm: float                   # over the inliers
    max_mm: float                   # over the inliers
    decomposition: AffineDecomposition
    outliers: list[int]
    inlier_matrix: np.ndarray       # == matrix (the older name)
    condition_number: float
    outlier_threshold_mm: float | None
    robust_matrix: np.ndarray | None = field(default=None)   # cv2 LMedS model, for reference
    all_points_matrix: np.ndarray | None = field(default=None)
    all_points_residuals_mm: np.ndarray | None = field(default=None)
    all_points_rms_mm: float | None = field(default=None)
    all_points_max_mm: float | None = field(default=None)
    warnings: tuple = field(default=())       # plain sentences: what the residuals cannot tell
    outliers_checked: bool = field(default=True)

    def to_json(self) -> dict:
        return {
            "matrix": self.matrix.tolist(),
            "rms_mm": float(self.rms_mm),
            "max_mm": float(self.max_mm),
            "residuals_mm": [float(r) for r in self.residuals_mm],
            "decomposition": self.decomposition.as_dict(),
            "outliers": list(self.outliers),
            "inlier_matrix": self.inlier_matrix.tolist(),
            "condition_number": float(self.condition_number),
            "outlier_threshold_mm": self.outlier_threshold_mm,
            "all_points": {
                "matrix": self.all_points_matrix.tolist(),
                "residuals_mm": [float(r) for r in self.all_points_residuals_mm],
                "rms_mm": float(self.all_points_rms_mm), "max_mm": float(self.all_points_max_mm),
            } if self.all_points_matrix is not None else None,
            "outliers_checked": bool(self.outliers_checked),
            "warnings": list(self.warnings),
        }


def decompose_affine(matrix) -> AffineDecomposition:
    """Split a 2x3 affine into Eq. 5's terms.

    The linear part is R(a) @ [[1, -sin t], [0, cos t]] @ diag(Sx, Sy) = R(a) @ U with U upper
    triangular, i.e. a QR factorisation: Sx = |first column|, a = its angle, and U's second column
    gives Sy and the shear t. A mirrored mapping (det < 0) shows as Sy < 0.
    """
    A = np.asarray(matrix, dtype=float)
    M = A[:, :2]
    sx = float(np.hypot(M[0, 0], M[1, 0]))
    alpha = math.atan2(M[1, 0], M[0, 0])
    c, s = math.cos(alpha), math.sin(alpha)
    u12 = c * M[0, 1] + s * M[1, 1]          # R(-a) @ second column
    u22 = -s * M[0, 1] + c * M[1, 1]
    sy = math.copysign(math.hypot(u12, u22), u22)
    theta = math.atan2(-u12 / sy, u22 / sy)
    return AffineDecomposition(sx, sy, math.degrees(alpha), math.degrees(theta),
                               float(A[0, 2]), float(A[1, 2]))


def compose_affine(scale_x, scale_y, rotation_deg, shear_deg, tx_mm, ty_mm) -> np.ndarray:
    """Eq. 5 as written: the 2x3 matrix T . R . Shear . S (inverse of ``decompose_affine``)."""
    a, t = math.radians(rotation_deg), math.radians(shear_deg)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    Sh = np.array([[1.0, -math.sin(t)], [0.0, math.cos(t)]])
    M = R @ Sh @ np.diag([scale_x, scale_y])
    return np.column_stack([M, [tx_mm, ty_mm]])


def _lsq_affine(uv: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Eq. 7: minimise sum |(x, y) - A [u v 1]|^2; the two rows decouple into two linear LSQ."""
    D = np.column_stack([uv, np.ones(len(uv))])
    sol, *_ = np.linalg.lstsq(D, xy, rcond=None)
    return sol.T


def apply_affine(matrix, pixels) -> np.ndarray:
    A = np.asarray(matrix, dtype=float)
    uv = np.atleast_2d(np.asarray(pixels, dtype=float))
    return uv @ A[:, :2].T + A[:, 2]


def nine_point_affine(pixels, points, outlier_threshold_mm: float | None = None,
                      min_outlier_threshold_mm: float = 0.02,
                      max_condition: float = MAX_CONDITION) -> AffineCalibration:
    """Overdetermined least-squares pixel -> mm affine (Eqs. 6-7), with residuals, Eq. 5
    decomposition and an outlier cross-check against OpenCV's robust estimators.

    ``pixels`` are (N, 2) (row, col), ``points`` (N, 2) (x, y) mm, N >= 3. Outliers (N >= 6 only,
    ``MIN_POINTS_OUTLIER_CHECK``; with fewer points a single bad one cannot be told apart, and
    ``warnings`` says so) are the points that both
    ``cv2.estimateAffine2D`` LMedS and RANSAC reject at a threshold of
    ``outlier_threshold_mm`` or, by default, max(6 robust sigma of the LMedS residuals,
    ``min_outlier_threshold_mm``). A rejection that would leave fewer than 4 points (no
    redundancy) is not made; ``warnings`` names the suspects instead.
    """
    if outlier_threshold_mm is not None and not (math.isfinite(outlier_threshold_mm) and outlier_threshold_mm > 0):
        raise InputError(None, "outlier_threshold_mm", f"must be a finite number > 0, got {outlier_threshold_mm}")
    uv = _as_points(pixels, "pixels", 2)
    xy = _as_points(points, "points", 2)
    if len(uv) != len(xy):
        raise InputError(None, "points", f"{len(uv)} pixels but {len(xy)} points")
    n = len(uv)
    if n < 3:
        raise InputError(None, "pixels", f"need at least 3 point pairs, got {n}")
    _check_duplicates(uv, "pixels")
    _check_duplicates(xy, "points")
    centred = uv - uv.mean(axis=0)
    cond = _condition(centred / max(np.abs(centred).max(), 1e-300))
    if not cond <= max_condition:
        raise InputError(None, "pixels", f"pixels are collinear or near-coincident: condition "
                                         f"number {cond:.3g} (limit {max_condition:.3g})")
    cond_xy = _condition(xy - xy.mean(axis=0))
    if not cond_xy <= max_condition:
        raise InputError(None, "points", f"points are collinear or near-coincident: condition "
                                         f"number {cond_xy:.3g} (limit {max_condition:.3g})")

    A = _lsq_affine(uv, xy)
    res = np.linalg.norm(apply_affine(A, uv) - xy, axis=1)

    outliers: list[int] = []
    thr = None
    robust = None
    warn: list[str] = []
    if n < MIN_POINTS_OUTLIER_CHECK:
        floor = float(outlier_threshold_mm) if outlier_threshold_mm is not None else min_outlier_threshold_mm
        if n == 3:
            warn.append("3 points fit an affine exactly: the residuals are 0 by construction and say nothing "
                        "about the points' errors; measure more points")
        elif n == 4:
            warn.append(f"N < 5: outliers cannot be checked (a bad point cannot be told from a good one with "
                        f"{n} points; {MIN_POINTS_OUTLIER_CHECK} are needed)")
        else:
            warn.append(f"too few points to tell an outlier: with {n} points a bad one cannot be told from a good one "
                        f"({MIN_POINTS_OUTLIER_CHECK} are needed), so none was rejected")
        if n > 3 and float(res.max()) > floor:
            warn.append(f"the largest residual is {float(res.max()):.4g} mm (over {floor:.4g} mm): some point is "
                        "probably bad, but it cannot be said which; measure more points")
    if n >= MIN_POINTS_OUTLIER_CHECK:
        import cv2

        src, dst = uv.astype(np.float64), xy.astype(np.float64)
        robust, _ = cv2.estimateAffine2D(src, dst, method=cv2.LMEDS)
        if robust is not None:
            r_l = np.linalg.norm(apply_affine(robust, uv) - xy, axis=1)
            # LMedS scale estimate (Rousseeuw & Leroy) from the median residual.
            sigma = 1.4826 * (1 + 5.0 / (n - 3)) * float(np.median(r_l))
            thr = float(outlier_threshold_mm) if outlier_threshold_mm is not None \
                else max(6.0 * sigma, min_outlier_threshold_mm)
            _, mask = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC,
                                           ransacReprojThreshold=thr, maxIters=2000,
                                           confidence=0.999, refineIters=10)
            ransac_out = np.ones(n, bool) if mask is None else mask.ravel() == 0
            outliers = [int(i) for i in np.flatnonzero((r_l > thr) & ransac_out)]
    keep = np.setdiff1d(np.arange(n), outliers)
    if outliers and len(keep) < MIN_POINTS_AFTER_REJECTION:
        warn.append(f"the outlier check rejects rows {outliers} (threshold {thr:.4g} mm), which would leave only "
                    f"{len(keep)} points and no redundancy: nothing rejected, the fit uses every point")
        outliers, keep = [], np.arange(n)
    if outliers and (len(keep) < 3 or _condition((uv[keep] - uv[keep].mean(axis=0))
                                                  / max(np.abs(uv[keep] - uv[keep].mean(axis=0)).max(), 1e-300))
                     > max_condition):
        outliers, keep = [], np.arange(n)      # the inliers alone cannot hold a fit: keep them all
    A_in = _lsq_affine(uv[keep], xy[keep]) if outliers else A.copy()
    res_in = np.linalg.norm(apply_affine(A_in, uv) - xy, axis=1)
    return AffineCalibration(
        matrix=A_in, residuals_mm=res_in, rms_mm=float(np.sqrt(np.mean(res_in[keep] ** 2))),
        max_mm=float(res_in[keep].max()), decomposition=decompose_affine(A_in), outliers=outliers,
        inlier_matrix=A_in, condition_number=cond, outlier_threshold_mm=thr, robust_matrix=robust,
        all_points_matrix=A, all_points_residuals_mm=res, all_points_rms_mm=float(np.sqrt(np.mean(res ** 2))),
        all_points_max_mm=float(res.max()), warnings=tuple(warn),
        outliers_checked=n >= MIN_POINTS_OUTLIER_CHECK)


# --------------------------------------------------------------------------- Eq. 10

def pixel_displacement_to_mm(matrix, pixel_offset) -> np.ndarray:
    """A pixel offset (du, dv) as a displacement in {F} mm: the affine's linear part only."""
    A = np.asarray(matrix, dtype=float)
    return A[:, :2] @ np.asarray(pixel_offset, dtype=float)


def image_centre(image_size) -> tuple[float, float]:
    """(row, col) of the image centre for a (rows, cols) image in this project's convention
    (pixel (0, 0)'s centre at 0.0): ((rows - 1) / 2, (cols - 1) / 2). The paper writes u0/2,
    the same point in the convention where pixel (0, 0)'s centre is at 0.5."""
    rows, cols = image_size
    return (rows - 1) / 2.0, (cols - 1) / 2.0


def eq10_displacement(matrix, u, v, image_size, centre=None) -> np.ndarray:
    """Eq. 10: the camera move (x0, y0) in {F} mm that brings the feature seen at pixel (u, v)
    to the image centre: A_lin @ (u_c - u, v_c - v), with (u_c, v_c) = ``centre`` or
    ``image_centre(image_size)``. ``matrix`` is a nine-point affine calibrated as in the paper
    (camera moved over a fixed marker, flange positions recorded)."""
    uc, vc = image_centre(image_size) if centre is None else centre
    return pixel_displacement_to_mm(matrix, (uc - u, vc - v))

