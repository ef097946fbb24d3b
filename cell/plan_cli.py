"""``screwcell plan`` with one scenario everywhere: ``--scenario`` takes whatever ``simulate``
takes (a shipped name, a YAML file, ``FILE:NAME``) and plans with that cell's camera footprint,
nominal plate pose, FOV margin and feeding. The older plan-only values ('blow', 'presenter', a
feeder/cycle-times YAML) keep working unchanged; ``planning/`` cannot read a Scenario itself
(it imports only ``models``), so the wiring lives here.
"""
from __future__ import annotations

from pathlib import Path

from models.errors import InputError

PLAN_ONLY_KEYS = {"feeder", "cycle_times"}


def register(subparsers):
    from planning.cli import add_plan_arguments

    p = subparsers.add_parser("plan", help="Plan photos, screw sequence and joint values for a panel.",
                              description="Plan photos, screw order, every stop's joint values and the "
                                          "predicted cycle time for a panel, for the cell of a simulate scenario "
                                          "or a plan-only feeding choice.")
    add_plan_arguments(p)
    p.add_argument("--scenario-text", default=None, metavar="YAML",
                   help="YAML applied over a cell scenario, typed (e.g. 'process: paper').")
    p.add_argument("--max-holes", type=int, default=None,
                   help="Predict the run of only the first N holes in plan order (as simulate --max-holes).")
    p.set_defaults(func=run)


def is_cell_scenario(spec: str) -> bool:
    """True when ``spec`` means a simulate Scenario, not a plan-only feeding choice."""
    if spec in (None, "", "blow", "presenter"):
        return False
    p = Path(spec)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        import yaml

        from models.panel import read_text_utf8

        text = read_text_utf8(p)
        try:
            node = yaml.compose(text)       # compose: Drake's !tags need no constructor
        except (yaml.YAMLError, RecursionError) as e:
            raise InputError(spec, None, f"malformed YAML: {getattr(e, 'problem', e)}") from None
        if node is None or not isinstance(node, yaml.MappingNode):
            return False
        keys = {k.value for k, _ in node.value if isinstance(k, yaml.ScalarNode)}
        return bool(keys) and not keys <= PLAN_ONLY_KEYS
    return True       # a name or FILE:NAME: load_scenario says whether it exists


def context_from_scenario(spec: str, panel, text: str | None = None, max_holes: int | None = None,
                          panel_file: str | None = None):
    """The PlanContext of a simulate scenario: nominal plate pose, camera footprint at the
    working distance, FOV margin and feeding (what ``CellProgram.make_plan`` uses)."""
    from models.end_effector import WORKING_DISTANCE
    from planning.cli import PlanContext
    from planning.sequence import Feeder

    from .scenario import load_scenario
    from .station import nominal_plate_pose

    sc = load_scenario(spec, text=text, panel=panel_file)
    if panel is None:           # the scenario's own panel (what simulate would screw)
        from models.panel import load_panel

        from .scenario import panel_path

        panel = load_panel(str(panel_path(sc)))
    if max_holes:
        sc.max_holes = int(max_holes)
    try:
        color, _ = sc.camera.MakeCameras()
        intr = color.core().intrinsics()
    except Exception as e:     # Drake validates the camera config here
        raise InputError(spec, "camera", f"not a usable camera: {str(e).splitlines()[0] if str(e) else e}") from None
    fov = (intr.width() * WORKING_DISTANCE * 1e3 / intr.focal_x(), intr.height() * WORKING_DISTANCE * 1e3 / intr.focal_y())
    sd = sc.screwdriver
    if sd.feed == "presenter":
        feeder = Feeder("presenter", {f.size.upper(): tuple(float(v) for v in f.position_mm) for f in sd.feeders})
    else:
        feeder = Feeder("blow")
    from .cycle_inputs import cell_timing, fixed_phases, predict, scale_to_arm, view_counts
    from .diagram import controller_config

    from planning.ik import IkError

    X = nominal_plate_pose(sc)
    cfg = controller_config(sc)
    try:
        fixed = fixed_phases(sc, cfg, panel, X)    # framing and calibration: in the plan's cycle too
    except IkError as e:
        raise InputError(spec, "plate.nominal_xyz_m", f"reach: the cell's own stops (home, framing, calibration) "
                                                      f"are out of the arm's reach with the plate here: "
                                                      f"{str(e).splitlines()[0][:160]}") from None
    cycle = scale_to_arm(cell_timing(cfg, panel, fixed[0]), sc)
    view_counts(cycle, cfg, panel, [])
    return sc, PlanContext(label=f"scenario {spec}", X_WF=X, fov_mm=fov, margin_mm=sc.fov_margin_mm, feeder=feeder,
                           sequence=sc.sequence, photos_on_holes=cfg.proc.photos_on_holes, cycle=cycle,
                           holes=tuple(sc.holes), max_holes=int(sc.max_holes or 0), predict=lambda plan: predict(sc, cfg, panel, plan, X, fixed=fixed))


def run(args) -> int:
    from planning.cli import run_plan

    mh = getattr(args, "max_holes", None)
    if mh is not None and mh < 1:
        raise InputError(None, "--max-holes", f"must be >= 1, got {mh}")
    if not is_cell_scenario(args.scenario):
        for flag, value in (("--scenario-text", getattr(args, "scenario_text", None)), ("--max-holes", mh)):
            if value is not None:
                raise InputError(None, flag, f"applies to a cell scenario (e.g. --scenario default); "
                                             f"the plan-only feeding choice {args.scenario or 'blow'!r} takes none")
        return run_plan(args)
    from models.panel import load_panel

    from .scenario import load_scenario, panel_path

    text = getattr(args, "scenario_text", None)
    own = args.panel is None
    if own:
        args.panel = str(panel_path(load_scenario(args.scenario, text=text)))
    panel = load_panel(args.panel)
    _, ctx = context_from_scenario(args.scenario, panel, text, mh, panel_file=None if own else args.panel)
    if ctx.feeder.kind == "presenter":
        missing = sorted({h.size for h in panel.holes} - set(ctx.feeder.positions_mm), key=lambda s: float(s[1:]))
        if missing:
            raise InputError(args.scenario, "screwdriver.feeders", f"no presenter feeder for {', '.join(missing)} "
                                                                   f"(the panel {panel.name!r} needs one per size)")
    return run_plan(args, context=ctx)
