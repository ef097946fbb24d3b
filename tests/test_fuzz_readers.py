"""Seeded fuzz over every reader a user can feed: panel YAML and hole CSV, the calibration
CSVs, DXF drawings, scenario YAML, plan's feeding YAML, a run folder's run.json and log (what
--resume reads) and the quality readers (through ``screwcell quality
classify``). Each valid input is truncated, byte-flipped, re-encoded, given NaN/inf and has
fields dropped; every outcome must be success or one ``screwcell: error:`` line, never a
traceback. 16 cases per reader, 12 readers: 192 cases, the same ones on every run."""
import io
import re
import shutil
import traceback
from pathlib import Path

import numpy as np

from cell.cli import main
from models.errors import InputError

CASES_PER_READER = 16
NUMBER = re.compile(rb"(?<![A-Za-z_])-?\d+(?:\.\d+)?")

PANEL = b"""panel:
  name: fuzz
  width_mm: 200
  height_mm: 100
  thickness_mm: 5
  holes:
    - {id: A, x_mm: 30, y_mm: 40, size: M3}
    - {id: B, x_mm: 60, y_mm: 40, size: M4, countersink_mm: 9.5}
    - {id: C, x_mm: 150, y_mm: 70, size: M2.5}
"""
HOLES_CSV = b"id,x_mm,y_mm,size,countersink_mm\nA,30,40,M3,\nB,60,40,M4,9.5\nC,150,70,M2.5,\n"
NINE = (b"row_px,col_px,x_mm,y_mm\n79.02,66.95,374.757,-19.774\n49.91,1816.61,374.823,10.873\n"
        b"80.22,3592.19,375.929,41.958\n1333.11,68.42,396.523,-20.117\n1358.83,1891.15,397.565,11.794\n"
        b"1292.22,3589.96,396.963,41.563\n2671.97,41.37,419.751,-20.984\n2702.25,1842.53,420.865,10.548\n"
        b"2687.39,3578.81,421.174,40.957\n")
THREE = b"x_mm,y_mm,z_mm,x_F_mm,y_F_mm\n-550,250,28,0,0\n-550,-250,28,500,0\n-350,0,28,250,200\n"
SCENARIO = (b"panel: paper_plate\nplate: {nominal_xyz_m: [-0.55, 0.25, 0.028], nominal_yaw_deg: -90.0}\n"
            b"camera: {name: camera, width: 916, height: 687, focal: !FocalLength {x: 2142.857, y: 2142.857}, "
            b"renderer_name: vtk}\nservo: {tolerance_mm: 0.025, accept_mm: 0.04}\n"
            b"screwdriver: {feed: presenter, feeders: [{size: M3, position_mm: [-40, 20]}]}\nrandom_seed: 1\n")


FEEDING = (b"feeder: {kind: presenter, positions_mm: {M3: [-40, 20], M4: [-40, 60], M2.5: [-40, 100]}}\n"
           b"cycle_times: {photo_s: 0.3, servo_s: 1.0, screw_s: 1.1}\n")
RUN_JSON = b'{"scenario": "fast", "max_holes": 2, "started": "2026-01-01T00:00:00"}\n'
RUN_LOG = b'{"type": "hole", "hole_id": "P100", "result": "ok"}\n{"type": "hole", "hole_id": "P101", "result": "ok"}\n'


def _dxf_bytes() -> bytes:
    import ezdxf

    doc = ezdxf.new("R2010")
    doc.units = 4
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (200, 0), (200, 100), (0, 100)], close=True)
    blk = doc.blocks.new("M4HOLE")
    blk.add_circle((0, 0), 1.65)
    blk.add_circle((0, 0), 4.7)
    msp.add_blockref("M4HOLE", (60, 40), dxfattribs={"rotation": 30})
    msp.add_circle((30, 40), 1.25)
    msp.add_circle((150, 70), 1.5)
    msp.add_text("M3", dxfattribs={"height": 2}).set_placement((153, 73))
    msp.add_circle((100, 20), 3.0)
    s = io.StringIO()
    doc.write(s)
    return s.getvalue().encode()


def mutate(data: bytes, rng, kind: str) -> bytes:
    if kind == "truncate":
        return data[: int(rng.integers(0, len(data)))]
    if kind == "flip":
        b = bytearray(data)
        for _ in range(int(rng.integers(1, 9))):
            b[int(rng.integers(0, len(b)))] = int(rng.integers(0, 256))
        return bytes(b)
    if kind == "encoding":
        text = data.decode("utf-8")
        k = int(rng.integers(0, len(text)))
        text = text[:k] + "\u00e9\u00b0\u00b5" + text[k:]
        return text.encode(["utf-16", "latin-1", "cp1252", "utf-32"][int(rng.integers(0, 4))])
    if kind == "nan":
        nums = list(NUMBER.finditer(data))
        m = nums[int(rng.integers(0, len(nums)))]
        return data[:m.start()] + [b"nan", b"inf", b"-inf", b"1e999", b".nan", b"NaN"][int(rng.integers(0, 6))] + data[m.end():]
    if kind == "drop":
        lines = data.split(b"\n")
        del lines[int(rng.integers(0, len(lines)))]
        return b"\n".join(lines)
    if kind == "drop_field":      # one comma-, colon- or brace-separated field removed
        parts = re.split(rb"([,{}\n])", data)
        idx = [i for i, p in enumerate(parts) if p.strip() and p not in (b",", b"{", b"}", b"\n")]
        del parts[idx[int(rng.integers(0, len(idx)))]]
        return b"".join(parts)
    raise ValueError(kind)


KINDS = ("truncate", "flip", "encoding", "nan", "drop", "drop_field")


def _cases(name, data, seed):
    rng = np.random.default_rng([seed, sum(name.encode())])
    out = [b""]
    for k in range(CASES_PER_READER - 1):
        out.append(mutate(data, rng, KINDS[k % len(KINDS)]))
    return out


def _run_cli(argv, capsys):
    """None when the outcome is acceptable, else a description of what went wrong."""
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    except Exception:
        return "traceback: " + traceback.format_exc().strip().splitlines()[-1]
    err = capsys.readouterr().err
    if rc == 0:
        return None
    last = err.strip().splitlines()[-1] if err.strip() else ""
    others = [ln for ln in err.strip().splitlines()[:-1] if not ln.startswith(("screwcell: note:", "screwcell: warning:"))]
    if rc != 2 or not last.startswith("screwcell: error:") or others or "Traceback" in err:
        return f"rc {rc}: {err.strip()[-300:]!r}"
    return None


def _run_inprocess(fn):
    try:
        fn()
    except InputError as e:
        line = f"screwcell: error: {e}"
        return None if "\n" not in line else f"multi-line error {line!r}"
    except Exception:
        return "traceback: " + traceback.format_exc().strip().splitlines()[-1]
    return None


def _fuzz(tmp_path, capsys, name, data, argv_for, suffix, seed=5, inprocess=None):
    failures = []
    for i, blob in enumerate(_cases(name, data, seed)):
        path = tmp_path / f"{name}_{i}{suffix}"
        path.write_bytes(blob)
        problem = _run_inprocess(lambda: inprocess(path)) if inprocess else _run_cli(argv_for(path), capsys)
        if problem:
            failures.append(f"{name} case {i}: {problem}")
    return failures


def test_fuzz_panel_calibration_dxf_and_scenario_readers(tmp_path, capsys):
    holes_dir = tmp_path / "h"
    holes_dir.mkdir()
    failures = []
    failures += _fuzz(tmp_path, capsys, "panel", PANEL, lambda p: ["panel", "check", str(p)], ".yaml")

    def holes_argv(p):
        y = p.with_suffix(".yaml")
        y.write_text(f"panel: {{name: h, width_mm: 200, height_mm: 100, thickness_mm: 5, holes_csv: {p.name}}}\n")
        return ["panel", "check", str(y)]

    failures += _fuzz(holes_dir, capsys, "holes", HOLES_CSV, holes_argv, ".csv")
    failures += _fuzz(tmp_path, capsys, "nine", NINE, lambda p: ["calibrate", "nine-point", str(p)], ".csv")
    failures += _fuzz(tmp_path, capsys, "three", THREE, lambda p: ["calibrate", "three-point", str(p)], ".csv")
    failures += _fuzz(tmp_path, capsys, "dxf", _dxf_bytes(),
                      lambda p: ["panel", "import", str(p), "-o", str(p.with_suffix(".yaml")), "--thickness-mm", "5"],
                      ".dxf")

    def scenario(path):     # what simulate and plan --scenario read, without running either
        from cell.plan_cli import context_from_scenario, is_cell_scenario

        if is_cell_scenario(str(path)):
            context_from_scenario(str(path), None)      # load_scenario, then the camera and plate pose

    failures += _fuzz(tmp_path, capsys, "scenario", SCENARIO, None, ".yaml", inprocess=scenario)

    def feeding(path):      # plan's own feeding file (--scenario FEED.yaml)
        from models.panel import load_panel
        from planning.cli import _scenario

        p = tmp_path / "panel_ok.yaml"
        p.write_bytes(PANEL)
        _scenario(str(path), load_panel(p))

    failures += _fuzz(tmp_path, capsys, "feeding", FEEDING, None, ".yaml", inprocess=feeding)

    def run_record(path):   # what --resume reads before it starts: run.json and the log
        from cell.simulate_cli import remaining_holes

        d = tmp_path / f"run_{path.stem}"
        d.mkdir()
        if "log" in path.stem:
            (d / "run.json").write_text('{"scenario": "fast", "max_holes": 3}')
            shutil.copy(path, d / "log.jsonl")
        else:
            shutil.copy(path, d / "run.json")
        remaining_holes(d)

    failures += _fuzz(tmp_path, capsys, "runjson", RUN_JSON, None, ".json", inprocess=run_record)
    failures += _fuzz(tmp_path, capsys, "runlog", RUN_LOG, None, ".log", inprocess=run_record)
    assert not failures, "\n".join(failures)


def test_fuzz_quality_readers_through_classify(tmp_path, capsys):
    from quality import fit_templates
    from quality.process_model import synthetic_curves
    from quality.readers import write_csv_curve

    rng = np.random.default_rng(3)
    ts = fit_templates(synthetic_curves("M3", 3, rng), screw_type="M3")
    tpl = tmp_path / "templates.json"
    ts.save(tpl)
    curve = tmp_path / "curve.csv"
    write_csv_curve(curve, synthetic_curves("M3", 1, np.random.default_rng(4))[0])
    failures = []
    failures += _fuzz(tmp_path, capsys, "curve_csv", curve.read_bytes(),
                      lambda p: ["quality", "classify", str(tpl), str(p)], ".csv")
    failures += _fuzz(tmp_path, capsys, "templates", tpl.read_bytes(),
                      lambda p: ["quality", "classify", str(p), str(curve)], ".json")
    from models import tightening_data_dir

    real = tightening_data_dir()
    if real is not None:
        src = sorted(Path(real).glob("*.json"))[0]
        shutil.copy(src, tmp_path / "cs351.json")
        failures += _fuzz(tmp_path, capsys, "cs351", (tmp_path / "cs351.json").read_bytes(),
                          lambda p: ["quality", "classify", str(tpl), str(p)], ".json")
    assert not failures, "\n".join(failures)
