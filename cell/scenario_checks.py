"""Scenario validation: every field's value, and Drake's config types field by field.

Each problem is one line naming the scenario and the field (``InputError``). The camera is
checked against what the station can honour: a field the station cannot honour is refused
here rather than silently ignored.
"""
from __future__ import annotations

import dataclasses
import math

from models.errors import InputError

# Frames rigidly on the tool body an eye-in-hand camera may be placed relative to (X_PB.base_frame).
CAMERA_BASE_FRAMES = ("camera_optical", "tool_flange", "laser_beam", "driver_axis", "flange")
RENDERER_CLASSES = ("", "RenderEngineVtk", "RenderEngineGl")
CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
CONTACT_APPROXIMATIONS = ("", "tamsi", "sap", "similar", "lagged")
MAX_CAMERA_PIXELS = 100_000_000   # 100 MP: 400 MB a frame as RGBA
MAX_PLANT_STEP_S = 0.05      # a plant step longer than this cannot resolve the arm's settle (measured to 10 ms)


def check_scenario(s, source: str) -> None:
    from .scenario import ArmErrors, CameraNoise, FAULT_KINDS, panel_path

    def positive(name, value):
        if not (isinstance(value, (int, float)) and value > 0 and math.isfinite(value)):
            raise InputError(source, name, f"must be > 0, got {value}")

    def non_negative(name, value):
        if not (isinstance(value, (int, float)) and value >= 0 and math.isfinite(value)):
            raise InputError(source, name, f"must be >= 0, got {value}")

    if s.base:
        raise InputError(source, "base", "a loaded scenario holds its base already (load it with load_scenario)")
    if len(s.plate.nominal_xyz_m) != 3 or not all(math.isfinite(v) for v in s.plate.nominal_xyz_m):
        raise InputError(source, "plate.nominal_xyz_m", "needs 3 finite numbers (m)")
    for name in ("max_xy_error_mm", "max_yaw_error_deg", "max_tilt_error_deg"):
        non_negative(f"plate.{name}", getattr(s.plate, name))
    if not math.isfinite(s.plate.nominal_yaw_deg):
        raise InputError(source, "plate.nominal_yaw_deg", f"must be finite, got {s.plate.nominal_yaw_deg}")
    for f in dataclasses.fields(ArmErrors):
        non_negative(f"arm_errors.{f.name}", getattr(s.arm_errors, f.name))
    for f in dataclasses.fields(CameraNoise):
        non_negative(f"camera_noise.{f.name}", getattr(s.camera_noise, f.name))
    positive("camera_noise.exposure", s.camera_noise.exposure)
    check_camera(s.camera, source)
    from .board import check_board

    check_board(s.board, source)
    positive("laser.min_range_m", s.laser.min_range_m)
    positive("laser.max_range_m", s.laser.max_range_m)
    if s.laser.min_range_m >= s.laser.max_range_m:
        raise InputError(source, "laser.min_range_m", f"must be below laser.max_range_m ({s.laser.max_range_m})")
    non_negative("laser.noise_sigma_mm", s.laser.noise_sigma_mm)
    if not (s.laser.no_return <= 0):
        raise InputError(source, "laser.no_return", f"must be <= 0 (no real range), got {s.laser.no_return}")
    sd = s.screwdriver
    if sd.feed not in ("blow_feed", "presenter"):
        raise InputError(source, "screwdriver.feed", f"must be blow_feed or presenter, got {sd.feed!r}")
    positive("screwdriver.slide_speed_m_s", sd.slide_speed_m_s)
    positive("screwdriver.spindle_rpm", sd.spindle_rpm)
    from models.screw_sizes import screw_size

    for i, f in enumerate(sd.feeders):
        screw_size(f.size, source, f"screwdriver.feeders[{i}].size")
        if len(f.position_mm) != 2:
            raise InputError(source, f"screwdriver.feeders[{i}].position_mm", "needs 2 numbers (x, y in {F}, mm)")
    v = s.servo
    positive("servo.tolerance_mm", v.tolerance_mm)
    positive("servo.accept_mm", v.accept_mm)
    if v.accept_mm < v.tolerance_mm:
        raise InputError(source, "servo.accept_mm", f"must be >= servo.tolerance_mm ({v.tolerance_mm})")
    positive("servo.max_iterations", v.max_iterations)
    non_negative("servo.target_iterations", v.target_iterations)
    non_negative("servo.max_retries", v.max_retries)
    non_negative("servo.settle_s", v.settle_s)
    non_negative("servo.roi_half_mm", v.roi_half_mm)
    if v.attitude not in ("auto", "none", "probe"):
        raise InputError(source, "servo.attitude", f"must be auto, none or probe, got {v.attitude!r}")
    if v.attitude == "probe" and s.calibration.offset != "pixel":
        raise InputError(source, "servo.attitude", "probe corrects the driver pixel: needs calibration.offset: pixel")
    if v.attitude == "probe" and not s.board.fixtured:
        raise InputError(source, "servo.attitude", "probe reads the face between holes: needs a fixtured board "
                                                   "(board.fixtured: true)")
    if s.calibration.nine_point != "procedure":
        raise InputError(source, "calibration.nine_point", f"only 'procedure' is implemented, got {s.calibration.nine_point!r}")
    if s.calibration.offset not in ("procedure", "nominal", "map", "pixel"):
        raise InputError(source, "calibration.offset", f"must be procedure, pixel, map or nominal, got {s.calibration.offset!r}")
    s.latency.validate(source)
    if not (s.plate.max_yaw_error_deg <= 180.0):
        raise InputError(source, "plate.max_yaw_error_deg", f"must be <= 180 (a half turn), got {s.plate.max_yaw_error_deg}")
    for i, f in enumerate(sd.feeders):
        if not all(math.isfinite(float(v)) for v in f.position_mm):
            raise InputError(source, f"screwdriver.feeders[{i}].position_mm", f"must be finite, got {list(f.position_mm)}")
    check_plant_config(s.plant_config, source)
    check_simulator_config(s.simulator_config, source)
    non_negative("fov_margin_mm", s.fov_margin_mm)
    non_negative("max_holes", s.max_holes)
    if s.process not in ("fast", "paper", "fast_single"):
        raise InputError(source, "process", f"must be fast, fast_single or paper, got {s.process!r}")
    if s.sequence not in ("optimised", "row"):
        raise InputError(source, "sequence", f"must be optimised or row, got {s.sequence!r}")
    non_negative("random_seed", s.random_seed)
    from models.panel import load_panel

    panel = load_panel(panel_path(s))      # read once: the hole ids and the plate's thickness
    ids = set(panel.hole_ids)
    for i, h in enumerate(s.holes):
        if h not in ids:
            raise InputError(source, f"holes[{i}]", f"no hole {h!r} on the panel")
    for i, fault in enumerate(s.faults):
        if fault.kind not in FAULT_KINDS:
            raise InputError(source, f"faults[{i}].kind", f"unknown fault {fault.kind!r} (known: {', '.join(FAULT_KINDS)})")
        if fault.kind in ("dropped_frame", "laser_dropout"):
            if fault.index < 0:
                raise InputError(source, f"faults[{i}].index", f"{fault.kind} needs the frame/reading number (index >= 0)")
        elif fault.hole_id not in ids:
            raise InputError(source, f"faults[{i}].hole_id", f"no hole {fault.hole_id!r} on the panel")
    _plate_above_table(s, source, panel)


def _plate_above_table(s, source, panel) -> None:
    """The plate's working face ({F}, ``plate.nominal_xyz_m``) stands on its fixture, which stands
    on the table (z = 0): a face lower than thickness + fixture puts them into the table, and the
    plan's driver stops would drive the bit into it (a pose written in mm, or for another plate)."""
    from models.robot import FIXTURE_HEIGHT

    z = float(s.plate.nominal_xyz_m[2])
    low = panel.thickness_mm * 1e-3 + FIXTURE_HEIGHT
    if z < low - 1e-3:
        raise InputError(source, "plate.nominal_xyz_m", f"the working face at z = {z:.4f} m puts the plate and its "
                                                         f"{FIXTURE_HEIGHT * 1e3:.0f} mm fixture into the table (z = 0): "
                                                         f"it must be at least {low:.4f} m (plate thickness + fixture)")


def check_camera(c, source: str) -> None:
    """Every CameraConfig field is honoured by the station, or refused here."""
    from pydrake.systems.sensors import CameraConfig

    f = "camera."
    if c.name != "camera":
        raise InputError(source, f + "name", f"the station has one camera, its ports named camera.*; got {c.name!r}")
    for name in ("width", "height"):
        if not (getattr(c, name) > 0):
            raise InputError(source, f + name, f"must be > 0, got {getattr(c, name)}")
    if c.width * c.height > MAX_CAMERA_PIXELS:
        raise InputError(source, f + "width", f"{c.width} x {c.height} is above the {MAX_CAMERA_PIXELS / 1e6:.0f} MP the "
                                              "station renders (a frame is held as RGBA, 4 bytes a pixel)")
    if isinstance(c.focal, CameraConfig.FocalLength):
        for k in ("x", "y"):
            val = getattr(c.focal, k)
            if val is not None and not (val > 0):
                raise InputError(source, f"{f}focal.{k}", f"must be > 0 (pixels), got {val}")
    else:
        for k in ("x", "y"):
            val = getattr(c.focal, k)
            if val is not None and not (0 < val < 180):
                raise InputError(source, f"{f}focal.{k}", f"field of view must be in (0, 180) degrees, got {val}")
    for k, n in (("center_x", c.width), ("center_y", c.height)):
        val = getattr(c, k)
        if val is not None and not (0 < val < n):
            raise InputError(source, f + k, f"principal point must lie in the image (0, {n}), got {val}")
    if not (0 < c.clipping_near < c.clipping_far):
        raise InputError(source, f + "clipping_near", f"need 0 < clipping_near < clipping_far, got {c.clipping_near}, {c.clipping_far}")
    if not (0 < c.z_near < c.z_far):
        raise InputError(source, f + "z_near", f"need 0 < z_near < z_far, got {c.z_near}, {c.z_far}")
    if c.X_PB.base_frame not in CAMERA_BASE_FRAMES:
        raise InputError(source, f + "X_PB.base_frame", f"the camera is eye-in-hand: name a tool frame ({', '.join(CAMERA_BASE_FRAMES)}), got {c.X_PB.base_frame!r}")
    for k in ("X_BC", "X_BD"):
        X = getattr(c, k)
        if X.base_frame:
            raise InputError(source, f + k + ".base_frame", "is relative to the camera body; leave base_frame unset")
        if not X.IsDeterministic():
            raise InputError(source, f + k, "must be deterministic (a random mounting belongs in X_PB)")
    if not c.renderer_name:
        raise InputError(source, f + "renderer_name", "must name a renderer")
    rc = c.renderer_class
    if isinstance(rc, str):
        if rc not in RENDERER_CLASSES:
            raise InputError(source, f + "renderer_class", f"must be one of {', '.join(repr(x) for x in RENDERER_CLASSES)} or a params struct, got {rc!r}")
        name = rc
    else:
        name = type(rc).__name__.replace("Params", "")
        if name == "RenderEngineGltfClient":
            raise InputError(source, f + "renderer_class", "a glTF render server is remote; screwcell renders locally (RenderEngineVtk or RenderEngineGl)")
    if name == "RenderEngineGl":
        from pydrake.geometry import kHasRenderEngineGl

        if not kHasRenderEngineGl:
            raise InputError(source, f + "renderer_class", "RenderEngineGl is not available in this Drake build")
    if not (c.fps > 0 and math.isfinite(c.fps)):
        raise InputError(source, f + "fps", f"must be > 0 (the triggered camera's maximum frame rate), got {c.fps}")
    for k in ("capture_offset", "output_delay"):
        if getattr(c, k) != 0.0:
            raise InputError(source, f + k, "not modelled: the camera is hardware-triggered by the controller "
                             "(its exposure and transfer time belong to the photo latency); set 0")
    if not c.rgb:
        raise InputError(source, f + "rgb", "the program needs the colour (grey) image: must be true")
    if c.show_rgb:
        raise InputError(source, f + "show_rgb", "the station renders headless (use simulate --meshcat or the playback)")
    default = CameraConfig()
    for k in ("lcm_bus", "do_compress"):
        if getattr(c, k) != getattr(default, k):
            raise InputError(source, f + k, "an LCM publishing field; screwcell publishes no LCM images")
    try:
        c.MakeCameras()
    except Exception as e:
        raise InputError(source, "camera", f"Drake refuses the camera: {str(e).splitlines()[0][:160]}") from None


def check_plant_config(p, source: str) -> None:
    if not (p.time_step > 0):
        raise InputError(source, "plant_config.time_step", f"must be > 0 (the station's PD-controlled arm needs a discrete plant), got {p.time_step}")
    if not (p.time_step <= MAX_PLANT_STEP_S):
        raise InputError(source, "plant_config.time_step", f"must be <= {MAX_PLANT_STEP_S} s (the controller ticks every 2 ms; "
                                                           f"the cell is measured at 2-10 ms, docs/sweep.md), got {p.time_step}")
    if p.contact_model not in CONTACT_MODELS:
        raise InputError(source, "plant_config.contact_model", f"must be one of {', '.join(CONTACT_MODELS)}, got {p.contact_model!r}")
    if p.discrete_contact_approximation not in CONTACT_APPROXIMATIONS:
        raise InputError(source, "plant_config.discrete_contact_approximation",
                         f"must be one of {', '.join(x or repr(x) for x in CONTACT_APPROXIMATIONS)}, got {p.discrete_contact_approximation!r}")
    for k in ("penetration_allowance", "stiction_tolerance", "sap_near_rigid_threshold"):
        if not (getattr(p, k) > 0):
            raise InputError(source, f"plant_config.{k}", f"must be > 0, got {getattr(p, k)}")
    if p.contact_surface_representation not in ("polygon", "triangle"):
        raise InputError(source, "plant_config.contact_surface_representation", f"must be polygon or triangle, got {p.contact_surface_representation!r}")


def check_simulator_config(c, source: str) -> None:
    from pydrake.systems.analysis import GetIntegrationSchemes

    schemes = GetIntegrationSchemes()
    if c.integration_scheme not in schemes:
        raise InputError(source, "simulator_config.integration_scheme", f"unknown scheme {c.integration_scheme!r} (known: {', '.join(schemes)})")
    if not (c.max_step_size > 0):
        raise InputError(source, "simulator_config.max_step_size", f"must be > 0, got {c.max_step_size}")
    if not (0 < c.accuracy <= 1):
        raise InputError(source, "simulator_config.accuracy", f"must be in (0, 1], got {c.accuracy}")
    if not (c.target_realtime_rate >= 0 and math.isfinite(c.target_realtime_rate)):
        raise InputError(source, "simulator_config.target_realtime_rate", f"must be >= 0 (0 = as fast as possible), got {c.target_realtime_rate}")
    if not (c.start_time >= 0 and math.isfinite(c.start_time)):
        raise InputError(source, "simulator_config.start_time", f"must be >= 0, got {c.start_time}")
