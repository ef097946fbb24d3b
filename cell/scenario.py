"""The typed Scenario: everything that varies between simulated cells, loaded from YAML.

Style after Drake's ``examples/hardware_sim``: one dataclass tree, ``yaml_load_typed`` with
named variants (``models/scenarios/scenarios.yaml``), Drake's own config types where they
exist (``CameraConfig``, ``MultibodyPlantConfig``, ``SimulatorConfig``), and the random seed in
the scenario so that a run is reproducible.

A scenario may name ``base:`` (a shipped scenario, another file, or FILE:NAME) and override
any of its fields, typed, as manipulation's ``LoadScenario`` does: the base is loaded, then
this file with ``yaml_load_typed(..., defaults=base)``; ``load_scenario(spec, text=...)``
applies one more YAML string on top (``--scenario-text``). Paths in a scenario file (``panel:``)
resolve next to that file; a loaded Scenario holds them absolute and ``base`` cleared.
"""

import copy
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig

from models import PANELS_DIR, SCENARIOS_DIR
from models.panel import read_text_utf8
from models.errors import InputError

from .board import Board
from .scenario_yaml import _compose, _holes_are_ids, _mapping_get, _no_duplicate_keys  # noqa: F401 (re-exported)
from .latency import Latency

SCENARIOS_FILE = SCENARIOS_DIR / "scenarios.yaml"


@dataclass
class PlatePlacement:
    """Where the plate sits: the nominal pose of {F} in the robot base frame {B} (corner a
    position and yaw; the arm works along its base -X axis), and the
    bound of the uniform placement error that the seed draws the true pose from."""
    nominal_xyz_m: typing.List[float] = field(default_factory=lambda: [-0.55, 0.25, 0.028])
    nominal_yaw_deg: float = -90.0
    max_xy_error_mm: float = 3.0
    max_yaw_error_deg: float = 1.0
    max_tilt_error_deg: float = 0.0


@dataclass
class ArmErrors:
    """Kinematic errors of the true arm against its nominal DH table (1 sigma), and the
    repeatability: the 3-sigma scatter radius of repeated approaches to one pose."""
    sigma_length_mm: float = 0.5
    sigma_twist_deg: float = 0.1
    sigma_encoder_deg: float = 0.1
    repeatability_mm: float = 0.02
    sigma_tool_mm: float = 0.1        # tool frames' mounting error on the flange (camera, laser, driver)


@dataclass
class CameraNoise:
    """Image formation effects added to the rendered frame (8-bit grey levels)."""
    read_noise_dn: float = 2.0
    shot_noise: float = 0.02          # sigma relative to sqrt(level / 255)
    illumination_ramp: float = 0.0    # 0.4 = 40 % brightness ramp across the frame
    vignetting: float = 0.0           # relative fall-off at the frame corners
    exposure: float = 1.0             # gain; < 1 is a dim exposure


@dataclass
class Laser:
    """Single-beam laser distance sensor along the flange Z axis."""
    min_range_m: float = 0.05
    max_range_m: float = 0.30
    noise_sigma_mm: float = 0.035     # +-0.07 mm accuracy at 2 sigma
    no_return: float = -1.0           # value reported when there is no valid return


@dataclass
class Feeder:
    """A presenter feeder: the screw size it presents and its pick point in {F} (mm), at the
    plate-surface height (beside the plate, reachable)."""
    size: str = "M3"
    position_mm: typing.List[float] = field(default_factory=lambda: [-40.0, 20.0])


@dataclass
class Screwdriver:
    """Screw-locking device: feed type, slide (the paper's cylinder) and spindle."""
    feed: str = "blow_feed"           # "blow_feed" or "presenter"
    feeders: typing.List[Feeder] = field(default_factory=list)
    slide_speed_m_s: float = 0.10
    spindle_rpm: float = 400.0


@dataclass
class Fault:
    """An injected fault. kind: missing_screw, cross_thread, occluded_hole, missing_hole,
    already_filled, worn_thread (by hole id), dropped_frame (by frame number), laser_dropout
    (by laser reading number)."""
    kind: str = ""
    hole_id: str = ""
    index: int = -1


@dataclass
class Servo:
    tolerance_mm: float = 0.02        # stop precise positioning below this measured error (repeatability floor ~0.01)
    accept_mm: float = 0.03           # after target_iterations, screw if below this
    target_iterations: int = 2        # after this many corrections, accept_mm is good enough
    max_iterations: int = 4           # beyond accept_mm, keep correcting up to this many
    max_retries: int = 1              # re-centred photos before a hole is given up
    settle_s: float = 0.15            # wait after a move before a photo
    roi_half_mm: float = 12.0         # precise photos read out a window this far about the image centre (0: full frame)
    # "probe": the face's attitude at each hole by the laser on the half turn (cell.steps.attitude);
    # "none": the driver pixel as learnt; "auto" (default): probe with the driver pixel on a fixtured
    # board, else none (``attitude_mode``)
    attitude: str = "auto"


@dataclass
class Calibration:
    nine_point: str = "procedure"     # "procedure" or a path to a saved calibration JSON
    offset: str = "pixel"             # camera->driver offset: "pixel" (the driver pixel, issue 15), "procedure", "map" (+ far coupon) or "nominal"


def _default_camera() -> CameraConfig:
    """The paper's 10 MP camera. The station honours every CameraConfig field or refuses it
    (``cell.scenario_checks.check_camera``). ``X_PB`` is relative to the drawing's camera
    mount ``camera_optical`` on the tool (an eye-in-hand camera), so a non-identity X_PB is a
    mounting offset the controller does not know about; clipping and background are those the
    station has always rendered with."""
    cam = CameraConfig(name="camera", width=3664, height=2748, fps=8.0, renderer_name="vtk",
                       focal=CameraConfig.FocalLength(x=8571.43, y=8571.43),
                       clipping_near=0.01, clipping_far=5.0, z_near=0.011, z_far=4.9)
    cam.X_PB.base_frame = "camera_optical"
    cam.background.set(0.1, 0.1, 0.1, 1.0)
    return cam


@dataclass
class Scenario:
    base: str = ""                                 # scenario this one overrides: shipped name, file (next to this one) or FILE:NAME
    panel: str = "paper_plate"                     # a name in models/panels/ or a file path (next to the scenario file)
    plate: PlatePlacement = field(default_factory=PlatePlacement)
    arm_errors: ArmErrors = field(default_factory=ArmErrors)
    camera: CameraConfig = field(default_factory=_default_camera)
    camera_noise: CameraNoise = field(default_factory=CameraNoise)
    laser: Laser = field(default_factory=Laser)
    screwdriver: Screwdriver = field(default_factory=Screwdriver)
    servo: Servo = field(default_factory=Servo)
    calibration: Calibration = field(default_factory=Calibration)
    faults: typing.List[Fault] = field(default_factory=list)
    plant_config: MultibodyPlantConfig = field(default_factory=lambda: MultibodyPlantConfig(
        time_step=0.002, discrete_contact_approximation="sap"))
    simulator_config: SimulatorConfig = field(default_factory=lambda: SimulatorConfig(
        target_realtime_rate=0.0, publish_every_time_step=False))
    fov_margin_mm: float = 1.0
    holes: typing.List[str] = field(default_factory=list)   # screw only these ids (plan order); empty = all
    max_holes: int = 0                             # 0 = every hole; else the first N in plan order
    random_seed: int = 0
    latency: Latency = field(default_factory=Latency)   # simulated compute time (cell/latency.py)
    board: Board = field(default_factory=Board)         # fixtured (default) or loose on its carrier (cell/board.py)
    process: str = "paper"                         # "fast" (overlaps, encoder settling, holes in batches per J6
                                                   # half turn), "fast_single" (the same, one hole per half turn)
                                                   # or "paper" (the paper's waits)
    sequence: str = "optimised"                    # "optimised" (predicted-cycle order) or "row" (the paper's row order)


FAULT_KINDS = ("missing_screw", "cross_thread", "occluded_hole", "missing_hole", "already_filled",
               "worn_thread", "dropped_frame", "laser_dropout")


def attitude_mode(s: "Scenario") -> str:
    """``servo.attitude`` as the cell runs it: ``auto`` is the probe wherever it applies -- the
    driver pixel (it corrects that pixel) on a fixtured board (a loose board moves under the
    laser between its holes) -- else none."""
    a = s.servo.attitude
    if a != "auto":
        return a
    return "probe" if s.calibration.offset == "pixel" and s.board.fixtured else "none"


def scenario_names(path: Path = SCENARIOS_FILE) -> list[str]:
    node = _compose(read_text_utf8(path), str(path))
    if not isinstance(node, yaml.MappingNode):
        return []
    return [key.value for key, _ in node.value]


def scenario_label(spec) -> str:
    """How a run names its scenario in its report, run.json and errors: the name or file given,
    or for an already loaded Scenario the ``label`` the caller gave it (not its repr)."""
    if isinstance(spec, Scenario):
        return str(getattr(spec, "label", "") or "scenario")
    return str(spec)


def load_scenario(spec, text: str | None = None, panel: str | None = None) -> Scenario:
    """``spec`` is a scenario name from models/scenarios/scenarios.yaml, a YAML file holding one
    scenario, ``FILE:NAME`` for a named scenario inside a file of several, or an already loaded
    ``Scenario`` (returned as a copy). ``text`` is a YAML string applied over it, typed (the
    CLI's ``--scenario-text``; its relative paths resolve against the working directory).
    ``panel``: the panel file this cell is used on instead of its own (``plan PANEL``), set
    before validation, so that ``holes:`` and ``faults:`` are checked against that panel."""
    if isinstance(spec, Scenario):
        scenario, source = copy.deepcopy(spec), "scenario"
    else:
        scenario, source = _load_layer(str(spec), None, ())
    if text:
        node = _compose(text, "--scenario-text")
        if _mapping_get(node, "base") is not None:
            raise InputError("--scenario-text", "base", "give the base with --scenario; the text overrides it")
        scenario = _typed(scenario, "--scenario-text", node, data=text)
        _resolve_paths(scenario, node, Path.cwd(), "--scenario-text")
        source = f"{source} + --scenario-text"
    if panel is not None:
        scenario.panel = str(Path(panel).resolve()) if Path(panel).exists() else str(panel)
    validate_scenario(scenario, source)
    return scenario


def _load_layer(spec: str, relative_to: Path | None, chain: tuple, found=None) -> tuple[Scenario, str]:
    """Load one scenario (and, first, its ``base:`` chain). Returns (scenario, source label)."""
    path, child, node = found or _find(spec, relative_to)
    source = f"{path}" + (f":{child}" if child else "")
    key = (str(path.resolve()), child)
    base_node = _mapping_get(node, "base")
    if isinstance(base_node, yaml.ScalarNode) and base_node.value in ("", "~", "null"):
        base_node = None      # a dumped, resolved scenario says base: ''
    defaults = Scenario()
    if base_node is not None:
        if not isinstance(base_node, yaml.ScalarNode):
            raise InputError(source, "base", "must name a scenario (a shipped name, a file or FILE:NAME)")
        try:
            base_found = _find(base_node.value, path.parent)
        except InputError as e:
            raise InputError(source, "base", f"{base_node.value!r}: {e.message}") from None
        if (str(base_found[0].resolve()), base_found[1]) in chain + (key,):
            raise InputError(source, "base", f"{base_node.value!r} loops back to a scenario of this chain")
        defaults, _ = _load_layer(base_node.value, path.parent, chain + (key,), base_found)
    scenario = _typed(defaults, source, node, filename=str(path), child=child)
    _resolve_paths(scenario, node, path.parent, source)
    scenario.base = ""     # resolved: the loaded scenario holds every field itself
    return scenario, source


def _find(spec: str, relative_to: Path | None):
    """(file, child name or None, YAML node) of a scenario spec."""
    path, child = _resolve(spec, relative_to)
    source = f"{path}" + (f":{child}" if child else "")
    node = _compose(read_text_utf8(path), source)
    if child is not None:
        node = _mapping_get(node, child)
        if node is None:
            known = ", ".join(scenario_names(path))
            raise InputError(str(path), None, f"no scenario named {child!r} (known: {known})")
    if node is not None and not isinstance(node, yaml.MappingNode):
        if isinstance(node, yaml.ScalarNode) and node.value in ("", "~", "null"):
            node = None
        else:
            raise InputError(source, None, "a scenario must be a mapping of fields")
    return path, child, node


def _typed(defaults: Scenario, source: str, node, data: str | None = None, filename: str | None = None,
           child: str | None = None) -> Scenario:
    """yaml_load_typed over ``defaults``, every failure as one line naming the field."""
    kwargs = dict(schema=Scenario, defaults=defaults)
    if data is not None:
        kwargs["data"] = data
    else:
        kwargs["filename"] = filename
        if child is not None:
            kwargs["child_name"] = child
    if node is None:       # an empty scenario: the base as it is
        return copy.deepcopy(defaults)
    try:
        return yaml_load_typed(**kwargs)
    except Exception as e:  # unknown keys, wrong types, bad tags
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        if "were unknown to the schema" in msg:
            keys = [k.value for k, _ in node.value] if isinstance(node, yaml.MappingNode) else []
            if keys and child is None and all(isinstance(v, yaml.MappingNode) for _, v in node.value) \
                    and not set(keys) & set(Scenario.__dataclass_fields__):
                raise InputError(source, None, f"this file holds several scenarios ({', '.join(keys[:6])}"
                                               f"{', ...' if len(keys) > 6 else ''}): name one as FILE:NAME") from None
            names = msg.split("[", 1)[-1].split("]", 1)[0].replace("'", "")
            where = _locate(node, defaults, want_unknown=True)
            field_name = ".".join(where + [names]) if where else names
            raise InputError(source, field_name, "unknown scenario key") from None
        if "incompatible function arguments" in msg or "incompatible constructor arguments" in msg:
            msg = "wrong type or shape for this field"       # pybind's overload list says no more
        where = _locate(node, defaults)
        raise InputError(source, ".".join(where) or None, f"bad value: {msg[:160]}") from None


def _locate(node, defaults, prefix=(), want_unknown=False) -> list:
    """The deepest key path under ``node`` whose value alone fails to load (for error lines)."""
    if not isinstance(node, yaml.MappingNode):
        return list(prefix)
    for k, v in node.value:
        path = prefix + (k.value,)
        doc = v
        for name in reversed(path):
            doc = yaml.MappingNode("tag:yaml.org,2002:map", [(yaml.ScalarNode("tag:yaml.org,2002:str", name), doc)])
        try:
            yaml_load_typed(schema=Scenario, data=yaml.serialize(doc), defaults=copy.deepcopy(defaults))
        except Exception:
            return _locate(v, defaults, path, want_unknown) if isinstance(v, yaml.MappingNode) else list(path if not want_unknown else prefix)
    return list(prefix)


def _resolve_paths(scenario: Scenario, node, directory: Path, source: str) -> None:
    """Paths this layer sets resolve next to its file (shipped panel names stay names)."""
    if _mapping_get(node, "panel") is not None:
        scenario.panel = resolve_panel_ref(scenario.panel, directory, source)


def resolve_panel_ref(ref: str, directory: Path, source: str = "scenario") -> str:
    """A shipped panel name stays a name; anything else is a file, relative to ``directory``."""
    looks_like_path = "/" in ref or "\\" in ref or Path(ref).suffix in (".yaml", ".yml")
    if not looks_like_path and (PANELS_DIR / f"{ref}.yaml").is_file():
        return ref
    p = Path(ref).expanduser()
    if not p.is_absolute():
        p = directory / p
    if p.is_file():
        return str(p.resolve())
    if not looks_like_path:
        raise InputError(source, "panel", f"no shipped panel {ref!r} and no file {p}")
    where = "the working directory" if source == "--scenario-text" else "the scenario file"
    raise InputError(source, "panel", f"no such panel file {p} (relative paths resolve next to {where})")


def _resolve(spec: str, relative_to: Path | None = None):
    """(file, child name or None) for a spec; relative files first next to ``relative_to``."""
    def find(f):
        p = Path(f).expanduser()
        if relative_to is not None and not p.is_absolute() and (relative_to / p).is_file():
            return relative_to / p
        return p if p.is_file() else None

    p = Path(spec)
    if p.suffix.lower() in (".yaml", ".yml"):
        f = find(spec)
        if f is not None:
            return f, None
    if ":" in spec:
        f, name = spec.rsplit(":", 1)
        found = find(f) if f else None
        if found is not None:
            return found, name
    looks_like_file = p.suffix.lower() in (".yaml", ".yml") or "/" in spec or p.is_dir()
    if ":" in spec and not looks_like_file:
        f = spec.rsplit(":", 1)[0]
        looks_like_file = Path(f).suffix.lower() in (".yaml", ".yml") or "/" in f
    if looks_like_file:
        what = "is a folder, not a scenario file" if p.is_dir() else "no such scenario file"
        raise InputError(spec, None, what + (f" (looked next to {relative_to})" if relative_to and not p.is_dir() else ""))
    return SCENARIOS_FILE, spec


def panel_path(scenario: "Scenario") -> Path:
    p = Path(scenario.panel)
    if p.is_file():
        return p
    q = PANELS_DIR / f"{scenario.panel}.yaml"
    if q.is_file():
        return q
    raise InputError(scenario.panel, "panel", "no such panel file or shipped panel name")


def validate_scenario(s: Scenario, source: str) -> None:
    """Every field's value, one line per problem (see ``cell.scenario_checks``)."""
    from .scenario_checks import check_scenario

    check_scenario(s, source)
