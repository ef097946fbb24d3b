"""The fuzzing pass's findings on the quality verbs: a folder never overwrites a file's own label,
folders and files are never skipped without a word, a rate over no failures is n/a, outputs never
replace inputs, plot draws the window judged at --alpha, a closed stdout ends quietly
(reader findings: test_quality_reader_columns.py)."""
import json

import numpy as np
import pytest

from cell.cli import main
from models.errors import InputError
from quality.labels import load_curves, name_kind
from quality.readers import read_curve

# a small good-looking run: rundown then a final rise to 1.4 Nm (hand-made, not a fixture)
from tightening_files import ANG, TQ, _cs351, _csv  # noqa: E402,F401 (shared with the other quality tests)


# ------------------------------------------------------------------ 1. folders and labels

def test_date_folder_never_overwrites_a_files_own_nok(tmp_path):
    for i in range(3):
        _cs351(tmp_path / "good_runs" / "2024-05-01" / f"ok{i}.json", "OK")
        _cs351(tmp_path / "good_runs" / "2024-05-01" / f"nok{i}.json", "NOK")
    notes = []
    cs = load_curves([tmp_path / "good_runs"], good=True, notes=notes)
    labels = {c.source.rsplit("/", 1)[1]: c.label for c in cs}
    assert labels["nok0.json"] == "nok" and labels["ok0.json"] == "ok"
    assert any("2024-05-01" in n for n in notes)          # the folder that is no class is named


def test_fit_good_skips_nok_files_in_a_date_folder(tmp_path, capsys):
    for i in range(6):
        _cs351(tmp_path / "g" / "2024-05-01" / f"ok{i}.json", "OK", 1.4 + 0.01 * i)
        _cs351(tmp_path / "g" / "2024-05-01" / f"nok{i}.json", "NOK", 0.9)
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(tmp_path / "t.json")]) == 0
    err = capsys.readouterr().err
    assert "skips 6 run(s)" in err
    from quality.templates import TemplateSet
    assert TemplateSet.load(tmp_path / "t.json").meta["labels"] == {"ok": 6}


@pytest.mark.parametrize("folder", ["cross-thread", "Cross_Thread", "NIO", "NOK", "failures", "fail", "bad",
                                    "reject", "line1/nok"])
def test_failure_spelled_folders_are_failures_under_good(tmp_path, folder):
    _csv(tmp_path / "in" / "ok" / "a.csv")
    _csv(tmp_path / "in" / folder / "b.csv")
    cs = {c.source.rsplit("/", 1)[1]: c.label for c in load_curves([tmp_path / "in"], good=True, notes=[])}
    assert name_kind(cs["b.csv"])[0] == "failure" and cs["a.csv"] == "ok"


def test_nested_line_folder_labelled_by_its_class_folder(tmp_path):
    _cs351(tmp_path / "in" / "line1" / "nok" / "a.json", "NOK")
    _cs351(tmp_path / "in" / "line1" / "ok" / "b.json", "OK")
    cs = {c.source.rsplit("/", 1)[1]: c.label for c in load_curves([tmp_path / "in"], need_label=True, notes=[])}
    assert cs == {"a.json": "nok", "b.json": "ok"}


def test_labelled_fit_refuses_a_date_folder_as_a_class(tmp_path):
    _csv(tmp_path / "in" / "2024-05-02" / "a.csv")
    with pytest.raises(InputError) as e:
        load_curves([tmp_path / "in"], need_label=True, notes=[])
    assert "2024-05-02" in str(e.value) and "not a class name" in str(e.value)


def test_evaluate_keeps_the_files_own_label_under_a_date_folder(tmp_path):
    _cs351(tmp_path / "in" / "2024-05-02" / "a.json", "NOK")
    (c,) = load_curves([tmp_path / "in"], need_label=True, notes=[])
    assert c.label == "nok"


def test_folder_contradicting_the_files_own_result_is_refused(tmp_path):
    _cs351(tmp_path / "in" / "ok" / "a.json", "NOK")
    with pytest.raises(InputError) as e:
        load_curves([tmp_path / "in"], need_label=True, notes=[])
    assert "'ok'" in str(e.value) and "NOK".lower() in str(e.value).lower()
    (c,) = load_curves([tmp_path / "in"], good=True, notes=[])      # --good: a failure, never taught good
    assert c.label == "nok"


def test_own_class_folder_still_taught_with_a_note(tmp_path):
    _csv(tmp_path / "in" / "washer_missing" / "a.csv")
    notes = []
    (c,) = load_curves([tmp_path / "in"], need_label=True, notes=notes)
    assert c.label == "washer_missing" and any("washer_missing" in n for n in notes)


@pytest.mark.parametrize("value,label", [("NIO", "nok"), (False, "nok"), ("IO", "ok"), (True, "ok"),
                                         ("nok", "nok"), ("maybe", None)])
def test_cs351_result_spellings(tmp_path, value, label):
    c = read_curve(_cs351(tmp_path / "r.json", value))
    assert c.label == label


def test_fit_good_skips_an_unknown_result(tmp_path, capsys):
    for i in range(5):
        _cs351(tmp_path / "g" / f"ok{i}.json", "OK", 1.4 + 0.01 * i)
    _cs351(tmp_path / "g" / "odd.json", "maybe", 0.9)
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(tmp_path / "t.json")]) == 0
    assert "skips 1 run(s)" in capsys.readouterr().err
    from quality.templates import TemplateSet
    assert TemplateSet.load(tmp_path / "t.json").meta["labels"] == {"ok": 5}


# ------------------------------------------------------------------ 4, 5. folders and files never skipped silently

def test_symlinked_subfolder_is_read_and_a_loop_ends(tmp_path):
    real = tmp_path / "elsewhere" / "runs"
    _csv(real / "n.csv")
    _csv(tmp_path / "in" / "ok" / "a.csv")
    (tmp_path / "in" / "nok").symlink_to(real, target_is_directory=True)
    (tmp_path / "in" / "ok" / "loop").symlink_to(tmp_path / "in", target_is_directory=True)
    notes = []
    cs = load_curves([tmp_path / "in"], need_label=True, notes=notes)
    labels = sorted(c.label for c in cs)
    assert "nok" in labels and "ok" in labels


def test_skipped_files_are_named_and_tsv_is_read(tmp_path):
    d = tmp_path / "in"
    _csv(d / "a.csv")
    (d / "b.tsv").write_text("angle_deg\ttorque_Nm\n" + "".join(f"{a:g}\t{t:g}\n" for a, t in zip(ANG, TQ)))
    for name in ("c.dat", "e.csv.gz", "f"):
        (d / name).write_text("x")
    notes = []
    cs = load_curves([d], notes=notes)
    assert sorted(c.source.rsplit("/", 1)[1] for c in cs) == ["a.csv", "b.tsv"]
    assert len(notes) == 1 and all(n in notes[0] for n in ("c.dat", "e.csv.gz", "/f"))


def test_false_accept_rate_over_no_failures_is_na(tmp_path, capsys):
    for i in range(5):
        _cs351(tmp_path / "g" / f"ok{i}.json", "OK", 1.4 + 0.01 * i)
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(tmp_path / "t.json")]) == 0
    capsys.readouterr()
    assert main(["quality", "evaluate", str(tmp_path / "t.json"), str(tmp_path / "g"), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["false_accept_rate"] is None and r["n_not_ok"] == 0
    assert main(["quality", "evaluate", str(tmp_path / "t.json"), str(tmp_path / "g")]) == 0
    assert "false_accept_rate=n/a" in capsys.readouterr().out


# ------------------------------------------------------------------ 7, 8. outputs, plot window, closed pipe

def test_outputs_never_replace_inputs_and_existing_needs_force(tmp_path, capsys):
    for i in range(5):
        _cs351(tmp_path / "g" / f"ok{i}.json", "OK", 1.4 + 0.01 * i)
    run = _csv(tmp_path / "run.csv")
    before = run.read_bytes()
    t = tmp_path / "t.json"
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(t)]) == 0
    first = t.read_bytes()
    assert main(["quality", "plot", str(t), str(run), "-o", str(run)]) == 2
    assert main(["quality", "plot", str(t), str(run), "-o", str(run), "--force"]) == 2
    assert run.read_bytes() == before
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(tmp_path / "g" / "ok0.json"), "--force"]) == 2
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(t)]) == 2
    assert "--force" in capsys.readouterr().err
    assert t.read_bytes() == first
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(t), "--force"]) == 0
    assert (tmp_path / "t.json.1").read_bytes() == first


def test_plot_draws_the_window_the_verdicts_were_judged_at(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from quality.plots import plot_curves
    from quality.templates import TemplateSet
    from quality.verdict import classify_curve

    for i in range(8):
        _cs351(tmp_path / "g" / f"ok{i}.json", "OK", 1.4 + 0.02 * i)
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(tmp_path / "t.json")]) == 0
    ts = TemplateSet.load(tmp_path / "t.json")
    c = read_curve(tmp_path / "g" / "ok0.json")
    boxes = {}
    for a in (None, 0.9):
        v = classify_curve(c, ts, alpha=a)
        fig, ax = plt.subplots()
        plot_curves(ax, [c], [v], ts, alpha=a)
        (r,) = [p for p in ax.patches if isinstance(p, Rectangle)]
        boxes[a] = (r.get_y(), r.get_y() + r.get_height())
        assert np.allclose(boxes[a], v.extra["taught_peak_window_Nm"])
        plt.close(fig)
    assert boxes[None] != boxes[0.9]


def test_closed_stdout_ends_quietly(tmp_path):
    import subprocess
    import sys
    for i in range(5):
        _cs351(tmp_path / "g" / f"ok{i}.json", "OK", 1.4 + 0.01 * i)
    code = ("import sys, os; from cell.cli import main; r, w = os.pipe(); os.close(r); os.dup2(w, 1); "
            f"sys.exit(main(['quality', 'fit', {str(tmp_path / 'g')!r}, '--good', '-o', {str(tmp_path / 't.json')!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert "Traceback" not in p.stderr and p.returncode == 141      # 128 + SIGPIPE, as Unix tools end
