"""The 6R arm: a UR5e-class DH table, its perturbation, forward kinematics and URDF generator.

The same generator writes the nominal arm (what the controller believes) and a perturbed
"true" arm (what the simulator moves), so absolute positioning error comes from real
kinematic differences -- link lengths, twists and encoder zero offsets -- as on a real robot.

Convention: standard (distal) DH, T_i = Rz(theta_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
LINK_NAMES = ("base_link",) + tuple(f"link{i}" for i in range(1, 7))
FLANGE = "flange"


@dataclass(frozen=True)
class DhRow:
    a: float            # m
    d: float            # m
    alpha: float        # rad
    theta_offset: float = 0.0  # rad: encoder zero offset (0 for the nominal arm)


@dataclass(frozen=True)
class JointLimits:
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]      # rad/s
    acceleration: tuple[float, ...]  # rad/s^2
    jerk: tuple[float, ...]          # rad/s^3
    effort: tuple[float, ...]        # Nm


# The published UR5e DH table.
UR5E_DH: tuple[DhRow, ...] = (
    DhRow(0.0, 0.1625, math.pi / 2),
    DhRow(-0.425, 0.0, 0.0),
    DhRow(-0.3922, 0.0, 0.0),
    DhRow(0.0, 0.1333, math.pi / 2),
    DhRow(0.0, 0.0997, -math.pi / 2),
    DhRow(0.0, 0.0996, 0.0),
)

UR5E_LIMITS = JointLimits(
    lower=(-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi),
    upper=(2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi),
    velocity=(math.pi,) * 6,                       # 180 deg/s
    acceleration=(8.0, 8.0, 8.0, 12.0, 12.0, 12.0),
    jerk=(60.0, 60.0, 60.0, 90.0, 90.0, 90.0),
    effort=(150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
)

# Masses (kg) of the UR5e links, for the dynamic model.
UR5E_MASSES = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
LINK_RADIUS = (0.06, 0.054, 0.045, 0.038, 0.038, 0.032)


def perturb_dh(dh, rng: np.random.Generator, sigma_length_m: float, sigma_angle_rad: float,
               sigma_encoder_rad: float | None = None) -> tuple[DhRow, ...]:
    """A "true" arm: every a and d gets N(0, sigma_length), every alpha and encoder zero
    N(0, sigma_angle) (or sigma_encoder for the zero offsets)."""
    if sigma_encoder_rad is None:
        sigma_encoder_rad = sigma_angle_rad
    out = []
    for row in dh:
        out.append(DhRow(
            a=row.a + rng.normal(0.0, sigma_length_m),
            d=row.d + rng.normal(0.0, sigma_length_m),
            alpha=row.alpha + rng.normal(0.0, sigma_angle_rad),
            theta_offset=row.theta_offset + rng.normal(0.0, sigma_encoder_rad),
        ))
    return tuple(out)


_EYE4 = np.eye(4)


def _rz(t):
    """Rz(t) as a 4x4 (filled into a copy of the identity: the same numbers as building it
    from nested lists, in a third of the time)."""
    c, s = math.cos(t), math.sin(t)
    R = _EYE4.copy()
    R[0, 0] = c
    R[0, 1] = -s
    R[1, 0] = s
    R[1, 1] = c
    return R


def _rx(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


_T = _trans


def dh_fixed_part(row: DhRow) -> np.ndarray:
    """Tz(d) Tx(a) Rx(alpha): the constant part of one DH link transform."""
    return _trans(row.a, 0.0, row.d) @ _rx(row.alpha)


_FIXED: dict = {}      # id(dh table) -> (the table, its rows' fixed parts, theta offsets)


def fixed_parts(dh) -> tuple:
    """(Tz(d) Tx(a) Rx(alpha) per row, theta_offset per row) of a DH table: constant per table,
    so computed once per table (a tuple of frozen rows; a list is recomputed every call, as it
    could change). The arrays are read-only: they are shared."""
    hit = _FIXED.get(id(dh))
    if hit is not None and hit[0] is dh:
        return hit[1], hit[2]
    parts = tuple(dh_fixed_part(row) for row in dh)
    for P in parts:
        P.setflags(write=False)
    offsets = tuple(row.theta_offset for row in dh)
    if isinstance(dh, tuple):
        if len(_FIXED) > 256:
            _FIXED.clear()
        _FIXED[id(dh)] = (dh, parts, offsets)
    return parts, offsets


def fk_flange(dh, q) -> np.ndarray:
    """4x4 pose of the flange in the arm base frame, by plain numpy DH products:
    T = prod_i Rz(q_i + offset_i) F_i, multiplied left to right exactly as written (the fixed
    parts F_i are cached per table, ``fixed_parts``; the products and their order are the
    direct formula's, so the result is bit for bit the same)."""
    return fk_flange_from(dh, q, 0, np.eye(4))


def fk_prefixes(dh, q) -> list:
    """The partial products of ``fk_flange``: element k is the product over the first k joints
    (element 0 the identity, the last the flange pose), each exactly the intermediate value
    ``fk_flange`` forms on its way (the same products in the same order)."""
    parts, offsets = fixed_parts(dh)
    T = np.eye(4)
    out = [T]
    for F, off, qi in zip(parts, offsets, q):
        T = T @ _rz(qi + off) @ F
        out.append(T)
    return out


def fk_flange_from(dh, q, k, T_k) -> np.ndarray:
    """``fk_flange(dh, q)`` given the product over the first k joints ``T_k`` (from
    ``fk_prefixes`` of a q equal to this one in joints 0..k-1): joints k.. multiplied on as
    ``fk_flange`` does, so the result is bit for bit ``fk_flange(dh, q)``. A finite-difference
    Jacobian column k re-multiplies only the joints from k on."""
    parts, offsets = fixed_parts(dh)
    T = T_k
    for i in range(k, min(len(parts), len(q))):
        T = T @ _rz(q[i] + offsets[i]) @ parts[i]
    return T


def _rpy_from_matrix(R) -> tuple[float, float, float]:
    """URDF rpy (fixed-axis X-Y-Z) of a rotation matrix."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _origin(T) -> str:
    r, p, y = _rpy_from_matrix(T[:3, :3])
    x, yy, z = T[:3, 3]
    return f'<origin xyz="{x:.9g} {yy:.9g} {z:.9g}" rpy="{r:.12g} {p:.12g} {y:.12g}"/>'


def link_inertia(row: DhRow, i: int):
    """(mass, centre of mass in the link frame, Ixx = Iyy, Izz): a solid cylinder per link."""
    m = UR5E_MASSES[i]
    r = LINK_RADIUS[i]
    h = max(abs(row.a), abs(row.d), 0.05)
    return m, np.array([row.a / 2, 0.0, row.d / 2]), m * (3 * r * r + h * h) / 12.0, 0.5 * m * r * r


LINK_RGBA = {"arm_grey": (0.75, 0.77, 0.80, 1.0), "arm_blue": (0.25, 0.45, 0.75, 1.0)}


@dataclass(frozen=True)
class Shape:
    """A primitive on a link: ``kind`` is "cylinder" (dims = radius, length; axis = local Z)
    or "box" (dims = x, y, z); ``X`` is its 4x4 pose in the link frame."""
    name: str
    kind: str
    dims: tuple
    X: np.ndarray
    color: str
    collision: bool = False


def link_shapes(row: DhRow, i: int) -> list[Shape]:
    """Primitive shapes along DH link i: a cylinder up d (joint-axis direction), one along a,
    and a joint housing. Collision cylinders are slimmer and shorter, so neighbours never touch."""
    radius = LINK_RADIUS[i]
    color = "arm_blue" if i % 2 else "arm_grey"
    pieces = []
    if abs(row.d) > 1e-6:
        pieces.append((_trans(0, 0, row.d / 2), abs(row.d)))
    if abs(row.a) > 1e-6:
        T = _trans(row.a / 2, 0, row.d) @ np.array([[0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1.0]])
        pieces.append((T, abs(row.a)))
    shapes = []
    for k, (T, length) in enumerate(pieces):
        shapes.append(Shape(f"v{k}", "cylinder", (radius, length), T, color))
        if i >= 1 and length > 2 * radius + 0.01:
            shapes.append(Shape(f"c{k}", "cylinder", (0.8 * radius, length - 2 * radius), T, color, collision=True))
    shapes.append(Shape(f"v{len(pieces)}", "cylinder", (radius, 2.2 * radius), np.eye(4), color))
    return shapes


def _shape_xml(shape: Shape) -> str:
    if shape.kind == "cylinder":
        geom = f'<geometry><cylinder radius="{shape.dims[0]:.5f}" length="{shape.dims[1]:.6f}"/></geometry>'
    else:
        geom = '<geometry><box size="{:.5f} {:.5f} {:.5f}"/></geometry>'.format(*shape.dims)
    if shape.collision:
        return f'<collision name="{shape.name}">{_origin(shape.X)}{geom}</collision>'
    return f'<visual name="{shape.name}">{_origin(shape.X)}{geom}<material name="{shape.color}"/></visual>'


def arm_urdf(dh=UR5E_DH, name: str = "arm", limits: JointLimits = UR5E_LIMITS) -> str:
    """URDF text for the arm (for other tools; the plant itself is built by
    ``models.robot.add_arm_and_tool`` from the same tables). Link i's frame is DH frame i-1 rotated by joint i; the joint's
    fixed origin is the previous link's Tz(d) Tx(a) Rx(alpha) followed by Rz(encoder offset).
    The `flange` link carries the tool flange frame (Z out of the flange)."""
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">',
             '<material name="arm_grey"><color rgba="0.75 0.77 0.80 1"/></material>',
             '<material name="arm_blue"><color rgba="0.25 0.45 0.75 1"/></material>',
             '<link name="base_link"><inertial><mass value="4.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>',
             '  <visual><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.08"/></geometry><material name="arm_grey"/></visual>',
             '</link>']
    prev = "base_link"
    prev_fixed = np.eye(4)
    for i, row in enumerate(dh):
        link = LINK_NAMES[i + 1]
        m, com, ixx, izz = link_inertia(row, i)
        parts.append(
            f'<link name="{link}"><inertial><origin xyz="{com[0]:.6g} {com[1]:.6g} {com[2]:.6g}" rpy="0 0 0"/>'
            f'<mass value="{m}"/><inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{ixx:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>\n      '
            + "\n      ".join(_shape_xml(sh) for sh in link_shapes(row, i)) + "\n</link>")
        origin = prev_fixed @ _rz(row.theta_offset)
        parts.append(
            f'<joint name="{JOINT_NAMES[i]}" type="revolute"><parent link="{prev}"/><child link="{link}"/>'
            f'{_origin(origin)}<axis xyz="0 0 1"/>'
            f'<limit lower="{limits.lower[i]:.9g}" upper="{limits.upper[i]:.9g}" velocity="{limits.velocity[i]:.9g}" effort="{limits.effort[i]:.9g}"/>'
            f'<dynamics damping="0.5"/></joint>')
        parts.append(
            f'<transmission name="t{i + 1}"><type>transmission_interface/SimpleTransmission</type>'
            f'<joint name="{JOINT_NAMES[i]}"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>'
            f'<actuator name="{JOINT_NAMES[i]}_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>')
        prev = link
        prev_fixed = dh_fixed_part(row)
    parts.append('<link name="flange"/>')
    parts.append(f'<joint name="flange_joint" type="fixed"><parent link="{prev}"/><child link="flange"/>{_origin(prev_fixed)}</joint>')
    parts.append("</robot>\n")
    return "\n".join(parts)


def dh_from_params(params: dict) -> tuple[DhRow, ...]:
    """Build a table from {'a': [...], 'd': [...], 'alpha': [...], 'theta_offset': [...]}."""
    n = len(params["a"])
    off = params.get("theta_offset", [0.0] * n)
    return tuple(DhRow(float(params["a"][i]), float(params["d"][i]), float(params["alpha"][i]), float(off[i])) for i in range(n))


def with_offsets(dh, offsets) -> tuple[DhRow, ...]:
    return tuple(replace(r, theta_offset=r.theta_offset + float(o)) for r, o in zip(dh, offsets))
