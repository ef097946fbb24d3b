"""The plan as a robot takes it: per-hole table and photo stops with joint values in degrees
(units in the key names), the CSV of the same table, and reach errors that name every hole
out of reach and the plate pose instead of the first IK failure."""
from __future__ import annotations

import math

from models.errors import InputError

FIG1_AMBIGUITY = 0.999   # a photo whose constellation a shifted copy matches fully: paper Fig. 1's risk


def _deg(q):
    return [round(math.degrees(float(v)), 6) for v in q]


def plate_pose_text(X_WF, panel) -> str:
    """The plate pose in words, for reach errors."""
    import numpy as np

    if X_WF is None:
        from models.robot import default_plate_pose

        X_WF = default_plate_pose(panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3)
        how = "default pose"
    else:
        how = "pose"
    M = X_WF.GetAsMatrix4() if hasattr(X_WF, "GetAsMatrix4") else np.asarray(X_WF)
    yaw = math.degrees(math.atan2(M[1, 0], M[0, 0]))
    x, y, z = M[:3, 3]
    return f"plate {how}: corner a at ({x:.3f}, {y:.3f}, {z:.3f}) m in the robot base frame, yaw {yaw:.1f} deg"


def unreachable(panel, X_WF):
    """Ids of the holes that no camera or driver stop reaches, each tried on its own from the
    canonical branch, so the error can name all of them, not only the first IK failure."""
    from .ik import IkError, _solver_for

    solver = _solver_for(X_WF, (panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3))
    holes = []
    for h in panel.holes:
        try:
            q = solver.camera((h.x_mm, h.y_mm)).q
            solver.driver((h.x_mm, h.y_mm), q)
        except IkError:
            holes.append(h.id)
    return holes


def reach_error(source, panel, X_WF, err, label, feeders=None, feeder_source=None):
    """One line for an unreachable stop: the holes out of reach, or the presenter feeder whose
    stop it is (``feeders``: {size: (x, y) mm in {F}}), or the stop's position."""
    holes = unreachable(panel, X_WF)
    where = plate_pose_text(X_WF, panel) + (f" ({label})" if label else "")
    if holes:
        shown = ", ".join(holes[:12]) + (f", ... ({len(holes)} in all)" if len(holes) > 12 else "")
        return InputError(source, "reach", f"{len(holes)} of {len(panel.holes)} holes are out of the arm's reach: "
                                           f"{shown}; {where}")
    import re

    m = re.search(r"over \((-?[\d.]+), (-?[\d.]+)\) mm", str(err))
    if m:
        x, y = float(m.group(1)), float(m.group(2))
        at = [h.id for h in panel.holes if abs(h.x_mm - x) < 0.006 and abs(h.y_mm - y) < 0.006]
        fed = [s for s, (fx, fy) in (feeders or {}).items() if abs(fx - x) < 0.006 and abs(fy - y) < 0.006]
        if fed and not at:
            return InputError(feeder_source or source, f"feeder.positions_mm.{fed[0]}", f"the presenter feeder at ({x:.2f}, {y:.2f}) mm "
                                                                        f"in {{F}} is out of the arm's reach; {where}")
        what = f"hole {', '.join(at)}" if at else f"the stop over ({x:.2f}, {y:.2f}) mm in {{F}}"
        return InputError(source, "reach", f"the arm cannot reach {what} on the branch of its neighbouring stops "
                                           f"(each hole alone is reachable; move the plate closer); {where}")
    return InputError(source, "reach", f"a stop is out of the arm's reach ({err}); {where}")


def hole_table(plan, panel):
    """Per hole in screw order: what a robot program needs, units in the key names."""
    photo_of = {hid: k for k, p in enumerate(plan.photos) for hid in p.hole_ids}
    rows = []
    for k, hid in enumerate(plan.sequence):
        h = panel.hole(hid)
        rows.append({"order": k + 1, "hole_id": hid, "size": h.size, "x_F_mm": round(h.x_mm, 4),
                     "y_F_mm": round(h.y_mm, 4), "photo": photo_of.get(hid),
                     "camera_q_deg": _deg(plan.hole_camera_q[hid]), "driver_q_deg": _deg(plan.hole_driver_q[hid])})
    return rows


def photo_stops(plan):
    stops = []
    for k, idx in enumerate(plan.photo_order):
        p = plan.photos[idx]
        stops.append({"order": k + 1, "photo": int(idx), "center_x_F_mm": round(p.center_mm[0], 4),
                      "center_y_F_mm": round(p.center_mm[1], 4), "camera_q_deg": _deg(plan.photo_q[idx]),
                      "holes": list(p.hole_ids), "ambiguity": round(p.ambiguity, 4),
                      "fig1_risk": bool(p.ambiguity >= FIG1_AMBIGUITY)})
    return stops


CSV_COLUMNS = (["order", "hole_id", "size", "x_F_mm", "y_F_mm", "photo"]
               + [f"camera_q{i}_deg" for i in range(1, 7)] + [f"driver_q{i}_deg" for i in range(1, 7)])


def write_csv(path, rows, inputs=None, force=False):
    import csv
    import io

    from models.outputs import write_text

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([r["order"], r["hole_id"], r["size"], r["x_F_mm"], r["y_F_mm"], r["photo"]]
                   + r["camera_q_deg"] + r["driver_q_deg"])
    write_text(path, buf.getvalue(), flag="--csv", inputs=inputs, force=force)
