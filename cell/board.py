"""An unfixtured board: the plate loose on its carrier, moved by the screwdriver, held by friction
and, one by one, by the screws it receives.

The physics (every number with its source; the scenario block ``board:``, ``Board`` below):

* **Board.** Mass from the panel: width x height x thickness x density (aluminium 2700 kg/m^3;
  the paper's 500 x 200 x 8 mm plate is 2.16 kg, holes neglected), or ``mass_kg``. Inertia of a
  thin rectangular plate about its centre, I_zz = m (W^2 + H^2) / 12.
* **Carrier friction.** Coulomb, static ``mu_s`` = 0.20 / kinetic ``mu_k`` = 0.15 by default:
  machined aluminium on a steel carrier with the thin oil film machined parts carry (handbook
  ranges: dry Al-steel 0.45-0.6, lubricated metal pairs 0.1-0.2; Engineering ToolBox,
  "Friction coefficients"). The weight m g is spread evenly over the footprint (cells of
  ``support_cell_mm``), the bit's press force sits at the hole under the bit.
* **What moves it.** (1) The tightening torque while the spindle runs, taken from the process
  model (``quality.process_model``: VDI 2230 M = F (0.16 P + 0.58 d2 muG + muK Dkm/2) with the
  two-step controller), as the nutrunner's transducer reads it. The paper's plate has *threaded*
  holes, so the thread and head friction torques both react into the board
  (``torque_reaction: full``); ``head`` keeps only the head share muK Dkm/2 of it (a thread in
  the carrier). Right-hand screws tighten clockwise seen from the bit: the board gets -M about
  the face normal Z_F. (2) The press force of the bit, ``press_force_N`` = 30 N (automatic
  screwdrivers press 20-50 N to keep an M2-M5 bit engaged; the slide cylinder gives up to
  200 N, ``models.end_effector.SLIDE_EFFORT``). (3) A lateral force while the bit rests on the
  countersink flank before the thread starts: F = N_p tan(45 deg - atan(muK)) = 0.79 N_p on a
  90 deg countersink (a wedge with friction), pushing the hole under the bit, ramped over the
  first ``CENTRING_RAMP_MM`` = 0.1 mm of offset (the screw tip's rounding; a stiffer ramp is
  unstable at the plant's explicit 2 ms step: k = 0.79 N_p / 0.1 mm gives omega h ~ 1).
* **What holds it.** Carrier friction under weight and press force, and each tightened screw:
  its clamp force F_V = M_A / (0.16 P + 0.58 d2 muG + muK Dkm/2) (VDI 2230, the process
  model's own relation at the target torque, e.g. 1.9 kN for an M3 at 1.0 Nm) presses the board
  under the head and onto the carrier; the board slips at that screw only against
  (muK + mu_s) F_V laterally (VDI 2230 transverse load by friction) and (muK + mu_s) F_V Dkm/2
  in torsion. One screw leaves a pivot (its torsional grip is about one tightening torque);
  two far apart lock the board (their lateral grip times their distance).

The dynamics: the board is a free body in the plant on a ``PlanarJoint`` (x, y, yaw in the
carrier plane; the joint carries its weight). A full contact model was not used: the board
lies flat on a flat carrier, which point contact reduces to a few points (a wrong torsional
friction), and SAP's regularised friction creeps under a sustained sub-breakaway torque,
while the question here is precisely stick or slip. Instead ``LooseBoard`` computes the
friction wrench each plant step by the same implicit step SAP takes -- v+ minimises
1/2 |v - v*|_M^2 / h + sum_i c_i |v_i(v)| (a convex sum of norms, solved by iteratively
reweighted least squares with a fixed budget), with v* = v + h M^-1 w the free motion under the
screwdriver's wrench w and c_i the friction capacities: static below, kinetic once moving. It
applies the screwdriver's wrench at the hole and the friction wrench at the centre of mass as
``ExternallyAppliedSpatialForce``s, so the plant moves exactly by v+. A stuck board creeps by
at most ``EPS_V`` (0.1 um/s) while loaded. The reaction on the arm is not applied (its servo
holds it). Limitations: the process model turns the screw at the spindle's rate relative to a
still board. A board that turns with the screw slows the screw's advance relative to it, so
the torque rises more slowly and stays above the breakaway couple for longer: the turn here is
a lower bound (a massless board would turn with the screw and never let it tighten).
``summary.plate_drift_mm.turn_rate_to_final_step`` (the board's fastest turn over the final
step's spindle rate) says how far off it is: 0 exact, 0.5 the relative rate halved.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from models.errors import InputError
from planning.anchoring import BoardModel, breakaway_couple_Nm  # noqa: F401 (the Fermat-Weber holding couple)

G = 9.81
CENTRING_RAMP_MM = 0.10        # the lateral force reaches its full value over this offset (stable at the 2 ms step)
COUNTERSINK_HALF_ANGLE_DEG = 45.0
EPS_V = 1e-7                   # m/s: friction regularisation (creep bound of a stuck board)
REST_V = 1e-5                  # m/s: below this the board is at rest (static friction applies)
IRLS_ITERATIONS = 60
TORQUE_REACTIONS = ("full", "head")
ORDERS = ("auto", "anchored", "plan", "row")


@dataclass
class CarrierFriction:
    static: float = 0.20
    kinetic: float = 0.15


@dataclass
class Board:
    """The ``board:`` scenario block. ``fixtured: true`` (the default) is the welded plate of
    every other scenario, bit for bit; ``false`` lets it lie loose on its carrier."""
    fixtured: bool = True
    mass_kg: float = 0.0               # 0: from the panel (width x height x thickness x density)
    density_kg_m3: float = 2700.0      # aluminium
    friction: CarrierFriction = field(default_factory=CarrierFriction)
    press_force_N: float = 30.0
    torque_reaction: str = "full"      # full: thread and head torque into the board; head: head only
    support_cell_mm: float = 25.0      # weight distribution grid
    order: str = "auto"                # auto: anchored for sequence optimised, row for row; or anchored | plan | row


def check_board(b: Board, source: str) -> None:
    """One line per bad value, naming the field."""
    def num(name, v, ok, what):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and ok(v)):
            raise InputError(source, f"board.{name}", f"{what}, got {v}")

    num("mass_kg", b.mass_kg, lambda v: v >= 0, "must be >= 0 (0: from the panel)")
    num("density_kg_m3", b.density_kg_m3, lambda v: v > 0, "must be > 0")
    num("friction.static", b.friction.static, lambda v: 0 < v <= 1.5, "must be in (0, 1.5]")
    num("friction.kinetic", b.friction.kinetic, lambda v: 0 < v <= b.friction.static,
        f"must be in (0, friction.static = {b.friction.static}]")
    num("press_force_N", b.press_force_N, lambda v: v >= 0, "must be >= 0")
    num("support_cell_mm", b.support_cell_mm, lambda v: 1.0 <= v <= 1000.0, "must be in [1, 1000] mm")
    if b.order not in ORDERS:
        raise InputError(source, "board.order", f"must be one of {', '.join(ORDERS)}, got {b.order!r}")
    if b.torque_reaction not in TORQUE_REACTIONS:
        raise InputError(source, "board.torque_reaction", f"must be one of {', '.join(TORQUE_REACTIONS)}, got {b.torque_reaction!r}")


# ------------------------------------------------------------------------------- the physics
def board_mass_kg(panel, b: Board) -> float:
    if b.mass_kg > 0:
        return float(b.mass_kg)
    return b.density_kg_m3 * panel.width_mm * panel.height_mm * panel.thickness_mm * 1e-9


def board_inertia(panel, b: Board):
    """(m, I_zz about the centre, centre in {F} m)."""
    m = board_mass_kg(panel, b)
    W, H = panel.width_mm * 1e-3, panel.height_mm * 1e-3
    return m, m * (W * W + H * H) / 12.0, np.array([W / 2, H / 2])


def support_cells(panel, b: Board):
    """Cell centres in {F} (m, (n, 2)) and each cell's share of the weight (N)."""
    W, H = panel.width_mm, panel.height_mm
    nx, ny = max(1, round(W / b.support_cell_mm)), max(1, round(H / b.support_cell_mm))
    xs, ys = (np.arange(nx) + 0.5) * W / nx, (np.arange(ny) + 0.5) * H / ny
    P = np.array([(x, y) for y in ys for x in xs]) * 1e-3
    return P, np.full(len(P), board_mass_kg(panel, b) * G / len(P))


def _process_params():
    from quality.process_model import ProcessParams

    return ProcessParams()


def clamp_force_N(size: str) -> float:
    """F_V at the size's target torque by the process model's VDI 2230 relation."""
    from models.screw_sizes import screw_size
    from quality.process_model import vdi2230_torque_Nm

    p = _process_params()
    return screw_size(size).target_torque_Nm / vdi2230_torque_Nm(1.0, size, p.mu_thread, p.mu_head)


def pin_grip(size: str, b: Board):
    """A tightened screw's grip on the board: (lateral N, torsional N m)."""
    from models.screw_sizes import screw_size

    mu = _process_params().mu_head + b.friction.static
    F = clamp_force_N(size)
    return mu * F, mu * F * screw_size(size).dkm_mm * 0.5e-3


def reaction_share(size: str, b: Board) -> float:
    """The share of the tightening torque that reacts into the board."""
    if b.torque_reaction == "full":
        return 1.0
    from models.screw_sizes import screw_size

    p, s = _process_params(), screw_size(size)
    head = p.mu_head * s.dkm_mm / 2
    return head / (0.16 * s.pitch_mm + 0.58 * s.d2_mm * p.mu_thread + head)


def lateral_centring_N(b: Board) -> float:
    mu = _process_params().mu_head
    return b.press_force_N * math.tan(math.radians(COUNTERSINK_HALF_ANGLE_DEG) - math.atan(mu))


def anchor_model(panel, b: Board) -> BoardModel:
    """The board as the sequence planner sees it (``planning.anchoring``)."""
    from models.screw_sizes import SCREW_SIZES

    sizes = sorted({h.size for h in panel.holes})
    return BoardModel(width_m=panel.width_mm * 1e-3, height_m=panel.height_mm * 1e-3, weight_N=board_mass_kg(panel, b) * G,
                      mu_static=b.friction.static, press_force_N=b.press_force_N,
                      torque_Nm={s: SCREW_SIZES[s].target_torque_Nm * reaction_share(s, b) for s in sizes},
                      grip={s: pin_grip(s, b) for s in sizes}, cell_m=b.support_cell_mm * 1e-3)


def holding_couple_Nm(panel, b: Board, hole_id: str, pinned=()):
    """What holds the board against the couple of tightening ``hole_id`` with the screws
    ``pinned`` (ids) tight: carrier friction under weight and press force, the pins' grip."""
    from planning.anchoring import holding_couple_Nm as hold

    ids = [h.id for h in panel.holes]
    xy = np.array([[h.x_mm, h.y_mm] for h in panel.holes]) * 1e-3
    sizes = [h.size for h in panel.holes]
    return hold(anchor_model(panel, b), xy, sizes, ids.index(hole_id), [ids.index(p) for p in pinned])


def friction_step(V, V_free, A, R, caps, torsion=0.0, eps=EPS_V, iterations=IRLS_ITERATIONS):
    """The implicit friction step: V+ = argmin 1/2 (V - V_free)' A (V - V_free) + sum_i caps_i
    |J_i V| + torsion |omega|, J_i V the slip velocity of point R_i (rel. the centre of mass)
    for the twist V = (vx, vy, omega). Iteratively reweighted least squares (a monotone
    majorise-minimise scheme), a fixed number of iterations; exact up to eps m/s."""
    R = np.asarray(R, float).reshape(-1, 2)
    caps = np.asarray(caps, float)
    x = np.array(V_free, float)
    b = A @ np.asarray(V_free, float)
    for _ in range(iterations):
        sx = x[0] - x[2] * R[:, 1]
        sy = x[1] + x[2] * R[:, 0]
        w = caps / np.maximum(np.hypot(sx, sy), eps)
        # sum_i w_i J_i' J_i with J_i = [[1, 0, -ry], [0, 1, rx]]
        H = np.array(A, float)
        sw, wx, wy = w.sum(), (w * R[:, 0]).sum(), (w * R[:, 1]).sum()
        H[0, 0] += sw
        H[1, 1] += sw
        H[0, 2] -= wy
        H[2, 0] -= wy
        H[1, 2] += wx
        H[2, 1] += wx
        H[2, 2] += (w * (R[:, 0] ** 2 + R[:, 1] ** 2)).sum() + torsion / max(abs(x[2]), eps / 0.1)
        x_new = np.linalg.solve(H, b)
        if np.max(np.abs(x_new - x)) < 1e-13:
            x = x_new
            break
        x = x_new

    def J(v):
        d = v - V_free
        sx, sy = v[0] - v[2] * R[:, 1], v[1] + v[2] * R[:, 0]
        return 0.5 * d @ A @ d + float(caps @ np.hypot(sx, sy)) + torsion * abs(v[2])

    # stuck: V = 0 is the exact minimiser whenever it is at least as good as the iterate (the
    # iterations approach a stuck board's zero only geometrically near the breakaway)
    return np.zeros(3) if J(np.zeros(3)) <= J(x) else x


def drift_summary(scenario, records) -> dict:
    """``summary.plate_drift_mm``: how far each hole had moved from its placed position when
    its screw was started (mean, max over the holes), and the largest displacement of any hole
    at the end of the run. A fixtured plate does not move (zeros)."""
    b = getattr(scenario, "board", None)
    if b is None or b.fixtured:
        return {"mean": 0.0, "max": 0.0, "final_max": 0.0, "fixtured": True, "n": len(records)}
    per = [(r.get("plate_drift") or {}).get("hole_mm") for r in records]
    per = [float(v) for v in per if v is not None]
    last = [(r.get("plate_drift") or {}).get("max_mm") for r in records]
    last = [float(v) for v in last if v is not None]
    poses = [(r.get("plate_drift") or {}).get("pose_after") for r in records]
    poses = [p for p in poses if p]
    final = last[-1] if last else None
    if poses:                # the largest displacement of any hole with the board as it ends
        from models.panel import load_panel

        from .scenario import panel_path

        panel = load_panel(panel_path(scenario))
        X0 = plate_pose_W(_identity(), panel, (0.0, 0.0, 0.0))
        X1 = plate_pose_W(_identity(), panel, poses[-1])
        P = np.array([[h.x_mm, h.y_mm, 0.0] for h in panel.holes]) * 1e-3
        d = [np.linalg.norm(((X1 @ p) - (X0 @ p))[:2]) * 1e3 for p in P]
        final = float(max(d)) if d else 0.0
    rate = max_turn_rate_deg_s(records)
    final_step = 6.0 * _process_params().final_rpm
    return {"mean": float(np.mean(per)) if per else None, "max": float(np.max(per)) if per else None,
            "final_max": final, "fixtured": False, "n": len(per),
            "final_pose": poses[-1] if poses else None,
            "max_turn_rate_deg_s": rate, "turn_rate_to_final_step": rate / final_step}


def max_turn_rate_deg_s(records) -> float:
    """The board's fastest turn over the run (deg/s, from each hole's pose track). Set against
    the spindle's final-step rate it says how wrong the still-board process model is: the screw
    advances relative to the board at (1 - ratio) of the spindle's rate, so the torque rises
    that much more slowly and holds the board's breakaway couple for longer -- a turning board
    turns further than this model lets it (its slip is a lower bound, not an upper one)."""
    best = 0.0
    for r in records:
        tr = np.asarray((r.get("plate_drift") or {}).get("track") or [], float).reshape(-1, 4)
        if len(tr) > 1:
            dt, dth = np.diff(tr[:, 0]), np.diff(tr[:, 3])
            ok = dt > 0
            if ok.any():
                best = max(best, float(np.max(np.abs(dth[ok] / dt[ok]))))
    return best


def _identity():
    from pydrake.math import RigidTransform

    return RigidTransform()


def plate_pose_W(X_WF0, panel, pose):
    """{F} in the world for a board pose (dx, dy mm of the centre in the placed {F}, yaw deg):
    the board turned about its centre, then moved."""
    from pydrake.math import RigidTransform, RotationMatrix

    th = math.radians(pose[2])
    c = np.array([panel.width_mm / 2, panel.height_mm / 2, 0.0]) * 1e-3
    R = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1.0]])
    p = c + np.array([pose[0] * 1e-3, pose[1] * 1e-3, 0.0]) - R @ c
    return X_WF0 @ RigidTransform(RotationMatrix(R), p)


def no_fixture_map(panel, b: Board, frictions, masses, order=None):
    """For each (static friction, board mass): the screws predicted to turn the board, in the
    anchored order (``planning.anchoring``) and in ``order`` (default: the paper's row order).
    0 for the anchored order means no fixture is needed: every screw's torque stays below what
    holds the board when it is tightened."""
    import copy

    from planning.anchoring import anchored_order, slip_ratios
    from planning.sequence import row_by_row

    ids, sizes, xy = [h.id for h in panel.holes], [h.size for h in panel.holes], panel.xy()
    base = order or [ids[i] for i in row_by_row(xy)]
    rows = []
    for mu in frictions:
        for m in masses:
            bb = copy.deepcopy(b)
            bb.friction = CarrierFriction(float(mu), float(mu) * b.friction.kinetic / b.friction.static)
            bb.mass_kg = float(m)
            model = anchor_model(panel, bb)
            ap = anchored_order(ids, xy, sizes, base, model)
            r_base = slip_ratios(model, xy * 1e-3, sizes, [ids.index(h) for h in base])
            rows.append({"mu_static": float(mu), "mass_kg": float(m), "anchored_slips": ap.report["anchored"]["predicted_slips"],
                         "base_slips": int(sum(x >= 1 for x in r_base)), "anchors": ap.report["anchors"]})
    return rows


def main(argv=None):
    """``python -m cell.board range [--panel NAME]``: the friction and mass range over which the
    loose board needs no fixture (the planner's holding model)."""
    import argparse

    from models import PANELS_DIR
    from models.panel import load_panel

    ap = argparse.ArgumentParser(prog="python -m cell.board")
    ap.add_argument("what", choices=["range"])
    ap.add_argument("--panel", default="paper_plate")
    a = ap.parse_args(argv)
    panel = load_panel(PANELS_DIR / f"{a.panel}.yaml")
    mus, masses = (0.05, 0.10, 0.15, 0.20, 0.30, 0.45, 0.60), (0.5, 1.0, 2.16, 4.0, 8.0)
    rows = no_fixture_map(panel, Board(fixtured=False), mus, masses)
    print("screws predicted to turn the loose board: anchored order / row order")
    print("mu_s \\ mass kg  " + "  ".join(f"{m:>9g}" for m in masses))
    for mu in mus:
        cells = [r for r in rows if r["mu_static"] == mu]
        print(f"{mu:>14.2f}  " + "  ".join(f"{r['anchored_slips']:>4d} /{r['base_slips']:>3d}" for r in cells))


if __name__ == "__main__":
    main()
