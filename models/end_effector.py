"""The end effector on the flange: camera with ring light, laser distance sensor, and the
screw-locking device on a cylinder-driven prismatic slide.

All frames are given in the flange frame {f} (Z_f out of the flange, towards the work).
Every tool axis is parallel to Z_f, as in the paper's fixture design, and the three axes are
offset from each other in the flange plane:

=================  =============================  ==========================================
frame              position in {f} (m)            meaning
=================  =============================  ==========================================
camera_optical     (0, +0.040, 0.060)             optical centre; +Z = optical axis, +X = image
                                                  column direction, +Y = image row direction
laser_beam         (-0.055, 0, 0.050)             beam origin; the beam runs along +Z
driver_axis        (0, -0.030, SLIDE_EXTENDED_Z)  bit tip with the slide extended (fixed frame)
slide joint        along +Z_f, 0 (retracted) .. SLIDE_STROKE (extended)
bit_tip            on the slide body, at (0, -0.030, SLIDE_RETRACTED_Z) when retracted
=================  =============================  ==========================================

With the flange WORKING_HEIGHT above the plate the camera is WORKING_DISTANCE from it, the
laser reads about LASER_NOMINAL_RANGE, and the extended bit tip just reaches the surface.
"""
from __future__ import annotations

import numpy as np

CAMERA_OFFSET = np.array([0.0, 0.040, 0.060])
LASER_OFFSET = np.array([-0.055, 0.0, 0.050])
DRIVER_XY = np.array([0.0, -0.030])
SLIDE_STROKE = 0.030
SLIDE_RETRACTED_Z = 0.180
SLIDE_EXTENDED_Z = SLIDE_RETRACTED_Z + SLIDE_STROKE
WORKING_DISTANCE = 0.150                               # camera optical centre to plate
WORKING_HEIGHT = CAMERA_OFFSET[2] + WORKING_DISTANCE   # flange to plate surface: 0.21 m
LASER_NOMINAL_RANGE = WORKING_HEIGHT - LASER_OFFSET[2]  # 0.16 m
TOOL_MASS = 1.2
SLIDE_MASS = 0.35

FRAME_NAMES = ("camera_optical", "laser_beam", "driver_axis", "bit_tip")


def tool_frame_offsets() -> dict[str, np.ndarray]:
    """4x4 pose of each fixed tool frame in {f} (all axes parallel to the flange axes)."""
    def T(p):
        M = np.eye(4)
        M[:3, 3] = p
        return M
    return {
        "camera_optical": T(CAMERA_OFFSET),
        "laser_beam": T(LASER_OFFSET),
        "driver_axis": T([DRIVER_XY[0], DRIVER_XY[1], SLIDE_EXTENDED_Z]),
    }


def end_effector_urdf(name: str = "tool") -> str:
    """URDF of the end effector; its root link `tool_flange` is welded to the arm's flange."""
    cx, cy, cz = CAMERA_OFFSET
    lx, ly, lz = LASER_OFFSET
    dx, dy = DRIVER_XY
    return f"""<?xml version="1.0"?>
<robot name="{name}">
  <material name="black"><color rgba="0.08 0.08 0.09 1"/></material>
  <material name="alu"><color rgba="0.70 0.71 0.72 1"/></material>
  <material name="light"><color rgba="0.95 0.95 0.85 1"/></material>
  <material name="laser_red"><color rgba="0.75 0.1 0.1 1"/></material>
  <material name="driver_blue"><color rgba="0.15 0.3 0.6 1"/></material>
  <link name="tool_flange">
    <inertial><origin xyz="0 0 0.05"/><mass value="{TOOL_MASS}"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
    <visual name="plate"><origin xyz="0 0 0.005"/><geometry><box size="0.16 0.14 0.01"/></geometry><material name="alu"/></visual>
    <visual name="camera_body"><origin xyz="{cx} {cy} {cz - 0.045}"/><geometry><box size="0.03 0.03 0.07"/></geometry><material name="black"/></visual>
    <visual name="lens"><origin xyz="{cx} {cy} {cz - 0.004}"/><geometry><cylinder radius="0.012" length="0.008"/></geometry><material name="black"/></visual>
    <visual name="ring_light"><origin xyz="{cx} {cy} {cz - 0.002}"/><geometry><cylinder radius="0.022" length="0.004"/></geometry><material name="light"/></visual>
    <visual name="laser_body"><origin xyz="{lx} {ly} {lz - 0.022}"/><geometry><box size="0.025 0.02 0.044"/></geometry><material name="laser_red"/></visual>
    <visual name="slide_rail"><origin xyz="{dx} {dy} 0.06"/><geometry><box size="0.03 0.02 0.1"/></geometry><material name="alu"/></visual>
    <collision name="tool_block"><origin xyz="0 0.0 0.06"/><geometry><box size="0.16 0.14 0.10"/></geometry></collision>
  </link>
  <frame name="camera_optical" link="tool_flange" xyz="{cx} {cy} {cz}" rpy="0 0 0"/>
  <frame name="laser_beam" link="tool_flange" xyz="{lx} {ly} {lz}" rpy="0 0 0"/>
  <frame name="driver_axis" link="tool_flange" xyz="{dx} {dy} {SLIDE_EXTENDED_Z}" rpy="0 0 0"/>
  <link name="driver">
    <inertial><origin xyz="{dx} {dy} 0.12"/><mass value="{SLIDE_MASS}"/><inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0001"/></inertial>
    <visual name="motor"><origin xyz="{dx} {dy} 0.12"/><geometry><cylinder radius="0.014" length="0.08"/></geometry><material name="driver_blue"/></visual>
    <visual name="bit"><origin xyz="{dx} {dy} {(0.16 + SLIDE_RETRACTED_Z) / 2}"/><geometry><cylinder radius="0.0015" length="{SLIDE_RETRACTED_Z - 0.16}"/></geometry><material name="black"/></visual>
  </link>
  <frame name="bit_tip" link="driver" xyz="{dx} {dy} {SLIDE_RETRACTED_Z}" rpy="0 0 0"/>
  <joint name="slide" type="prismatic">
    <parent link="tool_flange"/><child link="driver"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="{SLIDE_STROKE}" velocity="0.2" effort="200"/>
    <dynamics damping="5"/>
  </joint>
  <transmission name="slide_t"><type>transmission_interface/SimpleTransmission</type>
    <joint name="slide"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="slide_cylinder"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
</robot>
"""
