"""Put the arm, its end effector and the work into a MultibodyPlant.

Shared by the simulator (true arm), the controller (nominal arm) and the planner's IK, so that
all of them agree on frame names: ``base_link``, ``flange``, ``tool_flange``,
``camera_optical``, ``laser_beam``, ``driver_axis``, ``bit_tip``, ``plate`` (body, frame {F}
at corner a of the working face) and ``table``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arm import UR5E_DH, arm_urdf
from .end_effector import end_effector_urdf

TABLE_SIZE = (1.4, 1.2, 0.05)      # m; its top face is the world z = 0 plane, centred at x = -0.35
FIXTURE_HEIGHT = 0.020             # m; fixture block under the plate


@dataclass
class RobotInstances:
    arm: object
    tool: object


def add_arm_and_tool(plant, dh=UR5E_DH, name: str = "arm", X_WBase=None) -> RobotInstances:
    """Add a generated arm (nominal or perturbed DH) and the end effector, welded together."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser

    parser = Parser(plant)
    parser.SetAutoRenaming(True)
    arm = parser.AddModelsFromString(arm_urdf(dh, name=name), "urdf")[0]
    tool = parser.AddModelsFromString(end_effector_urdf(), "urdf")[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", arm),
                     X_WBase if X_WBase is not None else RigidTransform())
    plant.WeldFrames(plant.GetFrameByName("flange", arm), plant.GetFrameByName("tool_flange", tool))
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
    # table: static, in world
    table = plant.AddRigidBody("table", inst, SpatialInertia(100.0, np.zeros(3), UnitInertia.SolidBox(*TABLE_SIZE)))
    plant.WeldFrames(plant.world_frame(), table.body_frame(), RigidTransform([-0.35, 0.0, -TABLE_SIZE[2] / 2]))
    table_shape = Box(*TABLE_SIZE)
    plant.RegisterVisualGeometry(table, RigidTransform(), table_shape, "table_visual", np.array([0.32, 0.30, 0.28, 1.0]))
    plant.RegisterCollisionGeometry(table, RigidTransform(), table_shape, "table_collision", _friction())

    plate = plant.AddRigidBody("plate", inst, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(width_m, height_m, thickness_m)))
    plant.WeldFrames(plant.world_frame(), plate.body_frame(), X_WF)
    centre = RigidTransform([width_m / 2, height_m / 2, -thickness_m / 2])
    plate_box = Box(width_m, height_m, thickness_m)
    plant.RegisterCollisionGeometry(plate, centre, plate_box, "plate_collision", _friction())
    if plate_visual_mesh:
        plant.RegisterVisualGeometry(plate, RigidTransform(), Mesh(plate_visual_mesh), "plate_visual", np.array([0.78, 0.79, 0.80, 1.0]))
    else:
        plant.RegisterVisualGeometry(plate, centre, plate_box, "plate_visual", np.array([0.78, 0.79, 0.80, 1.0]))
    for name, (X_PG, shape, rgba) in (extra_visuals or {}).items():
        plant.RegisterVisualGeometry(plate, X_PG, shape, name, np.asarray(rgba, dtype=float))
    fixture = Box(width_m + 0.04, height_m + 0.04, FIXTURE_HEIGHT)
    plant.RegisterVisualGeometry(plate, RigidTransform([width_m / 2, height_m / 2, -thickness_m - FIXTURE_HEIGHT / 2]),
                                 fixture, "fixture_visual", np.array([0.2, 0.22, 0.25, 1.0]))
    plant.RegisterCollisionGeometry(plate, RigidTransform([width_m / 2, height_m / 2, -thickness_m - FIXTURE_HEIGHT / 2]),
                                    fixture, "fixture_collision", _friction())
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
