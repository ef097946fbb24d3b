"""``screwcell panel import | show``: panels from CAD drawings, and a look at any panel."""
from __future__ import annotations

import sys

OUTPUT_FLAGS = ("-o", "--output", "--out")   # one output flag across verbs; every spelling works


def register(subparsers) -> None:
    p = subparsers.add_parser("panel", help="Import a panel from a DXF drawing, or draw a panel file.",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="panel_verb", metavar="SUBVERB")
    sub.required = True

    imp = sub.add_parser(
        "import", help="Read a DXF drawing into a panel YAML (outline, frame {F}, tapped holes).",
        description="Read a DXF drawing into a panel YAML. The plate outline is the largest closed contour; "
                    "{F} has its origin at the outline's lower-left corner and X along its long edge. A circle "
                    "is a tapped hole when its diameter is a tap-drill bore or a thread callout (M3, 4x M4) sits "
                    "beside it; a larger concentric circle is its countersink. Other circles are listed on "
                    "stderr and left out.")
    imp.add_argument("drawing", metavar="DRAWING.dxf", help="The DXF drawing of the plate (plan view).")
    imp.add_argument(*OUTPUT_FLAGS, dest="output", required=True, metavar="PANEL.yaml",
                     help="The panel YAML to write (checked like any panel before it is written; never the "
                          "drawing, and an existing file only with --force).")
    imp.add_argument("--force", action="store_true",
                     help="If the output exists, move it aside to OUTPUT.1 (then .2, ...) and write anew; "
                          "the drawing itself is never replaced.")
    imp.add_argument("--layer", action="append", default=[], metavar="L",
                     help="Read only this layer (repeat the flag or separate names by commas; default: all layers).")
    imp.add_argument("--name", default=None, help="The panel's name (default: the drawing's file name).")
    imp.add_argument("--thickness-mm", type=float, default=None, metavar="T",
                     help="Plate thickness in mm, which a plan view does not show (default 5.0, with a note).")
    imp.add_argument("--units", default=None, metavar="U",
                     help="Drawing units for a drawing without $INSUNITS: mm, cm, dm, m, inch, ft, usft (US "
                          "survey foot) or um (refused if the drawing states other units).")
    imp.add_argument("--tolerance-mm", type=float, default=None, metavar="TOL",
                     help="How far a drawn bore may be from a tap-drill diameter and still be that size (default 0.05 mm).")
    imp.set_defaults(func=_import)

    chk = sub.add_parser("check", help="Validate a panel file and summarise it, as plan and simulate will read it.",
                         description="Validate a panel file (holes on the plate, no overlapping countersinks, known "
                                     "sizes) and print its size and hole counts.")
    chk.add_argument("panel", metavar="PANEL.yaml", help="The panel file to check.")
    chk.set_defaults(func=_check)

    show = sub.add_parser("show", help="Draw a panel's holes with their ids and sizes into a PNG.",
                          description="Draw a panel (YAML) as the cell sees it: plate, {F} axes, each hole's bore "
                                      "and countersink, labelled with its id and size.")
    show.add_argument("panel", metavar="PANEL.yaml", help="The panel file to draw.")
    show.add_argument(*OUTPUT_FLAGS, dest="output", default=None, metavar="PNG",
                      help="The PNG to write (default: <panel>.png beside the working directory; never the "
                           "panel file, and an existing file only with --force).")
    show.add_argument("--force", action="store_true",
                      help="If the output exists, move it aside to OUTPUT.1 (then .2, ...) and write anew.")
    show.set_defaults(func=_show)


def _summary(panel) -> str:
    by = {}
    for h in panel.holes:
        by[h.size] = by.get(h.size, 0) + 1
    sizes = ", ".join(f"{s} x{n}" for s, n in sorted(by.items(), key=lambda kv: float(kv[0][1:])))
    return (f"{panel.name}, {panel.width_mm:g} x {panel.height_mm:g} x {panel.thickness_mm:g} mm, "
            f"{len(panel.holes)} holes ({sizes})")


def _check(args) -> int:
    from .panel import load_panel

    print(f"{args.panel}: ok: {_summary(load_panel(args.panel))}")
    return 0


def _import(args) -> int:
    from .outputs import write_text
    from .panel import load_panel
    from .panel_import import TAP_TOLERANCE_MM, import_panel, left_out_lines, panel_yaml

    tol = TAP_TOLERANCE_MM if args.tolerance_mm is None else args.tolerance_mm
    res = import_panel(args.drawing, layers=args.layer, name=args.name, thickness_mm=args.thickness_mm,
                       units=args.units, tolerance_mm=tol)
    for line in res.notes + left_out_lines(res.left_out):
        print(f"screwcell: note: {line}", file=sys.stderr)
    write_text(args.output, panel_yaml(res, args.drawing), inputs=[args.drawing], force=args.force)
    panel = load_panel(args.output)          # the file as plan and simulate will read it
    print(f"{args.output}: {_summary(panel)}; {len(res.left_out)} circle(s) left out; units {res.units}")
    return 0


def _show(args) -> int:
    from pathlib import Path

    from .outputs import guard_output
    from .panel import load_panel
    from .panel_plot import plot_panel

    panel = load_panel(args.panel)
    out = args.output or f"{Path(args.panel).stem}.png"
    guard_output(out, [args.panel], args.force, "--output")
    plot_panel(panel, out)
    print(f"{out}: {panel.name}, {len(panel.holes)} holes")
    return 0
