"""Put the arm, its end effector and the work into a MultibodyPlant.

Shared by the simulator (true arm), the controller (nominal arm) and the planner's IK, so that
all of them agree on frame names: ``base_link``, ``flange``, ``tool_flange``,
``camera_optical``, ``laser_beam``, ``driver_axis``, ``bit_tip``, ``plate`` (body, frame {F}
at corner a of the working face) and ``table``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arm import (FLANGE, JOINT_NAMES, LINK_NAMES, LINK_RGBA, UR5E_DH, UR5E_LIMITS, JointLimits, Shape, _rz, _T,
                  dh_fixed_part, link_inertia, link_shapes)
from .end_effector import (DRIVER_XY, SLIDE_MASS, SLIDE_RETRACTED_Z, SLIDE_STROKE, SLIDE_VELOCITY_LIMIT, SLIDE_EFFORT,
                           TOOL_MASS, TOOL_RGBA, driver_shapes, tool_frame_offsets, tool_shapes)

TABLE_SIZE = (1.4, 1.2, 0.05)      # m; its top face is the world z = 0 plane
TABLE_XY = (-0.35, 0.0)            # m; the table top's centre in the world (= robot base) frame
FIXTURE_HEIGHT = 0.020             # m; fixture block under the plate


@dataclass
class RobotInstances:
    arm: object
    tool: object


def _register_shapes(plant, body, shapes, palette, prefix):
    from pydrake.geometry import Box, Cylinder
    from pydrake.math import RigidTransform

    if not plant.geometry_source_is_registered():  # a kinematics-only plant (no SceneGraph)
        return
    for sh in shapes:
        geom = Cylinder(*sh.dims) if sh.kind == "cylinder" else Box(*sh.dims)
        X = RigidTransform(sh.X)
        name = f"{prefix}_{sh.name}"
        if sh.collision:
            plant.RegisterCollisionGeometry(body, X, geom, name, _friction())
        else:
            plant.RegisterVisualGeometry(body, X, geom, name, np.asarray(palette[sh.color], dtype=float))


def add_arm_and_tool(plant, dh=UR5E_DH, name: str = "arm", X_WBase=None,
                     limits: JointLimits = UR5E_LIMITS, tool_errors_m=None) -> RobotInstances:
    """Add the arm (nominal or perturbed DH table) and the end effector, built straight from
    the DH and tool tables with the MultibodyPlant API. (Drake's Parser registers the remote
    ``drake_models`` package on construction, which fails fast when DRAKE_ALLOW_NETWORK
    forbids downloads; building from the tables needs no parser at all. ``arm_urdf`` writes
    the same model as URDF for other tools, and a test checks the two agree.)"""
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import (FixedOffsetFrame, PrismaticJoint, RevoluteJoint, RotationalInertia,
                                        SpatialInertia, UnitInertia, WeldJoint)

    arm = plant.AddModelInstance(name)
    base = plant.AddRigidBody("base_link", arm, SpatialInertia(4.0, np.zeros(3), UnitInertia.SolidSphere(0.07)))
    _register_shapes(plant, base, [Shape("base", "cylinder", (0.075, 0.08), _T(0, 0, 0.04), "arm_grey")], LINK_RGBA, "base")
    plant.WeldFrames(plant.world_frame(), base.body_frame(), X_WBase if X_WBase is not None else RigidTransform())
    parent = base
    prev_fixed = np.eye(4)
    for i, row in enumerate(dh):
        m, com, ixx, izz = link_inertia(row, i)
        I_com = RotationalInertia(ixx, ixx, izz)
        body = plant.AddRigidBody(LINK_NAMES[i + 1], arm,
                                  SpatialInertia.MakeFromCentralInertia(m, com, I_com))
        _register_shapes(plant, body, link_shapes(row, i), LINK_RGBA, LINK_NAMES[i + 1])
        X_PJ = RigidTransform(prev_fixed @ _rz(row.theta_offset))
        jf = plant.AddFrame(FixedOffsetFrame(f"{JOINT_NAMES[i]}_parent", parent.body_frame(), X_PJ))
        joint = plant.AddJoint(RevoluteJoint(JOINT_NAMES[i], jf, body.body_frame(), [0, 0, 1], 0.5))
        joint.set_position_limits([limits.lower[i]], [limits.upper[i]])
        joint.set_velocity_limits([-limits.velocity[i]], [limits.velocity[i]])
        joint.set_acceleration_limits([-limits.acceleration[i]], [limits.acceleration[i]])
        plant.AddJointActuator(f"{JOINT_NAMES[i]}_motor", joint, limits.effort[i])
        parent = body
        prev_fixed = dh_fixed_part(row)
    flange = plant.AddFrame(FixedOffsetFrame(FLANGE, parent.body_frame(), RigidTransform(prev_fixed)))

    tool = plant.AddModelInstance(f"{name}_tool" if name != "arm" else "tool")
    tool_body = plant.AddRigidBody("tool_flange", tool, SpatialInertia.MakeFromCentralInertia(TOOL_MASS, [0, 0, 0.05], RotationalInertia(0.004, 0.004, 0.004)))
    plant.AddJoint(WeldJoint("tool_weld", flange, tool_body.body_frame(), RigidTransform()))
    _register_shapes(plant, tool_body, tool_shapes(), TOOL_RGBA, "tool")
    for fname, X in tool_frame_offsets(tool_errors_m).items():
        plant.AddFrame(FixedOffsetFrame(fname, tool_body.body_frame(), RigidTransform(X)))
    e_drv = np.asarray((tool_errors_m or {}).get("driver_axis", np.zeros(3)), dtype=float)
    driver = plant.AddRigidBody("driver", tool, SpatialInertia.MakeFromCentralInertia(
        SLIDE_MASS, [DRIVER_XY[0], DRIVER_XY[1], 0.12], RotationalInertia(5e-4, 5e-4, 1e-4)))
    _register_shapes(plant, driver, driver_shapes(), TOOL_RGBA, "driver")
    plant.AddFrame(FixedOffsetFrame("bit_tip", driver.body_frame(),
                                    RigidTransform([DRIVER_XY[0] + e_drv[0], DRIVER_XY[1] + e_drv[1], SLIDE_RETRACTED_Z])))
    slide = plant.AddJoint(PrismaticJoint("slide", tool_body.body_frame(), driver.body_frame(), [0, 0, 1], 0.0, SLIDE_STROKE, 5.0))
    slide.set_velocity_limits([-SLIDE_VELOCITY_LIMIT], [SLIDE_VELOCITY_LIMIT])
    plant.AddJointActuator("slide_cylinder", slide, SLIDE_EFFORT)
    return RobotInstances(arm=arm, tool=tool)


def add_table_and_fixture(plant, X_WF, width_m: float, height_m: float, thickness_m: float,
                          plate_visual_mesh: str | None = None, extra_visuals=None):
    """Add the table, the fixture block and the plate (welded; frame {F} = plate frame).

    ``X_WF`` is the pose of the workpiece frame {F} (corner a, Z out of the working face).
    Without a mesh the plate is a plain box (enough for the planner's collision checks).
    Returns the plate body.
    """
    from pydrake.geometry import Box, Mesh
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import SpatialInertia, UnitInertia

    inst = plant.AddModelInstance("work")
    has_geometry = plant.geometry_source_is_registered()
    # table: static, in world
    table = plant.AddRigidBody("table", inst, SpatialInertia(100.0, np.zeros(3), UnitInertia.SolidBox(*TABLE_SIZE)))
    X_WT = RigidTransform([TABLE_XY[0], TABLE_XY[1], -TABLE_SIZE[2] / 2])
    plant.WeldFrames(plant.world_frame(), table.body_frame(), X_WT)
    plate = plant.AddRigidBody("plate", inst, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(width_m, height_m, thickness_m)))
    plant.WeldFrames(plant.world_frame(), plate.body_frame(), X_WF)
    if not has_geometry:  # kinematics only: the frames are all a controller plant needs
        return plate
    table_shape = Box(*TABLE_SIZE)
    plant.RegisterVisualGeometry(table, RigidTransform(), table_shape, "table_visual", np.array([0.32, 0.30, 0.28, 1.0]))
    plant.RegisterCollisionGeometry(table, RigidTransform(), table_shape, "table_collision", _friction())
    centre = RigidTransform([width_m / 2, height_m / 2, -thickness_m / 2])
    plate_box = Box(width_m, height_m, thickness_m)
    plant.RegisterCollisionGeometry(plate, centre, plate_box, "plate_collision", _friction())
    if plate_visual_mesh:
        plant.RegisterVisualGeometry(plate, RigidTransform(), Mesh(plate_visual_mesh), "plate_visual", np.array([0.78, 0.79, 0.80, 1.0]))
    else:
        plant.RegisterVisualGeometry(plate, centre, plate_box, "plate_visual", np.array([0.78, 0.79, 0.80, 1.0]))
    for name, (X_PG, shape, rgba) in (extra_visuals or {}).items():
        plant.RegisterVisualGeometry(plate, X_PG, shape, name, np.asarray(rgba, dtype=float))
    # the fixture block under the plate is bolted to the table: one static body with it
    fixture = Box(width_m + 0.04, height_m + 0.04, FIXTURE_HEIGHT)
    X_W_fix = X_WF @ RigidTransform([width_m / 2, height_m / 2, -thickness_m - FIXTURE_HEIGHT / 2])
    X_T_fix = X_WT.inverse() @ X_W_fix
    plant.RegisterVisualGeometry(table, X_T_fix, fixture, "fixture_visual", np.array([0.2, 0.22, 0.25, 1.0]))
    plant.RegisterCollisionGeometry(table, X_T_fix, fixture, "fixture_collision", _friction())
    return plate


def _friction():
    from pydrake.multibody.plant import CoulombFriction

    return CoulombFriction(0.6, 0.5)


def default_plate_pose(width_m: float, height_m: float, thickness_m: float,
                       reach_m: float = 0.55, yaw: float = 0.0):
    """A nominal {F} in the world (= robot base frame). The UR-class arm reaches out along
    its base -X axis at q1 = 0, so the work sits there: the plate's long edge along world -Y,
    centred on the Y = 0 line, its far edge ``reach_m`` from the base; working face on top of
    the fixture. X_F = -Y_W, Y_F = +X_W, Z_F = +Z_W (yaw -90 deg)."""
    from pydrake.math import RigidTransform, RollPitchYaw

    z = FIXTURE_HEIGHT + thickness_m
    R = RollPitchYaw(0, 0, -np.pi / 2 + yaw).ToRotationMatrix()
    return RigidTransform(R, [-reach_m, width_m / 2, z])
