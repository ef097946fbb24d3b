"""The cell as model files: URDF/SDFormat per model and one model-directives file naming them.

``export_cell(scenario, out_dir, true=False)`` writes ``cell.dmd.yaml`` naming the arm
(``arm.urdf``, from its DH table), the end effector (``tool.urdf``) and the work
(``work.sdf``: the table with the fixture block bolted to it, the plate as its render mesh
with countersinks and bores, and the calibration coupon), the plate meshes in ``meshes/``,
and a ``package.xml`` naming the package ``screwcell_cell``, so Drake loads it offline:

    parser = Parser(plant)
    parser.package_map().PopulateFromFolder(DIR)
    ProcessModelDirectives(LoadModelDirectives(f"{DIR}/cell.dmd.yaml"), plant, parser)

and Drake's model viewer opens it (it reads ROS_PACKAGE_PATH for the package)::

    ROS_PACKAGE_PATH=DIR python -m pydrake.visualization.model_visualizer DIR/cell.dmd.yaml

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
MODEL_FILES = ("arm.urdf", "tool.urdf", "work.sdf")


def export_cell(scenario, out_dir, true: bool = False, truth=None) -> Path:
    """Write the cell's model files into ``out_dir``; returns the directives file's path."""
    from models.plate_mesh import write_plate_meshes

    from .station import sample_truth

    truth = truth or sample_truth(scenario)
    out = Path(out_dir)
    panel = _drilled(truth) if true else truth.panel
    plate_obj, bores_obj = write_plate_meshes(panel, out / "meshes", name="plate")
    mesh_uri = {k: f"package://{PACKAGE}/meshes/{Path(p).name}" for k, p in (("plate", plate_obj), ("bores", bores_obj))}
    texts = cell_model_texts(truth, true, mesh_uri)
    texts[DIRECTIVES] = (f"# screwcell {'true' if true else 'nominal'} cell, scenario seed {scenario.random_seed}, panel "
                         f"{truth.panel.name!r}. Load with Parser.package_map().PopulateFromFolder(this folder).\n"
                         + texts[DIRECTIVES])
    texts["package.xml"] = _package_xml(true)
    for name, text in texts.items():
        _write(out / name, text)
    return out / DIRECTIVES


def _drilled(truth):
    return truth.panel.with_holes([h for h in truth.panel.holes if h.id in truth.drilled])


def cell_model_texts(truth, true: bool, mesh_uri: dict) -> dict:
    """{file name: text} of the arm, tool and work models and the directives naming them.
    ``true`` picks the true cell (perturbed arm, tool errors, drawn plate pose, missing and
    covered holes) over the nominal one; ``mesh_uri`` gives the plate's and bores' OBJ URIs.
    Model instances: ``arm``, ``tool`` and ``work`` (bodies table -- with the fixture block
    bolted to it --, plate at {F} and coupon), as ``models.robot`` builds them."""
    from models.arm import arm_urdf
    from models.end_effector import end_effector_urdf
    from models.robot import FIXTURE_HEIGHT, TABLE_SIZE, TABLE_XY

    from .cell_truth import ledge_box_m
    from .station import coupon_layout_F

    panel = _drilled(truth) if true else truth.panel
    if true:
        dh, tool_errors, X_WF, occluded = truth.dh_true, truth.tool_errors_m, truth.X_WF_true, truth.occluded
    else:
        dh, tool_errors, X_WF, occluded = truth.dh_nominal, None, truth.X_WF_nominal, frozenset()
    W, H, T = panel.width_mm * 1e-3, panel.height_mm * 1e-3, panel.thickness_mm * 1e-3
    X_WT = _T([TABLE_XY[0], TABLE_XY[1], -TABLE_SIZE[2] / 2])
    X_T_fix = np.linalg.inv(X_WT) @ X_WF.GetAsMatrix4() @ _T([W / 2, H / 2, -T - FIXTURE_HEIGHT / 2])
    table = [("table", _box(TABLE_SIZE), np.eye(4), (0.32, 0.30, 0.28, 1.0), True),
             ("fixture", _box((W + 0.04, H + 0.04, FIXTURE_HEIGHT)), X_T_fix, (0.2, 0.22, 0.25, 1.0), True)]
    plate = [("plate", _mesh(mesh_uri["plate"]), np.eye(4), (0.78, 0.79, 0.80, 1.0), False),
             ("plate_box", _box((W, H, T)), _T([W / 2, H / 2, -T / 2]), None, True)]
    if panel.holes:
        plate.append(("bores", _mesh(mesh_uri["bores"]), np.eye(4), (0.03, 0.03, 0.035, 1.0), False))
    for h in truth.panel.holes:
        if h.id in occluded:
            plate.append((f"cover_{h.id}", _cylinder(0.6e-3 * h.countersink_mm + 1e-3, 0.0004),
                          _T([h.x_mm * 1e-3, h.y_mm * 1e-3, 0.0002]), (0.12, 0.35, 0.15, 1.0), False))
    lay = coupon_layout_F(truth.panel)
    X_WFn = truth.X_WF_nominal     # the coupon's stand is bolted to the table by the drawing
    c_W = X_WFn @ np.r_[lay["centre"] * 1e-3, 0.0]
    half, m = lay["half"] * 1e-3, (lay["marker"] - lay["centre"]) * 1e-3
    coupon = [("coupon", _box((2 * half, 2 * half, c_W[2])), _T([0, 0, -c_W[2] / 2]), (0.93, 0.93, 0.91, 1.0), False),
              ("marker", _cylinder(lay["marker_radius"] * 1e-3, 0.0001), _T([m[0], m[1], 0.00005]), (0.02, 0.02, 0.02, 1.0), False)]
    if truth.reference_ledge:
        # the stand's reference ledge (servo.attitude: probe), the table's colour: the camera sees what it saw
        size, centre = ledge_box_m(lay, c_W[2])
        coupon.append(("ledge", _box(size), _T(centre), (0.32, 0.30, 0.28, 1.0), False))
    X_W_coupon = np.eye(4)
    X_W_coupon[:3, :3] = X_WFn.rotation().matrix()
    X_W_coupon[:3, 3] = c_W
    # the plain far coupon beyond the plate's far edge (offset map), same size and face height
    coupon_far = [("coupon_far", _box((2 * half, 2 * half, c_W[2])), _T([0, 0, -c_W[2] / 2]), (0.93, 0.93, 0.91, 1.0), False)]
    X_W_far = X_W_coupon.copy()
    X_W_far[:3, 3] = X_WFn @ np.r_[lay["far_centre"] * 1e-3, 0.0]
    welds = [("world", "arm::base_link", None), ("arm::flange", "tool::tool_flange", None),
             ("world", "work::table", X_WT), ("world", "work::plate", X_WF.GetAsMatrix4()),
             ("world", "work::coupon", X_W_coupon), ("world", "work::coupon_far", X_W_far)]
    lines = ["directives:"]
    for name, file in (("arm", "arm.urdf"), ("tool", "tool.urdf"), ("work", "work.sdf")):
        lines.append(f"- add_model:\n    name: {name}\n    file: package://{PACKAGE}/{file}")
    for parent, child, X in welds:
        lines.append(f"- add_weld:\n    parent: {parent}\n    child: {child}" + ("" if X is None else "\n" + _x_pc(X)))
    return {"arm.urdf": arm_urdf(dh, name="arm"), "tool.urdf": end_effector_urdf("tool", tool_errors_m=tool_errors),
            "work.sdf": _sdf("work", {"table": table, "plate": plate, "coupon": coupon, "coupon_far": coupon_far}),
            DIRECTIVES: "\n".join(lines) + "\n"}


def cached_true_cell(truth) -> Path:
    """The true cell's model folder for the station, in a cache keyed by its content (the
    plate meshes come from ``models.plate_mesh``'s own cache), so a rebuilt station parses
    the same files and writes nothing new."""
    import hashlib

    from models.plate_mesh import cache_root, cached_plate_meshes

    plate_obj, bores_obj = cached_plate_meshes(_drilled(truth))
    texts = cell_model_texts(truth, True, {"plate": Path(plate_obj).resolve().as_uri(), "bores": Path(bores_obj).resolve().as_uri()})
    texts["package.xml"] = _package_xml(True)
    key = hashlib.sha256("\0".join(f"{k}\0{v}" for k, v in sorted(texts.items())).encode()).hexdigest()[:20]
    folder = cache_root() / "cells" / key
    try:
        if not (folder / DIRECTIVES).is_file():
            for name, text in texts.items():
                if name != DIRECTIVES:
                    _write(folder / name, text)
            _write(folder / DIRECTIVES, texts[DIRECTIVES])    # last: its presence means complete
    except OSError:
        import tempfile

        folder = Path(tempfile.mkdtemp(prefix="screwcell_cell_"))
        for name, text in texts.items():
            _write(folder / name, text)
    return folder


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


def load_cell(folder, plant, only=None):
    """Add an exported cell to ``plant`` from its directives (``only``: just these model
    instances, e.g. ("arm", "tool")); returns the model instances."""
    from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives

    parser = make_parser(plant, folder)
    directives = LoadModelDirectives(str(Path(folder) / DIRECTIVES))
    if only is not None:
        def keep(d):
            if d.add_model is not None:
                return d.add_model.name in only
            if d.add_weld is not None:
                return d.add_weld.child.split("::")[0] in only
            return True

        directives.directives = [d for d in directives.directives if keep(d)]
    return ProcessModelDirectives(directives, plant, parser)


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
    return ("    X_PC:\n      translation: [" + ", ".join(f"{v:.17g}" for v in t) + "]\n"
            "      rotation: !Rpy {deg: [" + ", ".join(f"{v:.17g}" for v in deg) + "]}")


def _pose(X) -> str:
    r, p, y = _rpy(X[:3, :3])
    return "<pose>" + " ".join(f"{v:.17g}" for v in (*X[:3, 3], r, p, y)) + "</pose>"


def _box(size):
    return "<box><size>" + " ".join(f"{v:.9g}" for v in size) + "</size></box>"


def _cylinder(radius, length):
    return f"<cylinder><radius>{radius:.9g}</radius><length>{length:.9g}</length></cylinder>"


def _mesh(uri):
    return f"<mesh><uri>{uri}</uri></mesh>"


FRICTION = ("0.6", "0.5")     # static, dynamic: as models.robot


def _sdf(name, links: dict) -> str:
    """A model of links (each welded by the directives) with visuals (rgba) and collisions
    (collision=True adds one of the same shape; rgba None makes a collision only)."""
    parts = []
    for link, geoms in links.items():
        body = []
        for gname, shape, X, rgba, collision in geoms:
            if rgba is not None:
                color = " ".join(f"{c:g}" for c in rgba)
                body.append(f'      <visual name="{gname}_visual">{_pose(X)}<geometry>{shape}</geometry>'
                            f"<material><diffuse>{color}</diffuse></material></visual>")
            if collision:
                body.append(f'      <collision name="{gname}_collision">{_pose(X)}<geometry>{shape}</geometry>'
                            f"<drake:proximity_properties><drake:mu_static>{FRICTION[0]}</drake:mu_static>"
                            f"<drake:mu_dynamic>{FRICTION[1]}</drake:mu_dynamic></drake:proximity_properties></collision>")
        inner = "\n".join(body)
        parts.append(f"""    <link name="{link}">
      <inertial><mass>1.0</mass><inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz></inertia></inertial>
{inner}
    </link>""")
    links_text = "\n".join(parts)
    return f"""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{name}">
{links_text}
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
