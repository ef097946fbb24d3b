"""The scene the cameras and the laser render, in a SceneGraph of its own.

Why: a SceneGraph pushes every geometry pose into each of its render engines whenever its
poses are updated, and the plant's SceneGraph updates them on every plant step for the contact
query: with a render engine there, that was a third of a 2 ms step's CPU, for renders that
happen a few times a minute. Here the perception geometry (the same shapes, poses and
properties, registered in the same order) sits in a second SceneGraph that holds the render
engine; its poses come from the plant's body poses and are computed only when someone renders
(a photo or a laser reading). The plant's SceneGraph keeps proximity (contact) and
illustration (Meshcat), so what the plant feels and what Meshcat shows are as before.
"""
from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.geometry import FramePoseVector, GeometryFrame, GeometryInstance, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem


class RenderPoses(LeafSystem):
    """Registers the plant's perception geometry in ``render_graph`` (one frame per plant body
    that carries any) and outputs their poses, read from the plant's ``body_poses``."""

    def __init__(self, plant, scene_graph, render_graph: SceneGraph):
        super().__init__()
        self._plant, self._scene_graph, self._render_graph = plant, scene_graph, render_graph
        insp = scene_graph.model_inspector()
        world = insp.world_frame_id()
        self._source = render_graph.RegisterSource("cell_render")
        self._frames = {}            # render-graph frame id -> plant body index
        self._by_plant_frame = {}    # plant-scene frame id -> render-graph frame id
        for g in sorted(insp.GetAllGeometryIds(Role.kPerception), key=lambda g: g.get_value()):
            f = insp.GetFrameId(g)
            inst = GeometryInstance(insp.GetPoseInFrame(g), insp.GetShape(g), insp.GetName(g))
            if f == world:
                gid = render_graph.RegisterAnchoredGeometry(self._source, inst)
            else:
                if f not in self._by_plant_frame:
                    body = plant.GetBodyFromFrameId(f)
                    rf = render_graph.RegisterFrame(self._source, GeometryFrame(insp.GetName(f), insp.GetFrameGroup(f)))
                    self._by_plant_frame[f] = rf
                    self._frames[rf] = int(body.index())
                gid = render_graph.RegisterGeometry(self._source, self._by_plant_frame[f], inst)
            render_graph.AssignRole(self._source, gid, insp.GetPerceptionProperties(g))
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc)

    @property
    def source_id(self):
        return self._source

    def frame_id(self, plant_frame_id):
        """The render graph's frame for the plant SceneGraph's ``plant_frame_id`` (a body's
        frame), registered now if its body carries no perception geometry (a sensor's parent)."""
        if plant_frame_id not in self._by_plant_frame:
            insp = self._scene_graph.model_inspector()
            rf = self._render_graph.RegisterFrame(self._source, GeometryFrame(insp.GetName(plant_frame_id)))
            self._by_plant_frame[plant_frame_id] = rf
            self._frames[rf] = int(self._plant.GetBodyFromFrameId(plant_frame_id).index())
        return self._by_plant_frame[plant_frame_id]

    def _calc(self, context, out):
        poses = self.get_input_port().Eval(context)
        v = out.get_mutable_value()
        for rf, i in self._frames.items():
            v.set_value(rf, poses[i])


def add_render_scene(builder, plant, scene_graph, renderer_name: str, engine):
    """A SceneGraph named ``render_graph`` holding ``engine`` and the plant's perception
    geometry, fed by ``RenderPoses`` (named ``render_graph.poses``). Returns both."""
    render_graph = builder.AddNamedSystem("render_graph", SceneGraph())
    poses = builder.AddNamedSystem("render_graph.poses", RenderPoses(plant, scene_graph, render_graph))
    # the engine is added after the geometry, as the plant's graph had it: VTK given the
    # geometry one by one rasterises the plate's outer edge differently (57 of 10 M pixels
    # plate instead of table at one pose, measured), added afterwards the frames are identical
    render_graph.AddRenderer(renderer_name, engine)
    builder.Connect(plant.get_body_poses_output_port(), poses.get_input_port())
    builder.Connect(poses.get_output_port(), render_graph.get_source_pose_port(poses.source_id))
    return render_graph, poses
