"""Perception verbs of ``screwcell``: ``calibrate nine-point``, ``calibrate three-point``, ``detect``.

Every kind of bad input (unreadable file, missing column, NaN, duplicate or collinear points)
becomes an InputError naming the file and the field, which ``cell/cli.py`` prints as one line.
"""
from __future__ import annotations

import json
import math
import sys

import numpy as np

from models.errors import InputError

from .image_io import MAX_IMAGE_PIXELS, normalise_image, read_image  # noqa: F401 (re-exported)
from .table_io import _not_csv_hint, _with_source, csv_header, read_csv_columns  # noqa: F401 (re-exported)


OUTPUT_FLAGS = ("-o", "--output", "--out")   # one output flag across verbs; every spelling works
FORCE_HELP = ("If the output exists, move it aside to OUTPUT.1, OUTPUT.2, ... and write anew (an input of the "
              "command is never replaced).")

# Plausibility limits, from the physics of a camera looking at screw holes (docs/perception.md,
# "Units and plausibility"): a pixel between 1 um (a microscope) and 1 mm (an M5 bore is then
# 4 px, about the least that can be measured) at the plate; a frame at most 2 m across.
MM_PER_PX_RANGE = (1e-3, 1.0)
MAX_FOV_MM = 2000.0
# Three-point probe points: they must span at least 1 mm (closer points cannot fix a frame: a
# 0.01 mm probe error is then 0.6 deg) and at most 10 m (no robot reaches further).
PROBE_SPAN_MM = (1.0, 10000.0)
# ``detect``: a hole reported below this confidence, or without a measured countersink rim, is
# marked unconfirmed (complete holes with a rim on the synthetic benches score 0.5-0.99; a dark
# dot without a chamfer, the calibration marker, a hole measured at a wrong scale score lower).
CONFIRM_MIN_CONFIDENCE = 0.5
# ``detect``: a named size whose countersink/bore ratio is more than this far off the measured
# one is flagged (measured ratios on exact renders at the right scale: within 0.1 %, 3.5 % at a
# 12 px blur; at a scale 1.5-2x off: up to 15 %).
SIZE_RATIO_TOLERANCE = 0.05
# ``detect`` with --mm-per-px: a hole whose measured bore is more than this far off its named
# size's tap drill (``bore_mm``) is marked unconfirmed. Sizes are named from the nearest tap drill,
# so a bore between two (2.7 mm: 6.9 % off M3.5's 2.9, 8 % off M3's 2.5) would otherwise pass as
# the nearer one. Measured |bore / tap drill - 1| of correctly found complete holes at the right
# scale: the bench frames (perception/synthetic.py, 6 conditions x 2 scales x seeds 101-102, 426
# holes) at most 2.1 % (blur 2 px, 916x687), 99 % within 1.3 %; the fuzz frames with truth files
# in /work/fuzz/perception/det and /work/fuzz/round2/det (501 holes) at most 3.5 % (12 px blur,
# M2), all others within 1.2 %. 4 % keeps every one of them and flags bores 5 % or more off.
BORE_TOLERANCE = 0.04
# ``calibrate nine-point``: the sign of det(A_lin), the 2x2 part of the fit, that a correctly
# set-up station gives. Eq. 5 composes A_lin = R(alpha) . Shear(theta) . S(Sx, Sy) from positive
# scales, so det = Sx Sy cos(theta) > 0; Table 1 of the paper (u = Row, v = Column) fits to
# det = +3.04e-4 mm^2/px^2 (a22 > 0, see docs/perception.md) and the simulated station camera
# to about +4.9e-3. A fit of the other sign is a mirror image of the plate: usually the row_px
# and col_px columns swapped or one axis mirrored; servoing on it moves the wrong way.
NOMINAL_DET_SIGN = +1.0


def _add_result_flags(p) -> None:
    """--json and the output file, the same on every calibration method."""
    p.add_argument("--json", action="store_true", help="Print the result as JSON on stdout instead of text.")
    p.add_argument(*OUTPUT_FLAGS, dest="output", default=None, metavar="FILE",
                   help="Also write the JSON result to this file (never over an input; an existing file only "
                        "with --force).")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)


def _warn(message: str) -> None:
    print(f"screwcell: warning: {' '.join(str(message).split())}", file=sys.stderr)


def register(subparsers) -> None:
    cal = subparsers.add_parser("calibrate", help="Calibration maths on measured data (paper section 2.2).",
                                description="Calibration maths on measured data (paper section 2.2).")
    cal_sub = cal.add_subparsers(dest="calibration", metavar="METHOD")
    cal_sub.required = True

    nine = cal_sub.add_parser("nine-point", help="Fit the pixel -> mm affine from a row_px,col_px,x_mm,y_mm CSV.",
                              description="Fit the pixel -> mm affine (Eqs. 5-7) from a CSV with columns "
                                          "row_px,col_px,x_mm,y_mm. Points the robust cross-check rejects are "
                                          "left out of the fit; both fits' residuals are shown. Outliers are "
                                          "checked only with 6 or more points (fewer cannot tell a bad point "
                                          "from a good one); a scale outside 0.001-1 mm/px is refused as a unit "
                                          "mistake (world columns in metres, or pixel and world columns swapped); a mirror-image "
                                          "fit (negative determinant: row_px and col_px swapped?) is warned about.")
    nine.add_argument("table", metavar="TABLE.csv", help="The nine (or more) marker pixels and camera positions.")
    _add_result_flags(nine)
    nine.add_argument("--outlier-threshold-mm", type=float, default=None,
                      help="Residual above which a point is an outlier, in mm, finite and > 0 (default: robust, "
                           "at least 0.02 mm).")
    nine.set_defaults(func=_nine_point)

    three = cal_sub.add_parser("three-point", help="Fit the workpiece frame {F} in {B} from an x_mm,y_mm,z_mm CSV.",
                               description="Fit the workpiece frame {F} in {B} (Eqs. 1-4) from probe points in a "
                                           "CSV with columns x_mm,y_mm,z_mm: a and b on the X edge, c on the plane "
                                           "(more rows: least squares). Optional columns x_F_mm,y_F_mm give where "
                                           "each point was meant to be on the plate; a point off the line it is "
                                           "meant for is refused. Points spanning less than 1 mm or more than "
                                           "10 m are refused as a unit mistake.")
    three.add_argument("points", metavar="POINTS.csv", help="The probe points in the robot base frame, in mm.")
    _add_result_flags(three)
    three.add_argument("--edge-points", type=int, default=2,
                       help="How many leading rows lie on the X edge (least-squares variant; default 2).")
    three.add_argument("--line-tolerance-mm", type=float, default=None,
                       help="How far a point may lie off its line or the plane before it is refused "
                            "(default 5 mm: more is a probing mistake, not arm error).")
    three.add_argument("--face-normal", nargs=3, type=float, default=(0.0, 0.0, 1.0), metavar=("X", "Y", "Z"),
                       help="The direction in {B} the working face looks to (default 0 0 1, up); a frame whose Z "
                            "points away from it is refused as flipped. 0 0 0 skips the check.")
    three.set_defaults(func=_three_point)

    det = subparsers.add_parser("detect", help="Find threaded holes in an image (paper section 2.3).",
                                description="Find threaded holes (bore and countersink) in an image. The scale "
                                            "decides not only the size names but which holes are found at all: "
                                            "only bores of 0.96-6.3 mm at that scale are looked for. Without "
                                            "--mm-per-px it is guessed from the image width (the station camera, "
                                            "64 mm across). 16-bit and float images are scaled by their data's "
                                            "bit depth (or 0..1 for float); a hole without a countersink rim or "
                                            "with a confidence below 0.5 is marked unconfirmed, and so, with --mm-per-px, is one "
                                            "whose bore is more than 4 % off its size's tap drill.")
    det.add_argument("image", metavar="IMAGE", help="The image file (PNG, JPEG, TIFF, ...).")
    det.add_argument("--mm-per-px", type=float, default=None,
                     help="Image scale in mm per pixel at the plate (0.001-1), to find the holes and name each "
                          "one's size M2..M5; without it the scale is guessed and no sizes are named.")
    det.add_argument("--json", action="store_true", help="Print the holes as JSON on stdout instead of text.")
    det.add_argument(*OUTPUT_FLAGS, dest="output", default=None, metavar="FILE",
                     help="Also write the JSON result to this file (never over the image; an existing file only "
                          "with --force).")
    det.add_argument("--force", action="store_true", help=FORCE_HELP)
    det.set_defaults(func=_detect)


def _emit(args, payload, inputs=()) -> bool:
    """Write the JSON to --output and/or stdout; True when the text form is not wanted. The
    output never replaces one of ``inputs`` and an existing file only with --force."""
    if getattr(args, "output", None):
        from models.outputs import write_text

        write_text(args.output, json.dumps(payload, indent=2) + "\n", inputs=list(inputs),
                   force=bool(getattr(args, "force", False)))
    if args.json:
        print(json.dumps(payload, indent=2))
        return True
    return False


# --------------------------------------------------------------------------- CSV input

def _fmt_matrix(M, fmt="{:>14.7g}") -> str:
    return "\n".join("  [" + " ".join(fmt.format(x) for x in row) + " ]" for row in np.asarray(M))


def _check_threshold(value) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError(None, "--outlier-threshold-mm", f"must be a finite number of mm > 0, got {value}")


def _check_affine_scale(path, res) -> None:
    """Refuse a pixel scale no camera at a plate has: the world columns in metres (or um), or
    the pixel and world columns swapped."""
    d = res.decomposition
    lo, hi = MM_PER_PX_RANGE
    for name, v in (("scale_x", d.scale_x), ("scale_y", d.scale_y)):
        if not lo <= abs(v) <= hi:
            if abs(v) < lo:
                why = "are x_mm,y_mm in metres (or the pixels in sub-pixel units)?"
            else:
                why = "are the pixel and world columns swapped, or x_mm,y_mm in um?"
            raise InputError(path, "x_mm,y_mm", f"the fit's {name} is {abs(v):.3g} mm/px, outside the plausible "
                                                f"{lo:g}-{hi:g} mm/px of a camera at a plate: {why}")


def _nine_point(args) -> int:
    from .calibration import nine_point_affine

    _check_threshold(args.outlier_threshold_mm)
    data = read_csv_columns(args.table, ("row_px", "col_px", "x_mm", "y_mm"))
    fields = {"pixels": "row_px,col_px", "points": "x_mm,y_mm", "outlier_threshold_mm": "--outlier-threshold-mm"}
    try:
        res = nine_point_affine(data[:, :2], data[:, 2:], outlier_threshold_mm=args.outlier_threshold_mm)
    except InputError as e:
        raise _with_source(e, args.table, fields) from None
    _check_affine_scale(args.table, res)
    warnings = list(res.warnings) + _mirror_warnings(res.matrix)
    payload = res.to_json()
    payload["warnings"] = warnings
    payload["mirrored"] = bool(np.linalg.det(np.asarray(res.matrix)[:, :2]) * NOMINAL_DET_SIGN < 0)
    if args.json:                  # the text form prints them itself; the JSON has them too
        for w in warnings:
            _warn(f"{args.table}: {w}")
    if _emit(args, payload, inputs=[args.table]):
        return 0
    d = res.decomposition
    used = len(data) - len(res.outliers)
    print(f"nine-point affine from {used} of {len(data)} points ({args.table}), [x y]^T = A [row col 1]^T:")
    print(_fmt_matrix(res.matrix))
    print("decomposition (Eq. 5: T . R . shear . S):")
    print(f"  scale_x {d.scale_x:.7g} mm/px   scale_y {d.scale_y:.7g} mm/px")
    print(f"  rotation {d.rotation_deg:.5f} deg   shear {d.shear_deg:.5f} deg")
    print(f"  translation ({d.tx_mm:.4f}, {d.ty_mm:.4f}) mm")
    print("residuals (mm): " + " ".join(f"{r:.5f}" + ("*" if i in res.outliers else "")
                                        for i, r in enumerate(res.residuals_mm)))
    print(f"rms {res.rms_mm:.5f} mm   max {res.max_mm:.5f} mm (fitted points)   "
          f"pixel condition number {res.condition_number:.3g}")
    if res.outliers:
        print(f"outliers (row indices): {res.outliers}  (threshold {res.outlier_threshold_mm:.4g} mm, marked *): "
              "left out of the fit above")
        print("fit with every point, outliers included (not used):")
        print(_fmt_matrix(res.all_points_matrix))
        print("  residuals (mm): " + " ".join(f"{r:.5f}" for r in res.all_points_residuals_mm))
        print(f"  rms {res.all_points_rms_mm:.5f} mm   max {res.all_points_max_mm:.5f} mm")
    elif not res.outliers_checked:
        from .calibration import MIN_POINTS_OUTLIER_CHECK

        print(f"outliers: not checked ({len(data)} points; N < {MIN_POINTS_OUTLIER_CHECK}: a bad point cannot be told "
              "from a good one, so every point is in the fit)")
    else:
        print("outliers: none")
    for w in warnings:
        print(f"warning: {w}")
    return 0


def _mirror_warnings(matrix) -> list[str]:
    """A warning when the fit's 2x2 part has the other determinant sign than the station's
    camera (``NOMINAL_DET_SIGN``): the pixel -> mm map is then a mirror image."""
    det = float(np.linalg.det(np.asarray(matrix, dtype=float)[:, :2]))
    if det * NOMINAL_DET_SIGN >= 0:
        return []
    return [f"the fit is a mirror image: the determinant of its 2x2 part is {det:.4g} mm^2/px^2, negative, "
            "whereas the station camera (and the paper's Table 1) give a positive one; usually the row_px and "
            "col_px columns are swapped or one axis is mirrored. Servoing on this matrix moves the wrong way"]


def _three_point(args) -> int:
    from pydrake.math import RollPitchYaw

    from .calibration import three_point_frame, three_point_frame_lsq

    from .calibration import LINE_TOLERANCE_MM, check_probe_lines

    tol = LINE_TOLERANCE_MM if args.line_tolerance_mm is None else args.line_tolerance_mm
    if not (math.isfinite(tol) and tol > 0):
        raise InputError(None, "--line-tolerance-mm", f"must be > 0, got {tol}")
    P = read_csv_columns(args.points, ("x_mm", "y_mm", "z_mm"))
    if len(P) >= 2:
        span = float(np.max(np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)))
        lo, hi = PROBE_SPAN_MM
        if not lo <= span <= hi:
            why = "x_mm,y_mm,z_mm in metres?" if span < lo else "x_mm,y_mm,z_mm in um?"
            if span == 0:
                why = "every point is the same"
            raise InputError(args.points, "x_mm,y_mm,z_mm", f"the points span {span:.4g} mm, outside the plausible "
                                                            f"{lo:g}-{hi:g} mm of probe points on a plate: {why}")
    nominal = None
    if {"x_F_mm", "y_F_mm"} <= set(csv_header(args.points)):
        nominal = read_csv_columns(args.points, ("x_F_mm", "y_F_mm"))
    try:
        if len(P) < 3:
            raise InputError(None, "points", f"need at least 3 rows (a, b, c), got {len(P)}")
        if len(P) == 3 and args.edge_points == 2:
            if len(np.unique(P, axis=0)) < 3:
                raise InputError(None, "points", "duplicate points")
            X = three_point_frame(*P)
            method = "three-point (Eqs. 1-4)"
        else:
            X = three_point_frame_lsq(P, n_edge=args.edge_points)
            method = f"least-squares plane + edge through {args.edge_points} points"
        checks = check_probe_lines(P, X, args.edge_points, nominal, tol, face_normal_B=args.face_normal)
    except InputError as e:
        raise _with_source(e, args.points, {"points": "x_mm,y_mm,z_mm", "n_edge": "--edge-points"}) from None
    M = X.GetAsMatrix4()
    rpy = np.degrees(RollPitchYaw(X.rotation()).vector())
    normal = M[:3, 2]
    plane_res = (P - M[:3, 3]) @ normal
    payload = {"matrix": M.tolist(), "xyz_mm": M[:3, 3].tolist(), "rpy_deg": rpy.tolist(),
               "method": method, "plane_residuals_mm": plane_res.tolist(),
               "edge_line_residuals_mm": checks["edge_line_mm"], "line_tolerance_mm": tol,
               "checked_against_drawing": nominal is not None}
    if _emit(args, payload, inputs=[args.points]):
        return 0
    print(f"workpiece frame {{F}} in {{B}}, {method}, from {len(P)} points ({args.points}):")
    print(_fmt_matrix(M, "{:>12.6f}"))
    print(f"xyz {M[0, 3]:.4f} {M[1, 3]:.4f} {M[2, 3]:.4f} mm   "
          f"rpy {rpy[0]:.5f} {rpy[1]:.5f} {rpy[2]:.5f} deg")
    print("distance of each point from the plane (mm): " + " ".join(f"{r:.4f}" for r in plane_res))
    if nominal is None and len(P) == 3:
        print("note: three points fix the frame exactly, so only its face direction was checked; add x_F_mm,y_F_mm "
              "columns (where each point was meant to be on the plate) to have a point off its line refused")
    return 0


# --------------------------------------------------------------------------- detect

def _detect(args) -> int:
    from .holes import BORE_MM_RANGE, detect_holes
    from .pyramid import coarse_factor, scale_guess

    s_arg = args.mm_per_px
    if s_arg is not None and not (math.isfinite(s_arg) and s_arg > 0):
        raise InputError(None, "--mm-per-px", f"must be a positive number, got {s_arg}")
    if s_arg is not None and not MM_PER_PX_RANGE[0] <= s_arg <= MM_PER_PX_RANGE[1]:
        unit = "um, not mm?" if s_arg > MM_PER_PX_RANGE[1] else "a unit mistake?"
        raise InputError(None, "--mm-per-px", f"{s_arg:g} mm/px is outside the plausible {MM_PER_PX_RANGE[0]:g}-"
                                              f"{MM_PER_PX_RANGE[1]:g} mm/px of a camera at a plate ({unit})")
    notes: list[str] = []
    img = normalise_image(read_image(args.image, notes), args.image, notes)
    H, W = img.shape[:2]
    s = scale_guess((H, W), s_arg)
    if s_arg is not None and max(H, W) * s_arg > MAX_FOV_MM:
        raise InputError(None, "--mm-per-px", f"at {s_arg:g} mm/px the {W}x{H} px frame would be "
                                              f"{max(H, W) * s_arg / 1000:.3g} m across, over the {MAX_FOV_MM / 1000:g} m "
                                              "a camera looking at screw holes sees (a unit mistake?)")
    too_small = min(H, W) * s < BORE_MM_RANGE[0] or min(H, W) < max(2 * coarse_factor(s), 8)
    if too_small:
        holes = []
        notes.append(f"the {W}x{H} px image is {W * s:.3g} x {H * s:.3g} mm at {s:.4g} mm/px"
                     f"{'' if s_arg else ' (guessed)'}: too small to hold a hole (the smallest bore looked for is "
                     f"{BORE_MM_RANGE[0]:g} mm); 0 holes")
    else:
        try:
            holes = detect_holes(img, mm_per_px=s_arg)
        except ValueError as e:
            raise InputError(args.image, "image", str(e)) from None
    rows = [_hole_row(h, s_arg) for h in holes]
    mismatched = [r for r in rows if r.get("size_consistent") is False]
    if mismatched:
        notes.append(f"{len(mismatched)} of {sum(r.get('size_consistent') is not None for r in rows)} sized holes "
                     f"have a countersink/bore ratio more than {SIZE_RATIO_TOLERANCE:.0%} off their named size's: "
                     "is --mm-per-px right? (sizes are named from the bore at the given scale; a non-standard "
                     "countersink also does this)")
    off_bore = [r for r in rows if r.get("bore_consistent") is False]
    if off_bore:
        notes.append(f"{len(off_bore)} of {sum(r.get('bore_consistent') is not None for r in rows)} sized holes "
                     f"have a bore more than {BORE_TOLERANCE:.0%} off their named size's tap drill: a bore between "
                     "two sizes, a non-standard drill, or --mm-per-px wrong".replace("%", " %"))
    if not holes and s_arg is None and not too_small:
        notes.append(f"scale guessed ({s:.4g} mm/px, from the image width); give --mm-per-px: the scale decides "
                     "which bores are looked for")
    payload = {"holes": rows, "image": {"width_px": int(W), "height_px": int(H), "mm_per_px": float(s),
                                        "mm_per_px_guessed": s_arg is None}, "notes": notes}
    if args.json:
        for n in notes:
            _warn(f"{args.image}: {n}")
    if _emit(args, payload, inputs=[args.image]):
        return 0
    n_unc = sum(r["unconfirmed"] for r in rows)
    print(f"{len(holes)} hole(s) in {args.image} ({W}x{H} px)" + (f", {n_unc} unconfirmed" if n_unc else ""))
    if holes:
        print(f"{'row_px':>10} {'col_px':>10} {'bore_px':>8} {'csk_px':>8} {'complete':>8} {'size':>5} {'conf':>6}")
    for h, r in zip(holes, rows):
        csk = "-" if h.countersink_px is None or not math.isfinite(h.countersink_px) else f"{h.countersink_px:.2f}"
        print(f"{h.row_px:10.2f} {h.col_px:10.2f} {h.bore_px:8.2f} {csk:>8} "
              f"{str(h.complete):>8} {str(h.size or '-'):>5} {h.confidence:6.3f}"
              + (f"  unconfirmed: {'; '.join(r['unconfirmed_reasons'])}" if r["unconfirmed"] else ""))
    for n in notes:
        print(f"note: {n}")
    return 0


def _below(value: float, threshold: float) -> str:
    """``value`` with enough digits (2 to 8 decimals) that the number shown is below
    ``threshold``: 0.4996 is not "0.50 below 0.5"."""
    for nd in range(2, 9):
        text = f"{value:.{nd}f}"
        if float(text) < threshold:
            return text
    return repr(float(value))


def _hole_row(h, mm_per_px) -> dict:
    """A hole's JSON: the detector's keys unchanged, plus ``unconfirmed`` (bool) with its
    reasons and, when a size is named, ``size_consistent`` (its countersink/bore ratio against
    the named size's nominal one)."""
    from models.screw_sizes import SCREW_SIZES

    d = h.to_json()
    reasons = []
    has_rim = h.countersink_px is not None and math.isfinite(h.countersink_px)
    if not has_rim:
        reasons.append("no countersink rim measured")
    if not h.complete:
        reasons.append("countersink cut by the frame")
    if not h.confidence >= CONFIRM_MIN_CONFIDENCE:
        reasons.append(f"confidence {_below(h.confidence, CONFIRM_MIN_CONFIDENCE)} below {CONFIRM_MIN_CONFIDENCE}")
    d["bore_consistent"] = None
    if h.size and mm_per_px and h.bore_px > 0:
        bore_mm = h.bore_px * mm_per_px
        tap = SCREW_SIZES[h.size].bore_mm
        off = bore_mm / tap - 1.0
        d["bore_mm"] = round(bore_mm, 4)
        d["bore_off_tap_drill"] = round(off, 4)
        d["bore_consistent"] = bool(abs(off) <= BORE_TOLERANCE)
        if not d["bore_consistent"]:
            reasons.append(f"bore {bore_mm:.3f} mm is {abs(off):.1%} off the {h.size} tap drill ({tap:g} mm; "
                           f"tolerance {BORE_TOLERANCE:.0%})".replace("%", " %"))
    d["size_consistent"] = None
    if h.size and has_rim and h.bore_px > 0:
        nominal = SCREW_SIZES[h.size].countersink_mm / SCREW_SIZES[h.size].bore_mm
        ratio = h.countersink_px / h.bore_px
        d["countersink_bore_ratio"] = round(ratio, 4)
        d["size_consistent"] = bool(abs(ratio / nominal - 1.0) <= SIZE_RATIO_TOLERANCE)
        if not d["size_consistent"]:
            reasons.append(f"countersink/bore ratio {ratio:.2f}, {h.size} has {nominal:.2f}: size or scale wrong")
    d["unconfirmed"] = bool(reasons)
    d["unconfirmed_reasons"] = reasons
    return d
