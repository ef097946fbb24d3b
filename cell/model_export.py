"""The cell as model files: URDF/SDFormat per model and one model-directives file naming them.

``export_cell(scenario, out_dir, true=False)`` writes ``cell.dmd.yaml`` with the arm (URDF
from its DH table), the end effector (URDF), the table, the fixture, the calibration coupon
and the plate (SDFormat, the plate as its render mesh with countersinks and bores), plus a
``package.xml`` naming the package ``screwcell_cell``, so Drake loads it offline:

    parser = Parser(plant)
    parser.package_map().PopulateFromFolder(DIR)
    ProcessModelDirectives(LoadModelDirectives(f"{DIR}/cell.dmd.yaml"), plant, parser)

The nominal cell is what the controller believes (drawing DH table, nominal tool frames and
plate pose); ``true=True`` writes the scenario's sampled true cell instead (perturbed DH
table and encoder zeros, tool mounting errors, the drawn plate pose, missing and covered
holes), which is the world ``cell.station`` simulates.

Drake 1.51's ``Parser()`` registers the remote ``drake_models`` package when constructed,
which throws when ``DRAKE_ALLOW_NETWORK`` excludes ``package_map``; ``make_parser`` lifts
that for the constructor only. Nothing here names drake_models, so nothing is downloaded.
"""
from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path

import numpy as np

PACKAGE = "screwcell_cell"
DIRECTIVES = "cell.dmd.yaml"
MODEL_FILES = ("arm.urdf", "tool.urdf", "table.sdf", "fixture.sdf", "plate.sdf", "coupon.sdf")


def export_cell(scenario, out_dir, true: bool = False, truth=None) -> Path:
    """Write the cell's model files into ``out_dir``; returns the directives file's path."""
    from models.arm import arm_urdf
    from models.end_effector import end_effector_urdf
    from models.plate_mesh import write_plate_meshes
    from models.robot import FIXTURE_HEIGHT, TABLE_SIZE, TABLE_XY

    from .station import coupon_layout_F, sample_truth

    truth = truth or sample_truth(scenario)
    out = Path(out_dir)
    (out / "meshes").mkdir(parents=True, exist_ok=True)
    panel = truth.panel
    if true:
        dh, tool_errors, X_WF = truth.dh_true, truth.tool_errors_m, truth.X_WF_true
        panel = panel.with_holes([h for h in panel.holes if h.id in truth.drilled])
        occluded = truth.occluded
    else:
        dh, tool_errors, X_WF, occluded = truth.dh_nominal, None, truth.X_WF_nominal, frozenset()
    W, H, T = panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3
    _write(out / "package.xml", _package_xml(true))
    _write(out / "arm.urdf", arm_urdf(dh, name="arm"))
    _write(out / "tool.urdf", end_effector_urdf("tool", tool_errors_m=tool_errors))
    _write(out / "table.sdf", _sdf("table", [("table", _box(TABLE_SIZE), np.eye(4), (0.32, 0.30, 0.28, 1.0), True)]))
    _write(out / "fixture.sdf", _sdf("fixture", [("fixture", _box((W + 0.04, H + 0.04, FIXTURE_HEIGHT)),
                                                  _T([0, 0, -FIXTURE_HEIGHT / 2]), (0.2, 0.22, 0.25, 1.0), True)]))
    plate_obj, bores_obj = write_plate_meshes(panel, out / "meshes", name="plate")
    plate_geoms = [("plate", _mesh(plate_obj, out), np.eye(4), (0.78, 0.79, 0.80, 1.0), False),
                   ("plate_collision", _box((W, H, T)), _T([W / 2, H / 2, -T / 2]), None, True)]
    if panel.holes:
        plate_geoms.append(("bores", _mesh(bores_obj, out), np.eye(4), (0.03, 0.03, 0.035, 1.0), False))
    for h in truth.panel.holes:
        if h.id in occluded:
            plate_geoms.append((f"cover_{h.id}", _cylinder(0.6e-3 * h.countersink_mm + 1e-3, 0.0004),
                                _T([h.x_mm * 1e-3, h.y_mm * 1e-3, 0.0002]), (0.12, 0.35, 0.15, 1.0), False))
    _write(out / "plate.sdf", _sdf("plate", plate_geoms))
    lay = coupon_layout_F(truth.panel)
    X_WFn = truth.X_WF_nominal     # the coupon's stand is bolted to the table by the drawing
    c_W = X_WFn @ np.r_[lay["centre"] * 1e-3, 0.0]
    half, m = lay["half"] * 1e-3, (lay["marker"] - lay["centre"]) * 1e-3
    _write(out / "coupon.sdf", _sdf("coupon", [
        ("coupon", _box((2 * half, 2 * half, c_W[2])), _T([0, 0, -c_W[2] / 2]), (0.93, 0.93, 0.91, 1.0), False),
        ("marker", _cylinder(lay["marker_radius"] * 1e-3, 0.0001), _T([m[0], m[1], 0.00005]), (0.02, 0.02, 0.02, 1.0), False)]))
    X_W_fix = X_WF.GetAsMatrix4() @ _T([W / 2, H / 2, -T])
    X_W_coupon = np.eye(4)
    X_W_coupon[:3, :3] = X_WFn.rotation().matrix()
    X_W_coupon[:3, 3] = c_W
    welds = [("arm", "world", "arm::base_link", None), ("tool", "arm::flange", "tool::tool_flange", None),
             ("table", "world", "table::table", _T([TABLE_XY[0], TABLE_XY[1], -TABLE_SIZE[2] / 2])),
             ("fixture", "world", "fixture::fixture", X_W_fix),
             ("plate", "world", "plate::plate", X_WF.GetAsMatrix4()),
             ("coupon", "world", "coupon::coupon", X_W_coupon)]
    lines = [f"# screwcell {'true' if true else 'nominal'} cell, scenario seed {scenario.random_seed}; "
             f"panel {truth.panel.name!r}. Load with Parser.package_map().PopulateFromFolder(this folder).",
             "directives:"]
    files = dict(zip(("arm", "tool", "table", "fixture", "plate", "coupon"), MODEL_FILES))
    for name, parent, child, X in welds:
        lines.append(f"- add_model:\n    name: {name}\n    file: package://{PACKAGE}/{files[name]}")
        lines.append(f"- add_weld:\n    parent: {parent}\n    child: {child}" + ("" if X is None else "\n" + _x_pc(X)))
    path = out / DIRECTIVES
    _write(path, "\n".join(lines) + "\n")
    return path


@contextlib.contextmanager
def _parser_network_allowed():
    """Let ``Parser()`` register (not fetch) drake_models while DRAKE_ALLOW_NETWORK forbids it."""
    old = os.environ.get("DRAKE_ALLOW_NETWORK")
    if old is not None and "package_map" not in old.split(":"):
        os.environ["DRAKE_ALLOW_NETWORK"] = ":".join(filter(None, [old, "package_map"]))
    try:
        yield
    finally:
        if old is not None:
            os.environ["DRAKE_ALLOW_NETWORK"] = old


def make_parser(plant, folder=None):
    """A Parser whose package map knows the exported folder (no network use)."""
    from pydrake.multibody.parsing import Parser

    with _parser_network_allowed():
        parser = Parser(plant)
    if folder is not None:
        parser.package_map().PopulateFromFolder(str(folder))
    return parser


def load_cell(folder, plant):
    """Add an exported cell to ``plant`` from its directives; returns the model instances."""
    from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives

    parser = make_parser(plant, folder)
    return ProcessModelDirectives(LoadModelDirectives(str(Path(folder) / DIRECTIVES)), plant, parser)


# ---------------------------------------------------------------------------- file text
def _write(path: Path, text: str):
    from models.plate_mesh import _atomic_write

    _atomic_write(path, text)


def _T(p):
    M = np.eye(4)
    M[:3, 3] = p
    return M


def _rpy(R):
    from pydrake.math import RollPitchYaw, RotationMatrix

    return RollPitchYaw(RotationMatrix(R)).vector()


def _x_pc(X) -> str:
    deg = [math.degrees(a) for a in _rpy(X[:3, :3])]
    t = X[:3, 3]
    return ("    X_PC:\n      translation: [" + ", ".join(f"{v:.12g}" for v in t) + "]\n"
            "      rotation: !Rpy {deg: [" + ", ".join(f"{v:.12g}" for v in deg) + "]}")


def _pose(X) -> str:
    r, p, y = _rpy(X[:3, :3])
    return "<pose>" + " ".join(f"{v:.12g}" for v in (*X[:3, 3], r, p, y)) + "</pose>"


def _box(size):
    return "<box><size>" + " ".join(f"{v:.9g}" for v in size) + "</size></box>"


def _cylinder(radius, length):
    return f"<cylinder><radius>{radius:.9g}</radius><length>{length:.9g}</length></cylinder>"


def _mesh(obj_path, out: Path):
    rel = Path(obj_path).resolve().relative_to(out.resolve())
    return f"<mesh><uri>package://{PACKAGE}/{rel.as_posix()}</uri></mesh>"


def _sdf(name, geoms) -> str:
    """One static-welded link ``name`` with visuals (rgba) and collisions (collision=True adds
    a collision of the same shape; rgba None makes a collision only)."""
    body = []
    for gname, shape, X, rgba, collision in geoms:
        if rgba is not None:
            color = " ".join(f"{c:g}" for c in rgba)
            body.append(f'      <visual name="{gname}_visual">{_pose(X)}<geometry>{shape}</geometry>'
                        f"<material><diffuse>{color}</diffuse></material></visual>")
        if collision:
            body.append(f'      <collision name="{gname}_collision">{_pose(X)}<geometry>{shape}</geometry></collision>')
    inner = "\n".join(body)
    return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{name}">
    <link name="{name}">
      <inertial><mass>1.0</mass><inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz></inertia></inertial>
{inner}
    </link>
  </model>
</sdf>
"""


def _package_xml(true: bool) -> str:
    return f"""<?xml version="1.0"?>
<package format="2">
  <name>{PACKAGE}</name>
  <version>0.0.0</version>
  <description>screwcell {'true' if true else 'nominal'} cell exported by `screwcell model export`</description>
  <maintainer email="screwcell@example.invalid">screwcell</maintainer>
  <license>Apache-2.0</license>
</package>
"""
