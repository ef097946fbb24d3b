"""The end effector on the flange: camera with ring light, laser distance sensor, and the
screw-locking device on a cylinder-driven prismatic slide.

All frames are given in the flange frame {f} (Z_f out of the flange, towards the work).
Every tool axis is parallel to Z_f, as in the paper's fixture design, and the three axes are
offset from each other in the flange plane. The camera and driver axes sit diametrically
opposite about the flange (joint 6) axis, at the same radius: the "offset move" from the
camera over a hole to the driver over it is then a half turn of joint 6 alone. Joints 1-5 do
not move, so the arm's absolute error -- millimetres, and different at every configuration --
is the same before and after the move and cancels; only the tool's own (calibrated) geometry
remains.

=================  =============================  ==========================================
frame              position in {f} (m)            meaning
=================  =============================  ==========================================
camera_optical     (0, +0.035, 0.060)             optical centre; +Z = optical axis, +X = image
                                                  column direction, +Y = image row direction
laser_beam         (-0.055, 0, 0.050)             beam origin; the beam runs along +Z
driver_axis        (0, -0.035, SLIDE_EXTENDED_Z)  bit tip with the slide extended (fixed frame)
slide joint        along +Z_f, 0 (retracted) .. SLIDE_STROKE (extended)
bit_tip            on the slide body, at (0, -0.035, SLIDE_RETRACTED_Z) when retracted
=================  =============================  ==========================================

With the flange WORKING_HEIGHT above the plate the camera is WORKING_DISTANCE from it, the
laser reads about LASER_NOMINAL_RANGE, and the extended bit tip just reaches the surface.
"""
from __future__ import annotations

import numpy as np

from .arm import Shape

CAMERA_OFFSET = np.array([0.0, 0.035, 0.060])
LASER_OFFSET = np.array([-0.055, 0.0, 0.050])
DRIVER_XY = np.array([0.0, -0.035])
SLIDE_STROKE = 0.030
SLIDE_RETRACTED_Z = 0.180
SLIDE_EXTENDED_Z = SLIDE_RETRACTED_Z + SLIDE_STROKE
WORKING_DISTANCE = 0.150                               # camera optical centre to plate
WORKING_HEIGHT = CAMERA_OFFSET[2] + WORKING_DISTANCE   # flange to plate surface: 0.21 m
LASER_NOMINAL_RANGE = WORKING_HEIGHT - LASER_OFFSET[2]  # 0.16 m
TOOL_MASS = 1.2
SLIDE_MASS = 0.35
SLIDE_VELOCITY_LIMIT = 0.2
SLIDE_EFFORT = 200.0

FRAME_NAMES = ("camera_optical", "laser_beam", "driver_axis", "bit_tip")
TOOL_RGBA = {"black": (0.08, 0.08, 0.09, 1.0), "alu": (0.70, 0.71, 0.72, 1.0), "light": (0.95, 0.95, 0.85, 1.0),
             "laser_red": (0.75, 0.1, 0.1, 1.0), "driver_blue": (0.15, 0.3, 0.6, 1.0)}


def _T(x, y, z):
    M = np.eye(4)
    M[:3, 3] = (x, y, z)
    return M


def tool_frame_offsets(errors_m=None) -> dict[str, np.ndarray]:
    """4x4 pose of each fixed tool frame in {f} (all axes parallel to the flange axes).

    ``errors_m`` optionally maps a frame name (camera_optical, laser_beam, driver_axis) to an
    xyz mounting error: the true tool of a simulated cell is never exactly the drawing."""
    errors_m = errors_m or {}
    frames = {
        "camera_optical": _T(*CAMERA_OFFSET),
        "laser_beam": _T(*LASER_OFFSET),
        "driver_axis": _T(DRIVER_XY[0], DRIVER_XY[1], SLIDE_EXTENDED_Z),
    }
    for name, e in errors_m.items():
        frames[name] = frames[name].copy()
        frames[name][:3, 3] += np.asarray(e, dtype=float)
    return frames


def tool_shapes() -> list[Shape]:
    """Primitives on the tool body (frame = {f})."""
    cx, cy, cz = CAMERA_OFFSET
    lx, ly, lz = LASER_OFFSET
    dx, dy = DRIVER_XY
    return [
        Shape("plate", "box", (0.16, 0.14, 0.01), _T(0, 0, 0.005), "alu"),
        Shape("camera_body", "box", (0.03, 0.03, 0.07), _T(cx, cy, cz - 0.045), "black"),
        Shape("lens", "cylinder", (0.012, 0.008), _T(cx, cy, cz - 0.004), "black"),
        Shape("ring_light", "cylinder", (0.022, 0.004), _T(cx, cy, cz - 0.002), "light"),
        Shape("laser_body", "box", (0.025, 0.02, 0.044), _T(lx, ly, lz - 0.022), "laser_red"),
        Shape("slide_rail", "box", (0.03, 0.02, 0.1), _T(dx, dy, 0.06), "alu"),
        Shape("tool_block", "box", (0.16, 0.14, 0.10), _T(0, 0, 0.06), "alu", collision=True),
    ]


def driver_shapes() -> list[Shape]:
    """Primitives on the sliding screwdriver body (frame = {f} when retracted)."""
    dx, dy = DRIVER_XY
    bit_len = SLIDE_RETRACTED_Z - 0.16
    return [
        Shape("motor", "cylinder", (0.014, 0.08), _T(dx, dy, 0.12), "driver_blue"),
        Shape("bit", "cylinder", (0.0015, bit_len), _T(dx, dy, 0.16 + bit_len / 2), "black"),
    ]


def end_effector_urdf(name: str = "tool", tool_errors_m=None) -> str:
    """URDF of the end effector (for other tools); its root link `tool_flange` is welded to
    the arm's flange. The plant is built by ``models.robot`` from the same tables;
    ``tool_errors_m`` are the true tool frames' mounting errors, as there."""
    from .arm import _shape_xml

    dx, dy = DRIVER_XY
    e_drv = np.asarray((tool_errors_m or {}).get("driver_axis", np.zeros(3)), dtype=float)
    mats = "\n  ".join(f'<material name="{k}"><color rgba="{" ".join(map(str, v))}"/></material>' for k, v in TOOL_RGBA.items())
    tool = "\n    ".join(_shape_xml(s) for s in tool_shapes())
    drv = "\n    ".join(_shape_xml(s) for s in driver_shapes())
    frames = "\n  ".join(f'<frame name="{n}" link="tool_flange" xyz="{X[0, 3]:.12g} {X[1, 3]:.12g} {X[2, 3]:.12g}" rpy="0 0 0"/>'
                         for n, X in tool_frame_offsets(tool_errors_m).items())
    return f"""<?xml version="1.0"?>
<robot name="{name}">
  {mats}
  <link name="tool_flange">
    <inertial><origin xyz="0 0 0.05"/><mass value="{TOOL_MASS}"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
    {tool}
  </link>
  {frames}
  <link name="driver">
    <inertial><origin xyz="{dx} {dy} 0.12"/><mass value="{SLIDE_MASS}"/><inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0001"/></inertial>
    {drv}
  </link>
  <frame name="bit_tip" link="driver" xyz="{dx + e_drv[0]:.12g} {dy + e_drv[1]:.12g} {SLIDE_RETRACTED_Z}" rpy="0 0 0"/>
  <joint name="slide" type="prismatic">
    <parent link="tool_flange"/><child link="driver"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="{SLIDE_STROKE}" velocity="{SLIDE_VELOCITY_LIMIT}" effort="{SLIDE_EFFORT}"/>
    <dynamics damping="5"/>
  </joint>
  <transmission name="slide_t"><type>transmission_interface/SimpleTransmission</type>
    <joint name="slide"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="slide_cylinder"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
</robot>
"""
