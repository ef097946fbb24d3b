"""The typed Scenario: everything that varies between simulated cells, loaded from YAML.

Style after Drake's ``examples/hardware_sim``: one dataclass tree, ``yaml_load_typed`` with
named variants (``models/scenarios/scenarios.yaml``), Drake's own config types where they
exist (``CameraConfig``, ``MultibodyPlantConfig``, ``SimulatorConfig``), and the random seed in
the scenario so that a run is reproducible.
"""

import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig

from models import PANELS_DIR, SCENARIOS_DIR
from models.errors import InputError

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


@dataclass
class Calibration:
    nine_point: str = "procedure"     # "procedure" or a path to a saved calibration JSON
    offset: str = "procedure"         # camera->driver offset: "procedure" or "nominal"


@dataclass
class Scenario:
    panel: str = "paper_plate"                     # a name in models/panels/ or a file path
    plate: PlatePlacement = field(default_factory=PlatePlacement)
    arm_errors: ArmErrors = field(default_factory=ArmErrors)
    camera: CameraConfig = field(default_factory=lambda: CameraConfig(
        name="camera", width=3664, height=2748, fps=8.0, renderer_name="vtk",
        focal=CameraConfig.FocalLength(x=8571.43, y=8571.43)))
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


FAULT_KINDS = ("missing_screw", "cross_thread", "occluded_hole", "missing_hole", "already_filled",
               "worn_thread", "dropped_frame", "laser_dropout")


def scenario_names() -> list[str]:
    import yaml

    node = yaml.compose(SCENARIOS_FILE.read_text())  # compose: Drake's !tags need no constructor
    return [key.value for key, _ in node.value]


def load_scenario(spec: str) -> Scenario:
    """``spec`` is a scenario name from models/scenarios/scenarios.yaml, a YAML file holding one
    scenario, or ``FILE:NAME`` for a named scenario inside a file of several."""
    path, child = _resolve(spec)
    try:
        if child is None:
            scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=Scenario())
        else:
            scenario = yaml_load_typed(schema=Scenario, filename=str(path), child_name=child, defaults=Scenario())
    except KeyError as e:
        raise InputError(str(path), None, f"no scenario named {e.args[0]!r} (known: {', '.join(scenario_names())})") from None
    except RuntimeError as e:
        msg = str(e)
        field_name = None
        if "were unknown to the schema" in msg:
            field_name = msg.split("[", 1)[-1].split("]", 1)[0].strip("'")
            msg = "unknown scenario key"
        raise InputError(f"{path}" + (f":{child}" if child else ""), field_name, msg) from None
    except Exception as e:  # malformed YAML and type errors
        raise InputError(str(path), None, f"malformed scenario: {e}") from None
    validate_scenario(scenario, f"{path}" + (f":{child}" if child else ""))
    return scenario


def _resolve(spec: str):
    p = Path(spec)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return p, None
    if ":" in spec:
        f, name = spec.rsplit(":", 1)
        if Path(f).is_file():
            return Path(f), name
    if p.suffix in (".yaml", ".yml"):
        raise InputError(spec, None, "no such scenario file")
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
    def positive(name, value):
        if not (value > 0):
            raise InputError(source, name, f"must be > 0, got {value}")

    def non_negative(name, value):
        if not (value >= 0):
            raise InputError(source, name, f"must be >= 0, got {value}")

    if len(s.plate.nominal_xyz_m) != 3:
        raise InputError(source, "plate.nominal_xyz_m", "needs 3 numbers")
    for name in ("max_xy_error_mm", "max_yaw_error_deg", "max_tilt_error_deg"):
        non_negative(f"plate.{name}", getattr(s.plate, name))
    for f in dataclasses.fields(ArmErrors):
        non_negative(f"arm_errors.{f.name}", getattr(s.arm_errors, f.name))
    positive("camera.width", s.camera.width)
    positive("camera.height", s.camera.height)
    positive("laser.max_range_m", s.laser.max_range_m)
    non_negative("laser.noise_sigma_mm", s.laser.noise_sigma_mm)
    if s.screwdriver.feed not in ("blow_feed", "presenter"):
        raise InputError(source, "screwdriver.feed", f"must be blow_feed or presenter, got {s.screwdriver.feed!r}")
    positive("servo.tolerance_mm", s.servo.tolerance_mm)
    positive("servo.max_iterations", s.servo.max_iterations)
    if s.holes:
        from models.panel import load_panel

        ids = set(load_panel(panel_path(s)).hole_ids)
        for i, h in enumerate(s.holes):
            if h not in ids:
                raise InputError(source, f"holes[{i}]", f"no hole {h!r} on the panel")
    for i, fault in enumerate(s.faults):
        if fault.kind not in FAULT_KINDS:
            raise InputError(source, f"faults[{i}].kind", f"unknown fault {fault.kind!r} (known: {', '.join(FAULT_KINDS)})")
    panel_path(s)
