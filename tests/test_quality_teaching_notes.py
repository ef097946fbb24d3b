"""Second fuzzing round, the teaching runs and the readers: a trace cut at its peak is unknown
when the taught runs all release; exact copies among the teaching runs count once (too few
distinct ones refused); two screw sizes among the good runs are said; an exact repeated sample
is dropped by both readers (a real CS351 run written as CSV with its time column reads back);
a ToolsTalk 2 trace layout is said to be unread."""
import json

import numpy as np
import pytest

from cell.cli import main
from models.errors import InputError
from quality.readers import read_curve, write_csv_curve
from quality.templates import TemplateSet, fit_templates
from quality.verdict import classify_curve

from test_quality_templates_file import good_run


def _truncated(c):
    """The run cut at its torque maximum (no release after the shut-off)."""
    k = int(np.argmax(c.torque_Nm))
    d = c.copy()
    d.angle_deg, d.torque_Nm, d.step = c.angle_deg[:k + 1], c.torque_Nm[:k + 1], c.step[:k + 1]
    return d


@pytest.fixture(scope="module")
def taught():
    rng = np.random.default_rng(11)
    return fit_templates([good_run(rng) for _ in range(12)])


# ------------------------------------------------------------------ D: the release is taught

def test_fit_records_the_release_of_the_taught_runs(taught):
    # every hand-made run falls to 1 % of its peak (good_run)
    assert taught.release["largest_end_frac"] == pytest.approx(0.01, abs=1e-3)
    assert taught.release["n"] == 12


def test_a_trace_cut_at_its_peak_is_unknown(taught):
    c = good_run(np.random.default_rng(99))
    assert classify_curve(c, taught).label == "ok"          # the intact run
    v = classify_curve(_truncated(c), taught)
    assert v.label == "unknown" and v.failed == "release"
    assert v.reason.startswith("the trace ends at its peak: no shut-off seen (the taught runs all release)")


def test_the_release_record_survives_the_file(tmp_path, taught):
    p = tmp_path / "t.json"
    taught.save(p)
    ts = TemplateSet.load(p)
    assert classify_curve(_truncated(good_run(np.random.default_rng(99))), ts).label == "unknown"


def test_old_files_without_the_record_judge_as_before(tmp_path, taught):
    d = taught.to_json()
    d.pop("release")
    p = tmp_path / "old.json"
    p.write_text(json.dumps(d))
    v = classify_curve(_truncated(good_run(np.random.default_rng(99))), TemplateSet.load(p))
    assert v.failed != "release"


def test_exports_that_end_at_the_shut_off_teach_no_release_test():
    rng = np.random.default_rng(5)
    ts = fit_templates([good_run(rng, release=False) for _ in range(12)])
    assert ts.release["largest_end_frac"] == 1.0
    assert classify_curve(good_run(np.random.default_rng(99), release=False), ts).failed != "release"


# ------------------------------------------------------------------ E: teaching notes

def _csv(path, c):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("angle_deg,torque_Nm,step\n" + "".join(f"{a:.6g},{t:.6g},{s}\n" for a, t, s in
                                                            zip(c.angle_deg, c.torque_Nm, c.step)))


def test_copies_of_one_run_are_refused(tmp_path, capsys):
    c = good_run(np.random.default_rng(2))
    for i in range(10):
        _csv(tmp_path / "g" / f"r{i}.csv", c)
    assert main(["quality", "fit", "--good", str(tmp_path / "g"), "-o", str(tmp_path / "t.json")]) == 2
    err = capsys.readouterr().err
    assert "only 1 distinct curve" in err and not (tmp_path / "t.json").exists()


def test_copies_count_once(tmp_path, capsys):
    rng = np.random.default_rng(3)
    runs = [good_run(rng) for _ in range(8)]
    for i, c in enumerate(runs):
        _csv(tmp_path / "g" / f"r{i}.csv", c)
    for i in range(8):
        _csv(tmp_path / "g" / f"copy{i}.csv", runs[0])
    assert main(["quality", "fit", "--good", str(tmp_path / "g"), "-o", str(tmp_path / "t.json")]) == 0
    err = capsys.readouterr().err
    assert "8 of the 16 teaching runs are exact copies" in err
    ts = TemplateSet.load(tmp_path / "t.json")
    assert ts.acceptance["n"] == 8 and ts.meta["n_train"] == 8


def test_two_screw_sizes_among_the_good_runs_are_said(tmp_path, capsys):
    rng = np.random.default_rng(4)
    for i in range(6):
        _csv(tmp_path / "g" / f"small{i}.csv", good_run(rng, 1.4))
        _csv(tmp_path / "g" / f"large{i}.csv", good_run(rng, 4.2))
    assert main(["quality", "fit", "--good", str(tmp_path / "g"), "-o", str(tmp_path / "t.json")]) == 0
    err = capsys.readouterr().err
    assert "two groups far apart (6 runs at" in err and "one templates file per screw type" in err


def test_one_screw_size_gives_no_cluster_note(tmp_path, capsys):
    rng = np.random.default_rng(4)
    for i in range(12):
        _csv(tmp_path / "g" / f"r{i}.csv", good_run(rng, 1.4))
    assert main(["quality", "fit", "--good", str(tmp_path / "g"), "-o", str(tmp_path / "t.json")]) == 0
    assert "two groups" not in capsys.readouterr().err


# ------------------------------------------------------------------ F: one rule for a repeated sample

def _cs351_with_repeat(path):
    """A CS351 channel file whose final step repeats one sample exactly (as all 1,000 real ones)
    and whose first two samples share time 0 (as 289 of them)."""
    a = [0.0, 0.0, 1.0, 2.0, 3.0]
    t = [0.0, 0.01, 0.05, 0.05, 0.06]
    tm = [0.0, 0.0, 0.001, 0.002, 0.003]
    a2 = [3.0, 4.0, 5.0, 5.0, 5.5, 5.6, 5.7]
    t2 = [0.06, 0.7, 1.4, 1.4, 0.5, 0.1, 0.0]
    tm2 = [0.003, 0.004, 0.005, 0.005, 0.006, 0.007, 0.008]
    doc = {"format": "channel", "result": "OK", "torque unit": "Nm", "tightening steps": [
        {"name": "run", "graph": {"angle values": a, "torque values": t, "time values": tm}},
        {"name": "final", "graph": {"angle values": a2, "torque values": t2, "time values": tm2}}]}
    path.write_text(json.dumps(doc))
    return path


def test_both_readers_drop_an_exact_repeated_sample(tmp_path):
    j = read_curve(_cs351_with_repeat(tmp_path / "run.json"))
    assert j.angle_deg.size == 10          # 12 samples, the shared step boundary and the repeat once
    write_csv_curve(tmp_path / "run.csv", j)
    raw = (tmp_path / "run.csv").read_text().splitlines()
    raw.insert(8, raw[7])                  # the repeat, as a CSV export that keeps it
    (tmp_path / "rep.csv").write_text("\n".join(raw) + "\n")
    for p in ("run.csv", "rep.csv"):
        c = read_curve(tmp_path / p)
        assert np.array_equal(c.angle_deg, j.angle_deg) and np.array_equal(c.torque_Nm, j.torque_Nm)
        assert np.array_equal(c.time_s, j.time_s)


def test_a_repeated_time_with_other_values_is_still_refused(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("angle_deg,torque_Nm,time_s\n0,0,0\n1,0.1,0.001\n2,0.2,0.002\n2.5,0.3,0.002\n3,0.4,0.003\n")
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert "line 5" in str(e.value) and "duplicate time stamp" in str(e.value)


# ------------------------------------------------------------------ G: ToolsTalk 2 layout

def test_a_toolstalk2_trace_layout_is_said_to_be_unread(tmp_path):
    p = tmp_path / "tt2.csv"
    p.write_text("Task\nVirtualStationName,TaskName,Status\nVS1,T1,NOK\nTraceConversion\n"
                 "Angle Conversion Factor,Torque Conversion Factor,Trace Time per Sample\n0.25,0.001,0.0012\n\n"
                 "Trace Points\nAngle Min,Angle Max,Torque Min,Torque Max\n0,0,0,0\n2,2,29,29\n")
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert ": layout:" in str(e.value) and "ToolsTalk 2" in str(e.value) and "not read" in str(e.value)


def test_fit_says_when_the_good_runs_have_no_step_column(tmp_path, capsys):
    # plain angle,torque exports: step-judged failures (a stop in pre-tightening) are invisible
    # to the curve alone (measured on the real CS351 runs, README "Tightening templates")
    from cell.cli import main
    from quality.teaching_notes import STEPLESS_NOTE

    g = tmp_path / "good"
    g.mkdir()
    for i in range(5):
        rows = "\n".join(f"{a},{min(1.45 + 0.01 * i, 0.001 * a):.4f}" for a in range(0, 1600, 10))
        (g / f"ok{i}.csv").write_text("angle_deg,torque_Nm\n" + rows + "\n1600,0.05\n")
    assert main(["quality", "fit", str(g), "--good", "-o", str(tmp_path / "t.json")]) == 0
    assert STEPLESS_NOTE in capsys.readouterr().err
