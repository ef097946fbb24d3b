"""Inverse kinematics for the camera and screwdriver stops (Drake ``InverseKinematics``).

A camera stop puts the optical centre WORKING_DISTANCE above a point of the plate, optical axis
along -Z_F (perpendicular to the plate) and image columns along X_F, so the footprint is the
plate-aligned W x H rectangle the layout assumed. A driver stop puts the ``driver_axis`` frame
(the extended bit tip) on the point, turned half a turn about the plate normal: the slide moves
along the normal, and camera stop -> driver stop over one hole is a half turn of joint 6. Both keep the slide retracted (its joint at 0).

Speed: the pose-only program (no collision constraint) is built once per plant and re-solved
with new bounds and the previous stop as the seed, which keeps the arm on one IK branch and
takes a few ms. Each result is then checked for clearance to the table, fixture and plate in
the SceneGraph; only if it is too close is the program with a
``MinimumDistanceLowerBoundConstraint`` solved. Every returned pose is verified by the numpy
DH forward kinematics (``models.arm.fk_flange``) and the joint limits; failures raise IkError.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from models.arm import JOINT_NAMES, UR5E_DH, UR5E_LIMITS, fk_flange, fk_flange_from, fk_prefixes
from models.end_effector import WORKING_DISTANCE, tool_frame_offsets

POSITION_TOL_M = 1e-6       # FK acceptance: tool point within 1 um of the target
ANGLE_TOL_RAD = 1e-5        # FK acceptance: tool axes within 10 urad of the target
MIN_CLEARANCE_M = 0.005     # robot geometry to table / fixture / plate
BRANCH_JUMP_RAD = 0.6       # joints 1-5 moving more than this between neighbouring stops = branch change
ORIENTATION_SLACK_RAD = 0.01  # the solver sees a loose cone; the Newton polish makes it exact
MEMO_SIZE = 50000           # stops remembered per solver (StopIk.solve), then forgotten at once

# R_F_tool: tool X = X_F, tool Z = -Z_F (a rotation by pi about X_F).
R_F_TOOL = np.diag([1.0, -1.0, -1.0])
# The driver stop is the camera stop turned half a turn about the tool axis: camera and driver
# sit opposite about joint 6, so going from one to the other over a hole turns joint 6 alone
# and the arm's absolute error (same joints 1-5) cancels (models.end_effector).
R_F_DRIVER = R_F_TOOL @ np.diag([-1.0, -1.0, 1.0])
STOP_ORIENTATION = {"camera_optical": R_F_TOOL, "driver_axis": R_F_DRIVER}


def _wrap_to_limits(q):
    """Each angle moved by multiples of 2 pi into (-pi, pi] (all joints here allow it)."""
    return (np.asarray(q, float) + math.pi) % (2 * math.pi) - math.pi


class IkError(RuntimeError):
    """No pose satisfies the stop's constraints (or the FK check failed)."""


@dataclass
class IkResult:
    q: np.ndarray                 # 6 arm joint angles (rad)
    clearance_m: float            # smallest signed distance robot <-> table/fixture/plate
    position_error_m: float       # FK check
    angle_error_rad: float
    used_collision_constraint: bool


def _R_stop(frame_name):
    from pydrake.math import RotationMatrix

    return RotationMatrix(STOP_ORIENTATION[frame_name])


class StopIk:
    """IK for camera and driver stops on one plant (arm + tool + table + fixture + plate).

    Build it from the plate pose and size (the planner's own nominal plant), or pass an existing
    ``diagram`` whose plant was built with ``models.robot`` (the controller's nominal plant)."""

    def __init__(self, X_WF=None, plate_size_m=(0.5, 0.2, 0.005), dh=UR5E_DH, diagram=None, plant=None,
                 min_clearance_m=MIN_CLEARANCE_M):
        from pydrake.math import RigidTransform

        self.dh = dh
        self.min_clearance_m = float(min_clearance_m)
        if plant is None:
            from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
            from pydrake.systems.framework import DiagramBuilder

            from models.robot import add_arm_and_tool, add_table_and_fixture, default_plate_pose

            if X_WF is None:
                X_WF = default_plate_pose(*plate_size_m)
            builder = DiagramBuilder()
            plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
            add_arm_and_tool(plant, dh)
            add_table_and_fixture(plant, X_WF, *plate_size_m)
            plant.Finalize()
            diagram = builder.Build()
        self.plant = plant
        self.diagram = diagram
        self.context = diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyContextFromRoot(self.context)
        self.plate_frame = plant.GetBodyByName("plate").body_frame()
        self.X_WF = self.plate_frame.CalcPoseInWorld(self.plant_context) if X_WF is None else RigidTransform(X_WF)
        self.arm_idx = np.array([plant.GetJointByName(n).position_start() for n in JOINT_NAMES])
        self.slide_idx = plant.GetJointByName("slide").position_start()
        self.nq = plant.num_positions()
        self._programs = {}
        self._memo = {}                 # solve(): (frame, x, y, height, seed bytes) -> IkResult
        self._robot_geoms, self._env_geoms = self._split_geometries()
        self.offsets = tool_frame_offsets()
        # Reference branch: the canonical camera pose over the plate centre. Later canonical
        # solutions are wrapped to within pi of it, so the wrist never jumps by 2 pi.
        self._ref = None
        if plate_size_m is not None:
            centre = (500.0 * plate_size_m[0], 500.0 * plate_size_m[1])
            q, ok = self._canonical("camera_optical", np.array([centre[0] * 1e-3, centre[1] * 1e-3, WORKING_DISTANCE]))
            self._ref = q if ok else None

    # ------------------------------------------------------------------ geometry bookkeeping
    def _split_geometries(self):
        inspector = self._query().inspector()
        plant = self.plant
        env_bodies = {plant.GetBodyByName("plate").index(), plant.GetBodyByName("table").index()}
        robot, env = set(), set()
        for gid in inspector.GetAllGeometryIds():
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if body is None:
                continue
            (env if body.index() in env_bodies else robot).add(gid)
        return robot, env

    def _query(self):
        return self.plant.get_geometry_query_input_port().Eval(self.plant_context)

    def clearance(self, q) -> float:
        """Smallest signed distance between the robot (arm + tool) and table/fixture/plate."""
        self.plant.SetPositions(self.plant_context, self._full_q(q))
        query = self._query()
        best = np.inf
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance=0.2):
            a, b = pair.id_A, pair.id_B
            if (a in self._robot_geoms and b in self._env_geoms) or (b in self._robot_geoms and a in self._env_geoms):
                best = min(best, pair.distance)
        return float(best)

    def _full_q(self, q6):
        q = np.zeros(self.nq)
        q[self.arm_idx] = q6
        return q

    # ------------------------------------------------------------------ programs
    def _program(self, frame_name, collision):
        key = (frame_name, collision)
        if key in self._programs:
            return self._programs[key]
        from pydrake.multibody.inverse_kinematics import InverseKinematics
        from pydrake.math import RotationMatrix

        ik = InverseKinematics(self.plant, self.plant_context, with_joint_limits=True)
        frame = self.plant.GetFrameByName(frame_name)
        pos = ik.AddPositionConstraint(frame, np.zeros(3), self.plate_frame, np.zeros(3), np.zeros(3))
        ik.AddOrientationConstraint(self.plate_frame, _R_stop(frame_name), frame, RotationMatrix(), ORIENTATION_SLACK_RAD)
        q = ik.q()
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(0.0, 0.0, q[self.slide_idx])
        if collision:
            ik.AddMinimumDistanceLowerBoundConstraint(self.min_clearance_m, 0.02)
        # stay near the seed: a small quadratic cost picks the same branch
        self._programs[key] = (ik, pos)
        return ik, pos

    def _solve(self, frame_name, target_F_m, q_seed, collision):
        from pydrake.solvers import Solve

        ik, pos = self._program(frame_name, collision)
        t = np.asarray(target_F_m, float)
        pos.evaluator().set_bounds(t, t)
        guess = self._full_q(q_seed)
        prog = ik.prog()
        result = Solve(prog, guess)
        q = result.GetSolution(ik.q())[self.arm_idx]
        ok = result.is_success()
        if ok:   # the orientation constraint is loose to first order; polish the pose exactly
            q = self._newton_polish(frame_name, q, t)
        return q, ok

    def _wrap_joint6(self, frame_name, q):
        """Joint 6 is only defined mod 2 pi here: keep camera stops within pi of the reference
        pose's joint 6 (r) and driver stops in the half-turn window beside it, (r - 2 pi, r] for
        r >= 0 else (r, r + 2 pi], so neither drifts off its +-2 pi limit along a sequence and
        camera -> driver is always the same half turn."""
        if self._ref is None:
            return q
        q = np.array(q, float)
        r = float(self._ref[5])
        if frame_name == "driver_axis":
            lo = r - 2 * math.pi if r >= 0 else r
        else:
            lo = r - math.pi
        q[5] = lo + ((q[5] - lo) % (2 * math.pi))
        if q[5] <= lo:
            q[5] += 2 * math.pi
        return q

    def _seeded(self, frame_name, target_F_m, q_seed):
        """Solve from the seed; if the answer left the seed's branch (a wrist flip or a jump of
        joints 1-5), retry with joint 6 turned by +-pi and keep the solution nearest the seed."""
        best, best_q = np.inf, None
        for dq6 in (0.0, math.pi, -math.pi):
            seed = q_seed.copy()
            seed[5] += dq6
            if abs(seed[5]) > 2 * math.pi:
                continue
            q, ok = self._solve(frame_name, target_F_m, seed, collision=False)
            if not ok or self._fk_error(frame_name, q, target_F_m)[0] > POSITION_TOL_M:
                continue
            jump = float(np.max(np.abs(q[:5] - q_seed[:5])))
            score = jump + 0.1 * abs(q[5] - q_seed[5])
            if score < best:
                best, best_q = score, q
            if jump < BRANCH_JUMP_RAD:
                break
        return (best_q, True) if best_q is not None else (q_seed, False)

    def default_seeds(self, target_F_m):
        """Elbow-up, wrist-down guesses whose base pan points the arm at the target."""
        X_WF = self.X_WF.GetAsMatrix4()
        p = X_WF[:3, :3] @ target_F_m + X_WF[:3, 3]
        pan = math.atan2(-p[1], -p[0])      # the UR arm reaches along -X of its base at q1 = 0
        return [np.array([pan + dq, -1.6, 2.3, -2.27, -math.pi / 2, w]) for dq in (-0.35, 0.0, 0.35, -0.7, 0.7)
                for w in (0.0, math.pi)]

    def _canonical(self, frame_name, target_F_m):
        """Solve from each default seed; keep the valid solution with the smallest joint norm."""
        best, best_q = np.inf, None
        for seed in self.default_seeds(target_F_m):
            q, ok = self._solve(frame_name, target_F_m, seed, collision=False)
            if ok and self._fk_error(frame_name, q, target_F_m)[0] <= POSITION_TOL_M:
                q = _wrap_to_limits(q) if self._ref is None else self._ref + _wrap_to_limits(q - self._ref)
                score = np.linalg.norm(q - (0.0 if self._ref is None else self._ref))
                if score < best:
                    best, best_q = score, q
        if best_q is None:
            return self.default_seeds(target_F_m)[1], False
        return best_q, True

    def _goal(self, frame_name, target_F_m):
        """(p_goal, R_goal) in world of a stop: computed as the residual always did, once per
        polish instead of once per residual (the same numbers)."""
        X_WF = self.X_WF.GetAsMatrix4()
        p_goal = X_WF[:3, :3] @ target_F_m + X_WF[:3, 3]
        R_goal = X_WF[:3, :3] @ STOP_ORIENTATION[frame_name]
        return p_goal, R_goal

    def _pose_residual(self, frame_name, q, target_F_m, goal=None, T_flange=None):
        """6-D pose error (position, small rotation) of the tool frame at q against the stop;
        ``T_flange``: fk_flange(dh, q) if already known."""
        T_tool = (fk_flange(self.dh, q) if T_flange is None else T_flange) @ self.offsets[frame_name]
        p_goal, R_goal = self._goal(frame_name, target_F_m) if goal is None else goal
        R_err = R_goal @ T_tool[:3, :3].T          # small rotation taking the tool to the goal
        w = 0.5 * np.array([R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0], R_err[1, 0] - R_err[0, 1]])
        return np.concatenate((p_goal - T_tool[:3, 3], w))

    def _newton_polish(self, frame_name, q, target_F_m, iters=6):
        """Gauss-Newton on the 6-D pose error with a finite-difference Jacobian of the DH FK."""
        q = np.array(q, float)
        h = 1e-7
        goal = self._goal(frame_name, target_F_m)
        for _ in range(iters):
            # column k's perturbed FK shares the first k joints' product with q's (bit for bit
            # the same numbers as a full FK: models.arm.fk_flange_from)
            pre = fk_prefixes(self.dh, q)
            r = self._pose_residual(frame_name, q, target_F_m, goal, pre[-1])
            if np.linalg.norm(r[:3]) < 1e-10 and np.linalg.norm(r[3:]) < 1e-10:
                break
            J = np.empty((6, 6))
            for k in range(6):
                dq = np.zeros(6)
                dq[k] = h
                qk = q + dq
                T = fk_flange_from(self.dh, qk, k, pre[k])
                J[:, k] = -(self._pose_residual(frame_name, qk, target_F_m, goal, T) - r) / h
            step = np.linalg.lstsq(J, r, rcond=1e-8)[0]
            if np.linalg.norm(step) > 0.05:      # not a polish any more: leave it to the solver
                break
            q = q + step
        return q

    def solve(self, frame_name, point_F_mm, height_m, q_seed=None) -> IkResult:
        """Tool frame ``frame_name`` at (x, y, height) in {F}, axes R_F_TOOL; seeded.

        A stop is a pure function of (frame, point, height, seed) on this solver (its plant,
        plate pose and reference branch are fixed at construction; every Solve starts from
        the seed), so a repeated stop -- the planner's two hole chains, the cycle-time model's
        and the program's identical stops -- is answered from a memo: the same numbers as a
        fresh solve (tests/test_rtf_identical.py), without the solver. Failures are not kept."""
        target = np.array([point_F_mm[0] * 1e-3, point_F_mm[1] * 1e-3, height_m])
        seed = None if q_seed is None else np.asarray(q_seed, float)
        key = (frame_name, target.dtype.str, target.tobytes(), None if seed is None else seed.tobytes())
        hit = self._memo.get(key)
        if hit is not None:
            return replace(hit, q=hit.q.copy())        # the caller may change its q; the memo's stays
        res = self._solve_stop(frame_name, target, None if seed is None else seed.copy(), point_F_mm)
        if len(self._memo) >= MEMO_SIZE:
            self._memo.clear()
        self._memo[key] = replace(res, q=res.q.copy())
        return res

    def _solve_stop(self, frame_name, target, q_seed, point_F_mm) -> IkResult:
        """``solve`` without the memo (``point_F_mm`` only names the stop in an error)."""
        ok = False
        if q_seed is not None:
            q_seed = np.asarray(q_seed, float)
            q, ok = self._seeded(frame_name, target, q_seed)
        if not ok:    # no seed, or the previous stop was too far: pick the canonical branch
            q, ok = self._canonical(frame_name, target)
            if q_seed is None:
                q_seed = q
        used_coll = False
        clear = self.clearance(q) if ok else -np.inf
        if not ok or clear < self.min_clearance_m:
            used_coll = True
            q, ok = self._solve(frame_name, target, q if ok else q_seed, collision=True)
            clear = self.clearance(q)
        q = self._wrap_joint6(frame_name, q)
        pe, ae = self._fk_error(frame_name, q, target)
        lim_ok = np.all(q >= np.asarray(UR5E_LIMITS.lower) - 1e-9) and np.all(q <= np.asarray(UR5E_LIMITS.upper) + 1e-9)
        if not ok or pe > POSITION_TOL_M or ae > ANGLE_TOL_RAD or not lim_ok or clear < self.min_clearance_m - 1e-4:
            raise IkError(f"no collision-free {frame_name} pose over ({point_F_mm[0]:.2f}, {point_F_mm[1]:.2f}) mm "
                          f"(solver ok={ok}, FK error {pe * 1e3:.4f} mm / {ae:.2e} rad, clearance {clear * 1e3:.1f} mm)")
        return IkResult(q, clear, pe, ae, used_coll)

    def _fk_error(self, frame_name, q, target_F_m):
        """Independent check with the numpy DH forward kinematics."""
        T_tool = fk_flange(self.dh, q) @ self.offsets[frame_name]
        X_WF = self.X_WF.GetAsMatrix4()
        p_goal = X_WF[:3, :3] @ target_F_m + X_WF[:3, 3]
        R_goal = X_WF[:3, :3] @ STOP_ORIENTATION[frame_name]
        pe = float(np.linalg.norm(T_tool[:3, 3] - p_goal))
        cosang = (np.trace(R_goal.T @ T_tool[:3, :3]) - 1.0) / 2.0
        ae = float(math.acos(max(-1.0, min(1.0, cosang))))
        return pe, ae

    def camera(self, point_F_mm, q_seed=None) -> IkResult:
        return self.solve("camera_optical", point_F_mm, WORKING_DISTANCE, q_seed)

    def driver(self, point_F_mm, q_seed=None) -> IkResult:
        return self.solve("driver_axis", point_F_mm, 0.0, q_seed)


_CACHE: dict = {}
_SHARED: "OrderedDict" = OrderedDict()
SHARED_SOLVERS = 16          # solvers kept by shared_stop_ik (each holds a plant): the most recent


def shared_stop_ik(X_WF, plate_size_m) -> StopIk:
    """The one ``StopIk`` of an exact plate pose and size in this process, so the planner, the
    program's kinematics and the report's replay of the program share one solver and its memo
    (a solver built from the same pose bit for bit gives the same stops: construction is
    deterministic). Keyed on the exact bytes, never rounded; the most recent
    ``SHARED_SOLVERS`` are kept."""
    M = None if X_WF is None else np.asarray(_as_matrix(X_WF), float)
    key = (type(X_WF).__name__, None if M is None else M.tobytes(),
           None if plate_size_m is None else tuple(float(v) for v in plate_size_m))
    solver = _SHARED.get(key)
    if solver is None:
        solver = StopIk(X_WF=X_WF, plate_size_m=plate_size_m)
        _SHARED[key] = solver
        while len(_SHARED) > SHARED_SOLVERS:
            _SHARED.popitem(last=False)
    else:
        _SHARED.move_to_end(key)
    return solver


def _solver_for(X_WF, plate_size_m, plant=None, diagram=None) -> StopIk:
    if plant is not None:
        key = ("plant", id(plant))
        if key not in _CACHE:
            _CACHE[key] = StopIk(plant=plant, diagram=diagram)
        return _CACHE[key]
    M = None if X_WF is None else np.round(np.asarray(_as_matrix(X_WF)), 12).tobytes()
    key = (M, tuple(np.round(plate_size_m, 9)))
    if key not in _CACHE:
        _CACHE[key] = shared_stop_ik(X_WF, plate_size_m)
    return _CACHE[key]


def _as_matrix(X):
    return X.GetAsMatrix4() if hasattr(X, "GetAsMatrix4") else np.asarray(X, float)


def camera_ik(point_F_mm, X_WF=None, q_seed=None, plate_size_m=(0.5, 0.2, 0.005), plant=None, diagram=None):
    """Joint angles (6,) that put the camera over ``point_F_mm`` at the working distance."""
    return _solver_for(X_WF, plate_size_m, plant, diagram).camera(point_F_mm, q_seed).q


def driver_ik(point_F_mm, X_WF=None, q_seed=None, plate_size_m=(0.5, 0.2, 0.005), plant=None, diagram=None):
    """Joint angles (6,) that put the extended bit tip on ``point_F_mm``, slide axis along -Z_F."""
    return _solver_for(X_WF, plate_size_m, plant, diagram).driver(point_F_mm, q_seed).q
