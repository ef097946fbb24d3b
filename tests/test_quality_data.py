"""Readers, verdict-field independence on real CS351 files, CLI contracts, synthetic accuracy."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cell.cli import main
from models.errors import InputError
from quality import Curve, fit_templates, read_curve, strip_cs351_verdict
from quality.process_model import synthetic_curves, vdi2230_torque_Nm
from quality.readers import cs351_curve
from quality.verdict import classify_curve, evaluate

from models import tightening_data_dir

# measured multi-class accuracy of the default verdict with 8 runs per class is reported in
# docs/quality.md; this floor sits below it so the test fails on a real regression only
MULTICLASS_FLOOR = 0.90
DATA = tightening_data_dir() or Path("/nonexistent")
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="real CS351 data not present (../shared/data/tightening)")


def _files(n_ok, n_nok):
    ok, nok = [], []
    for f in sorted(DATA.glob("*.json")):
        r = json.loads(f.read_text())["result"]
        (ok if r == "OK" else nok).append(f)
    return ok[:n_ok] + nok[:n_nok], ok[n_ok:n_ok + 30] + nok[n_nok:n_nok + 15]


def test_csv_and_atlas_readers(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("angle_deg,torque_Nm\n0,0.1\n10,0.2\n20,1.0\n")
    c = read_curve(p)
    assert len(c) == 3 and c.torque_Nm[2] == 1.0
    q = tmp_path / "t.csv"
    q.write_text("time(ms);torque(Nm);angle(°)\n0;0,1;0\n1;0,2;5\n2;0,9;9\n")
    c = read_curve(q)
    assert c.time_s[2] == pytest.approx(0.002) and c.angle_deg[1] == 5 and c.torque_Nm[2] == pytest.approx(0.9)
    for text, field in (("", "file"), ("angle_deg,torque_lbf\n0,1\n", "header"), ("angle_deg,torque_Nm\n0,nan\n", "torque_Nm"),
                        ("angle_deg,torque_Nm\n0,1\n50,1\n10,1\n", "angle_deg")):
        p.write_text(text)
        with pytest.raises(InputError) as e:
            read_curve(p)
        assert str(p) in str(e.value) and field in str(e.value)
    q.write_text("time(min);torque(Nm);angle(°)\n0;1;0\n")
    with pytest.raises(InputError, match="wrong units"):
        read_curve(q)


@needs_data
def test_removing_verdict_fields_changes_no_verdict():
    train, test = _files(20, 6)
    ts = fit_templates([read_curve(f) for f in train])
    for f in test:
        doc = json.loads(f.read_text())
        full = classify_curve(cs351_curve(doc, str(f)), ts)
        stripped = strip_cs351_verdict(doc)
        assert "result" not in stripped and all("tightening functions" not in s for s in stripped["tightening steps"])
        bare = cs351_curve(stripped, str(f))
        assert bare.label is None
        v = classify_curve(bare, ts)
        assert v.label == full.label and v.distances == full.distances


@needs_data
def test_cli_fit_classify_evaluate_contracts(tmp_path, capsys):
    train, test = _files(20, 6)
    tr = tmp_path / "train"
    tr.mkdir()
    for f in train:
        shutil.copy(f, tr)
    tj = tmp_path / "t.json"
    assert main(["quality", "fit", str(tr), "-o", str(tj), "--degree", "auto"]) == 0
    capsys.readouterr()
    assert main(["quality", "classify", str(tj), *map(str, test[:5]), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["file"] for r in rows] == list(map(str, test[:5]))
    assert all(set(r) >= {"file", "label", "distances"} and set(r["distances"]) == {"ok", "nok"} for r in rows)
    assert main(["quality", "evaluate", str(tj), *map(str, test), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert set(r) >= {"n", "accuracy", "macro_f1", "false_accept_rate", "confusion"}
    assert r["n"] == len(test) and sum(sum(v.values()) for v in r["confusion"].values()) == len(test)
    png = tmp_path / "p.png"
    assert main(["quality", "plot", str(tj), *map(str, test[:5]), "-o", str(png)]) == 0
    assert png.stat().st_size > 1000
    assert main(["quality", "classify", str(tmp_path / "missing.json"), str(test[0])]) == 2
    assert "screwcell: error:" in capsys.readouterr().err


def test_folder_labels_fit_via_cli(tmp_path, capsys):
    rng = np.random.default_rng(21)
    for c in synthetic_curves("M4", 8, rng):
        d = tmp_path / "train" / c.label
        d.mkdir(parents=True, exist_ok=True)
        from quality.readers import write_csv_curve
        write_csv_curve(d / f"{len(list(d.iterdir()))}.csv", Curve(c.angle_deg, c.torque_Nm, step=c.step))
    assert main(["quality", "fit", str(tmp_path / "train"), "-o", str(tmp_path / "t.json")]) == 0
    from quality.templates import TemplateSet
    ts = TemplateSet.load(tmp_path / "t.json")
    assert ts.labels == ["cross_thread", "free_spin", "ok", "rehit", "stripped"]
    test = synthetic_curves("M4", 6, np.random.default_rng(22))
    r = evaluate([c.label for c in test], [classify_curve(Curve(c.angle_deg, c.torque_Nm, step=c.step), ts).label for c in test],
                 labels=ts.labels)
    assert r["false_accept_rate"] == 0.0 and r["accuracy"] >= 29 / 30


def test_synthetic_all_sizes_every_class_no_false_accept():
    """Three sizes, every class, 8 training curves per class, fresh curves of varied rundown
    length, sampling step and noise: the default verdict accepts no fault; the previous
    radius rule keeps its >= 99 % (it trades safety on unseen stations, bench_quality_families)."""
    from quality.verdict import classify_radius
    truth, pred, prev = [], [], []
    for k, size in enumerate(("M2", "M3.5", "M5")):
        ts = fit_templates(synthetic_curves(size, 8, np.random.default_rng([31, k])), screw_type=size)
        for c in synthetic_curves(size, 10, np.random.default_rng([32, k])):
            bare = Curve(c.angle_deg, c.torque_Nm, step=c.step)
            truth.append(c.label)
            pred.append(classify_curve(bare, ts).label)
            prev.append(classify_radius(bare, ts, guard=False).label)
    r = evaluate(truth, pred)
    assert r["n"] == 150 and r["unknown_scored_as"] is None  # five classes: unknown is an error here
    assert r["false_accept_rate"] == 0.0
    assert r["accuracy"] >= MULTICLASS_FLOOR
    p = evaluate(truth, prev)
    assert p["false_accept_rate"] == 0.0 and p["accuracy"] >= 0.99


def test_evaluate_scores_unknown_as_reject_only_in_a_binary_label_space():
    truth = ["ok", "ok", "nok", "nok"]
    r = evaluate(truth, ["ok", "unknown", "unknown", "nok"], labels=["ok", "nok"])
    # hand count: unknown on a nok run is a correct rejection, on an ok run a false reject
    assert r["accuracy"] == 0.75 and r["accuracy_strict"] == 0.5 and r["false_reject_rate"] == 0.5
    assert r["false_accept_rate"] == 0.0 and r["confusion"]["nok"]["unknown"] == 1
    m = evaluate(["ok", "rehit", "stripped"], ["ok", "unknown", "stripped"])
    assert m["accuracy"] == pytest.approx(2 / 3) and m["unknown_scored_as"] is None


def test_synthetic_templates_cache(tmp_path, monkeypatch):
    from quality.templates import default_synthetic_templates
    monkeypatch.setenv("SCREWCELL_CACHE_DIR", str(tmp_path / "cache"))
    a = default_synthetic_templates(("M2",), seed=3, per_class=3)
    files = list((tmp_path / "cache").glob("synthetic-M2-*.json"))
    assert len(files) == 1 and not list((tmp_path / "cache").glob("*.tmp*"))
    b = default_synthetic_templates(("M2",), seed=3, per_class=3)
    assert b["M2"].to_json() == a["M2"].to_json()
    # another seed is another key
    default_synthetic_templates(("M2",), seed=4, per_class=3)
    assert len(list((tmp_path / "cache").glob("synthetic-M2-*.json"))) == 2
    # an unwritable cache location (a plain file) falls back to computing
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    monkeypatch.setenv("SCREWCELL_CACHE_DIR", str(blocker / "sub"))
    c = default_synthetic_templates(("M2",), seed=3, per_class=3)
    assert c["M2"].to_json() == a["M2"].to_json()


def test_vdi2230_torque_hand_calculation():
    # M3: P 0.5, d2 = 3 - 0.649519*0.5, Dkm = (5.5+3)/2; mu 0.12
    k = 0.16 * 0.5 + 0.58 * (3 - 0.649519 * 0.5) * 0.12 + 0.12 * 4.25 / 2
    assert vdi2230_torque_Nm(1000.0, "M3") == pytest.approx(k)
