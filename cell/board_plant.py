"""The loose board in the station's plant (physics in ``cell.board``).

``add_loose_board_cell`` parses the true cell's model files with the plate's weld left out and
the plate's real inertia, and joins the plate to the carrier plane by a ``PlanarJoint`` at its
centre of mass. ``LooseBoard`` (a LeafSystem) applies the screwdriver's wrench at the hole and
the carrier and screw friction at the centre of mass (``ExternallyAppliedSpatialForce``), and
outputs the true board pose (``sim.board_pose``: dx, dy mm of the centre in the placed {F},
rotation deg). ``BoardBitTruth`` is ``BitTruth`` over holes that move with the board;
``BoardScorer`` is the scorer measuring against the moving board and adding each hole's drift.
"""
from __future__ import annotations

import copy
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from .board import (EPS_V, REST_V, CENTRING_RAMP_MM, Board, board_inertia, friction_step, lateral_centring_N, pin_grip,
                    reaction_share, support_cells)
from .scorer import Scorer
from .truth import BitTruth, PRESS_DEPTH_M

TURNING = ("rundown", "final", "reversing")


def is_loose(scenario) -> bool:
    b = getattr(scenario, "board", None)
    return b is not None and not b.fixtured


def _loose_cell_folder(truth, board: Board) -> Path:
    """The true cell's files with the plate's inertia (a content-keyed cache, as the station's)."""
    from models.plate_mesh import cache_root, cached_plate_meshes

    from .model_export import DIRECTIVES, _drilled, _package_xml, _write, cell_model_texts

    plate_obj, bores_obj = cached_plate_meshes(_drilled(truth))
    texts = cell_model_texts(truth, True, {"plate": Path(plate_obj).resolve().as_uri(), "bores": Path(bores_obj).resolve().as_uri()})
    texts["package.xml"] = _package_xml(True)
    m, Izz, c = board_inertia(truth.panel, board)
    W, H, T = (truth.panel.width_mm * 1e-3, truth.panel.height_mm * 1e-3, truth.panel.thickness_mm * 1e-3)
    inertial = (f"<inertial><pose>{c[0]:.9g} {c[1]:.9g} {-T / 2:.9g} 0 0 0</pose><mass>{m:.9g}</mass><inertia>"
                f"<ixx>{m * (H * H + T * T) / 12:.9g}</ixx><iyy>{m * (W * W + T * T) / 12:.9g}</iyy><izz>{Izz:.9g}</izz>"
                "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>")
    sdf = texts["work.sdf"]
    head = '<link name="plate">'
    i = sdf.index(head)
    j, k = sdf.index("<inertial>", i), sdf.index("</inertial>", i) + len("</inertial>")
    texts["work.sdf"] = sdf[:j] + inertial + sdf[k:]
    key = hashlib.sha256("\0".join(f"{a}\0{v}" for a, v in sorted(texts.items())).encode()).hexdigest()[:20]
    folder = cache_root() / "cells_loose" / key
    if not (folder / DIRECTIVES).is_file():
        for name, text in texts.items():
            if name != DIRECTIVES:
                _write(folder / name, text)
        _write(folder / DIRECTIVES, texts[DIRECTIVES])
    return folder


@dataclass
class BoardHandles:
    board: Board
    plate: object          # the plate body
    joint: object          # the PlanarJoint
    X_WF0: RigidTransform  # the plate's placed pose
    table: object = None


def add_loose_board_cell(plant, truth, board: Board):
    """The true cell from its directives, the plate free on the carrier plane."""
    from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
    from pydrake.multibody.tree import FixedOffsetFrame, PlanarJoint

    from models.robot import RobotInstances

    from .model_export import DIRECTIVES, make_parser

    folder = _loose_cell_folder(truth, board)
    parser = make_parser(plant, folder)
    d = LoadModelDirectives(str(folder / DIRECTIVES))
    d.directives = [x for x in d.directives if not (x.add_weld is not None and x.add_weld.child == "work::plate")]
    ProcessModelDirectives(d, plant, parser)
    work = plant.GetModelInstanceByName("work")
    plate = plant.GetBodyByName("plate", work)
    _, _, c = board_inertia(truth.panel, board)
    T = truth.panel.thickness_mm * 1e-3
    p_FC = np.array([c[0], c[1], -T / 2])
    X_WF0 = truth.X_WF_true
    carrier = plant.AddFrame(FixedOffsetFrame("carrier_plane", plant.world_frame(), RigidTransform(X_WF0.rotation(), X_WF0 @ p_FC)))
    at_com = plant.AddFrame(FixedOffsetFrame("plate_com", plate.body_frame(), RigidTransform(p_FC)))
    joint = plant.AddJoint(PlanarJoint("board_on_carrier", carrier, at_com, np.zeros(3)))
    robot = RobotInstances(plant.GetModelInstanceByName("arm"), plant.GetModelInstanceByName("tool"))
    return robot, folder, BoardHandles(board, plate, joint, X_WF0, plant.GetBodyByName("table", work))


def exclude_carrier_contact(plant, scene_graph, h: BoardHandles):
    """The joint carries the board's weight and ``LooseBoard`` applies every load on it (the
    carrier's friction, the bit's press, torque and centring): no contact forces on the plate,
    neither from the carrier nor from the tool (whose block would otherwise shove a free plate
    the welded one merely ignored)."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
    from pydrake.multibody.tree import BodyIndex

    a = GeometrySet(plant.GetCollisionGeometriesForBody(h.plate))
    others = []
    for i in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        if body.index() != h.plate.index():
            others += plant.GetCollisionGeometriesForBody(body)
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeBetween(a, GeometrySet(others)))


def arm_state_selector(plant):
    """A MatrixGain picking [arm q, slide q, arm v, slide v] out of the plant state (the
    gravity compensation's input) now that the plant has the board's three coordinates too."""
    from pydrake.systems.primitives import MatrixGain

    from models.arm import JOINT_NAMES

    joints = [plant.GetJointByName(n).index() for n in JOINT_NAMES] + [plant.GetJointByName("slide").index()]
    return MatrixGain(plant.MakeStateSelectorMatrix(joints))


# ------------------------------------------------------------------------------ the systems
@dataclass
class BoardState:
    pins: dict = field(default_factory=dict)      # hole id -> size, screws tightened ok

    def __deepcopy__(self, memo):
        return BoardState(dict(self.pins))


class LooseBoard(LeafSystem):
    def __init__(self, plant, h: BoardHandles, panel, hole_sizes: dict, slide_stroke: float, time_step: float):
        super().__init__()
        self._b = h.board
        self._h = time_step
        self._plate_index = h.plate.index()
        self._qi = h.joint.position_start()
        self._vi = plant.num_positions() + h.joint.velocity_start()
        m, Izz, c = board_inertia(panel, h.board)
        self._c_F = c                                        # centre of mass in {F}, m
        ctx = plant.CreateDefaultContext()
        M = plant.CalcMassMatrix(ctx)
        v0 = h.joint.velocity_start()
        self.A = M[v0:v0 + 3, v0:v0 + 3] / time_step          # the plant's own mass matrix (= diag(m, m, Izz))
        self._m_check = (m, Izz)
        P, n = support_cells(panel, h.board)
        self._cells = P - c                                   # rel. the centre, board axes
        self._cell_load = n
        self._holes = {k.id: np.array([k.x_mm, k.y_mm]) * 1e-3 - c for k in panel.holes}
        self._cs_radius = {k.id: 0.5e-3 * k.countersink_mm for k in panel.holes}
        self._sizes = hole_sizes
        self._stroke = slide_stroke
        self._X_WF0 = h.X_WF0
        self._R_WF0 = h.X_WF0.rotation().matrix()
        self._lat = lateral_centring_N(h.board)
        self._state_in = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._status = self.DeclareAbstractInputPort("process_status", AbstractValue.Make(object()))
        self._bit = self.DeclareAbstractInputPort("bit_hole", AbstractValue.Make({}))
        self._slide = self.DeclareVectorInputPort("slide_position", 1)
        # the transducer's torque (the value ProcessStatus.torque_Nm carries)
        self._torque = self.DeclareVectorInputPort("torque_Nm", 1)
        self._st = self.DeclareAbstractState(AbstractValue.Make(BoardState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(0.01, 0.0, self._update)
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       self._forces)
        self.DeclareVectorOutputPort("pose", 3, self._pose)
        self.DeclareAbstractOutputPort("X_WF", lambda: AbstractValue.Make(RigidTransform()), self._X_WF)

    # -- pins: a screw the process finished ok grips the board from then on
    def _update(self, context, state):
        st = copy.deepcopy(context.get_abstract_state(self._st).get_value())
        s = self._status.Eval(context)
        if getattr(s, "finished", False) and getattr(s, "outcome", None) == "ok" and s.hole_id and s.hole_id not in st.pins:
            st.pins[s.hole_id] = self._sizes[s.hole_id]
        state.get_mutable_abstract_state(self._st).set_value(st)

    def _qv(self, context):
        x = self._state_in.Eval(context)
        return x[self._qi:self._qi + 3], x[self._vi:self._vi + 3]

    def _pose(self, context, out):
        q, _ = self._qv(context)
        out.SetFromVector([q[0] * 1e3, q[1] * 1e3, math.degrees(q[2])])

    def X_WF(self, q) -> RigidTransform:
        """The plate frame {F} for board coordinates q (x, y of the centre in the placed {F}, yaw)."""
        cth, sth = math.cos(q[2]), math.sin(q[2])
        R = np.array([[cth, -sth, 0], [sth, cth, 0], [0, 0, 1.0]])
        c = np.r_[self._c_F, 0.0]
        p = c + np.r_[q[0], q[1], 0.0] - R @ c
        return self._X_WF0 @ RigidTransform(RotationMatrix(R), p)

    def _X_WF(self, context, out):
        out.set_value(self.X_WF(self._qv(context)[0]))

    def _loads(self, context, R2):
        """The screwdriver's wrench on the board (fx, fy, tau_z about the hole, F0 axes), the
        hole's point rel. the centre (F0 axes) and the press point (or None)."""
        s = self._status.Eval(context)
        bit = self._bit.Eval(context) or {}
        hid = bit.get("hole_id")
        if hid is None or hid not in self._holes:
            return np.zeros(3), None, None
        r = R2 @ self._holes[hid]
        pressed = self._slide.Eval(context)[0] >= self._stroke - PRESS_DEPTH_M
        on_hole = pressed and bit.get("error_mm", 1e9) * 1e-3 < self._cs_radius[hid] + 0.5e-3
        w = np.zeros(3)
        phase = getattr(s, "phase", "idle")
        if phase in TURNING and getattr(s, "hole_id", "") == hid and on_hole:
            w[2] = -float(self._torque.Eval(context)[0]) * reaction_share(self._sizes[hid], self._b)
        if on_hole and phase == "idle":
            e = np.asarray(bit.get("error_xy_mm", (0.0, 0.0)), float)          # bit rel. hole, world axes, mm
            e_F = (self._R_WF0.T @ np.r_[e * 1e-3, 0.0])[:2]
            d = float(np.hypot(*e_F))
            if d > 1e-9:
                w[:2] = self._lat * min(1.0, d / (CENTRING_RAMP_MM * 1e-3)) * e_F / d
        return w, r, (r if on_hole and self._b.press_force_N > 0 else None)

    def _forces(self, context, out):
        q, v = self._qv(context)
        pins = context.get_abstract_state(self._st).get_value().pins
        cth, sth = math.cos(q[2]), math.sin(q[2])
        R2 = np.array([[cth, -sth], [sth, cth]])
        w, r, press = self._loads(context, R2)
        moving = float(np.hypot(v[0], v[1])) > REST_V or abs(v[2]) > REST_V / 0.1
        if not moving and not np.any(w):
            out.set_value([])      # at rest and unloaded: nothing to do
            return
        W = np.zeros(3)
        if r is not None:          # the wrench at the hole, moved to the centre
            W = np.array([w[0], w[1], w[2] + r[0] * w[1] - r[1] * w[0]])
        mu = self._b.friction.kinetic if moving else self._b.friction.static
        pts, caps, torsion = [self._cells @ R2.T], [mu * self._cell_load], 0.0
        if press is not None:
            pts.append(press[None, :])
            caps.append([mu * self._b.press_force_N])
        for pid, size in pins.items():
            lat, tor = pin_grip(size, self._b)
            pts.append((R2 @ self._holes[pid])[None, :])
            caps.append([lat])
            torsion += tor
        v_free = v + np.linalg.solve(self.A, W)
        v_new = friction_step(v, v_free, self.A, np.vstack(pts), np.concatenate(caps), torsion, EPS_V)
        net = self.A @ (v_new - v)                       # generalised force giving v_new in one plant step
        fric = net - W                                    # at the centre
        forces = [self._spatial(fric, np.zeros(2), R2)]
        if r is not None and np.any(w):
            forces.append(self._spatial(w, r, R2))
        out.set_value(forces)

    def _spatial(self, w, r, R2):
        """An ExternallyAppliedSpatialForce on the plate: force (w[0], w[1]) and torque w[2]
        (F0 axes) at the point r (m, rel. the centre, F0 axes)."""
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._plate_index
        p_F = np.r_[self._c_F, 0.0]
        # the point in the body frame: body axes are {F}, rotated by the board's yaw from F0
        f.p_BoBq_B = p_F + np.r_[R2.T @ r, 0.0]
        f.F_Bq_W = SpatialForce(self._R_WF0 @ np.r_[0.0, 0.0, w[2]], self._R_WF0 @ np.r_[w[0], w[1], 0.0])
        return f


class BoardBitTruth(BitTruth):
    """``BitTruth`` over holes that move with the board (input ``plate_pose``: the plate body's
    pose in world)."""

    def __init__(self, holes_F: dict, X_WF0, *args, **kwargs):
        super().__init__(*args, moving_plate=True, **kwargs)
        self._hF = np.array([holes_F[k] for k in self._ids]).reshape(-1, 3)
        self._X0 = X_WF0

    def _holes_now(self, context):
        X = self._plate_pose.Eval(context)
        return (X.rotation().matrix() @ self._hF.T).T + X.translation()

    def _holes_key(self, context) -> tuple:
        X = self._plate_pose.Eval(context)
        return tuple(X.translation()) + tuple(X.rotation().matrix()[:, 0])

    def _holes_xyz(self, context) -> np.ndarray:
        return self._holes_now(context)

    def _calc_bit_hole(self, context, out):
        super()._calc_bit_hole(context, out)
        now = self._holes_now(context)
        start = (self._X0.rotation().matrix() @ self._hF.T).T + self._X0.translation()
        d = np.hypot(*(now - start)[:, :2].T) * 1e3
        val = dict(out.get_value())
        hid = val.get("hole_id")
        k = self._ids.index(hid) if hid in self._ids else None
        val["plate_drift"] = {"hole_mm": None if k is None else float(d[k]), "max_mm": float(d.max()) if len(d) else 0.0}
        out.set_value(val)


@dataclass
class TrackState:
    track: list = field(default_factory=list)      # [t, dx, dy, dtheta] samples when the board moved
    last: object = None
    t_prev: float = -1.0

    def __deepcopy__(self, memo):
        return self     # append-only, shared (as the scorer's own state)


class BoardScorer(Scorer):
    """The scorer on a moving board: the servo ray meets the plate where it is now, and each
    hole record gets the board's drift (``truth.plate_drift``) and its track since the last."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._X_in = self.DeclareAbstractInputPort("plate_X_WF", AbstractValue.Make(RigidTransform()))
        self._pose_in = self.DeclareVectorInputPort("board_pose", 3)
        self._track = self.DeclareAbstractState(AbstractValue.Make(TrackState()))
        self._cur = None

    def _camera_F(self, context):
        self._X_FW = self._X_in.Eval(context).inverse()
        return super()._camera_F(context)

    def _update(self, context, state):
        tr = state.get_mutable_abstract_state(self._track).get_mutable_value()
        pose = np.asarray(self._pose_in.Eval(context), float)
        if tr.last is None or np.max(np.abs(pose - tr.last)) > 1e-4:
            tr.track.append([round(context.get_time(), 3), *map(float, pose)])
            tr.last = pose
        self._cur = (tr, pose)
        super()._update(context, state)

    def _join(self, e, s):
        out = super()._join(e, s)
        bit = s.tightens.get(e.get("tighten_after_frame")) if "tighten_after_frame" in e else None
        tr, pose = self._cur
        drift = dict((bit or {}).get("plate_drift") or {})
        drift["pose_after"] = [float(x) for x in pose]
        drift["track"] = [p for p in tr.track if p[0] > tr.t_prev]
        tr.t_prev = tr.track[-1][0] if tr.track else -1.0
        out["truth"]["plate_drift"] = drift
        return out


def make_board_bit_truth(builder, plant, h: BoardHandles, truth, bit_args):
    """The bit truth over the moving plate; its ``plate_pose`` input is wired here and its
    ``driver_pose`` input is left to the caller (as for ``BitTruth``)."""
    from .station import BodyFramePose

    holes_F = {h_.id: np.array([h_.x_mm, h_.y_mm, 0.0]) * 1e-3 for h_ in truth.panel.holes}
    ids = bit_args[0]
    bit = builder.AddNamedSystem("sim.bit_truth", BoardBitTruth({k: holes_F[k] for k in ids}, h.X_WF0, *bit_args))
    plate_pose = builder.AddNamedSystem("sim.plate_body_pose", BodyFramePose(int(h.plate.index()), RigidTransform()))
    builder.Connect(plant.get_body_poses_output_port(), plate_pose.get_input_port())
    builder.Connect(plate_pose.get_output_port(), bit.GetInputPort("plate_pose"))
    return bit


def connect_loose_board(builder, plant, h: BoardHandles, truth, bit, process, slide_position_port, time_step):
    """Wire ``LooseBoard`` into the station and export ``sim.board_pose`` / ``sim.board_X_WF``."""
    from models.end_effector import SLIDE_STROKE

    sizes = {k.id: k.size for k in truth.panel.holes}
    lb = builder.AddNamedSystem("sim.board", LooseBoard(plant, h, truth.panel, sizes, SLIDE_STROKE, time_step))
    builder.Connect(plant.get_state_output_port(), lb.GetInputPort("plant_state"))
    builder.Connect(process.GetOutputPort("status"), lb.GetInputPort("process_status"))
    builder.Connect(bit.GetOutputPort("bit_hole"), lb.GetInputPort("bit_hole"))
    builder.Connect(slide_position_port, lb.GetInputPort("slide_position"))
    builder.Connect(process.GetOutputPort("torque_Nm"), lb.GetInputPort("torque_Nm"))
    builder.Connect(lb.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    builder.ExportOutput(lb.GetOutputPort("pose"), "sim.board_pose")
    builder.ExportOutput(lb.GetOutputPort("X_WF"), "sim.board_X_WF")
    return lb
