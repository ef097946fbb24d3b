"""The run in Meshcat: the live view while it runs and the self-contained recording after.

``open_meshcat`` starts Drake's Meshcat server on the loopback interface only (a port of your
choice, or the first free one from 7000). The MeshcatVisualizer in the station draws the cell
live; the recording is published at the end into ``playback.html``, which opens offline.
Screws appear in their holes as they are tightened; failed holes get a red mark.
"""
from __future__ import annotations

import numpy as np

from .records import atomic_write


def open_meshcat(port: int | None = None):
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams(host="localhost")
    if port is not None:
        params.port = int(port)
    return Meshcat(params)


def loopback_url(meshcat) -> str:
    """The server's address on the loopback interface (Meshcat's own ``web_url`` names the
    host it was asked for; ``localhost`` binds 127.0.0.1)."""
    return f"http://127.0.0.1:{meshcat.port()}"


def find_visualizer(station):
    from pydrake.geometry import MeshcatVisualizer

    return next((s for s in station.GetSystems() if isinstance(s, MeshcatVisualizer)), None)


def add_screw_objects(meshcat, truth):
    from pydrake.geometry import Cylinder, Rgba
    from pydrake.math import RigidTransform

    up = truth.X_WF_true.rotation().col(2)
    for h in truth.panel.holes:
        p = truth.hole_xyz_W[h.id]
        base = f"/results/{h.id}"
        meshcat.SetObject(f"{base}/screw", Cylinder(0.5e-3 * h.countersink_mm, 0.004), Rgba(0.85, 0.7, 0.25, 1.0))
        meshcat.SetObject(f"{base}/failed", Cylinder(0.9e-3 * h.countersink_mm, 0.003), Rgba(0.9, 0.1, 0.1, 1.0))
        meshcat.SetTransform(f"{base}/screw", RigidTransform(truth.X_WF_true.rotation(), p + up * 0.002))
        meshcat.SetTransform(f"{base}/failed", RigidTransform(truth.X_WF_true.rotation(), p + up * 0.0015))
        meshcat.SetProperty(f"{base}/screw", "visible", False)
        meshcat.SetProperty(f"{base}/failed", "visible", False)


def show_screw(meshcat, visualizer, rec, t, live=False, truth=None):
    """The hole's screw (or red mark) from time t on: in the recording, and live if asked. On
    a loose board (the record has the board's pose) the screw sits where its hole has moved to;
    the plate itself moves in the recording as the plant's body does."""
    hid = rec["screwed_hole_id"] if rec["result"] == "ok" and rec.get("screwed_hole_id") else rec["hole_id"]
    path = f"/results/{hid}/" + ("screw" if rec["result"] == "ok" else "failed")
    pose = (rec.get("plate_drift") or {}).get("pose_after")
    X = None
    if truth is not None and pose is not None:
        from pydrake.math import RigidTransform

        from .board import plate_pose_W

        X_WF = plate_pose_W(truth.X_WF_true, truth.panel, pose)
        h = truth.panel.hole(hid)
        up = X_WF.rotation().col(2)
        lift = 0.002 if path.endswith("screw") else 0.0015
        X = RigidTransform(X_WF.rotation(), X_WF @ (np.array([h.x_mm, h.y_mm, 0.0]) * 1e-3) + up * lift)
    if live:
        meshcat.SetProperty(path, "visible", True)
        if X is not None:
            meshcat.SetTransform(path, X)
    anim = visualizer.get_mutable_recording()
    anim.SetProperty(0, path, "visible", False)
    anim.SetProperty(anim.frame(t), path, "visible", True)
    if X is not None:
        anim.SetTransform(anim.frame(t), path, X)


def publish(meshcat, visualizer, truth, path):
    """Publish the recording and write it as one self-contained HTML file."""
    visualizer.StopRecording()
    visualizer.PublishRecording()
    panel = truth.panel
    # look at the plate from the front-left, above: the whole cell, the holes still visible
    c = truth.X_WF_true @ (np.array([panel.width_mm / 2, panel.height_mm / 2, 0.0]) * 1e-3)
    meshcat.SetCameraPose(c + np.array([-0.52, -0.64, 0.69]), c + np.array([0.08, 0.0, 0.11]))
    atomic_write(path, meshcat.StaticHtml())
