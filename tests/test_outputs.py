"""models.outputs: what a user's output may replace (an input never; an existing file only
with --force, and then moved aside, not overwritten)."""
import os

import pytest

from models.errors import InputError
from models.outputs import guard_output, write_text


def test_never_over_an_input(tmp_path):
    src = tmp_path / "drawing.dxf"
    src.write_text("drawing")
    for force in (False, True):
        with pytest.raises(InputError, match="is an input"):
            write_text(src, "yaml", inputs=[src], force=force)
    assert src.read_text() == "drawing"
    # the same file reached by another spelling of its path
    with pytest.raises(InputError, match="is an input"):
        write_text(tmp_path / "." / "drawing.dxf", "yaml", inputs=[str(src)], force=True)
    assert src.read_text() == "drawing"


def test_existing_output_needs_force_and_is_moved_aside(tmp_path):
    out = tmp_path / "templates.json"
    out.write_text("first")
    with pytest.raises(InputError, match="exists"):
        write_text(out, "second", inputs=[])
    assert out.read_text() == "first"
    write_text(out, "second", inputs=[], force=True)
    write_text(out, "third", inputs=[], force=True)
    assert out.read_text() == "third"
    assert (tmp_path / "templates.json.1").read_text() == "first"
    assert (tmp_path / "templates.json.2").read_text() == "second"


def test_new_output_and_legacy_callers(tmp_path):
    out = tmp_path / "new.csv"
    write_text(out, "a", inputs=[tmp_path / "in.csv"])
    assert out.read_text() == "a"
    # callers that pass no inputs keep the old behaviour (atomic replace)
    write_text(out, "b")
    assert out.read_text() == "b" and not os.path.exists(f"{out}.1")


def test_directory_refused(tmp_path):
    with pytest.raises(InputError, match="directory"):
        guard_output(tmp_path, inputs=[])


def test_plan_outputs_are_guarded_before_planning(tmp_path, capsys):
    from pathlib import Path

    from cell.cli import main

    panel = tmp_path / "plate.yaml"
    panel.write_text(Path(__file__).resolve().parents[1].joinpath("models/panels/paper_plate.yaml").read_text())
    before = panel.read_text()
    assert main(["plan", str(panel), "--order-only", "-o", str(panel), "--force"]) == 2     # never over the input
    assert "is an input" in capsys.readouterr().err and panel.read_text() == before
    out = tmp_path / "plan.json"
    out.write_text("an earlier plan")
    assert main(["plan", str(panel), "--order-only", "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_text() == "an earlier plan"
    assert main(["plan", str(panel), "--order-only", "-o", str(tmp_path / "no" / "such" / "plan.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["plan", str(panel), "--order-only", "-o", str(out), "--force"]) == 0
    assert (tmp_path / "plan.json.1").read_text() == "an earlier plan" and out.read_text().startswith("{")


def test_a_pipe_or_device_is_written_through_not_replaced(tmp_path):
    import stat
    import threading

    fifo = tmp_path / "plan.json"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo).read()))
    reader.start()
    write_text(fifo, "through the pipe", inputs=[], force=False)
    reader.join(10)
    assert got == ["through the pipe"] and stat.S_ISFIFO(os.stat(fifo).st_mode)   # still a pipe
    write_text("/dev/null", "x", inputs=[])
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    with pytest.raises(InputError, match="empty file name"):
        write_text("", "x", inputs=[])


def test_plan_flags_that_would_write_nothing(tmp_path, capsys):
    from pathlib import Path

    from cell.cli import main

    panel = str(Path(__file__).resolve().parents[1] / "models/panels/paper_plate.yaml")
    assert main(["plan", panel, "--order-only", "-o", ""]) == 2                       # was ignored, rc 0
    assert "empty file name" in capsys.readouterr().err
    assert main(["plan", panel, "--order-only", "--csv", str(tmp_path / "t.csv")]) == 2   # wrote no CSV, rc 0
    assert "drop --order-only" in capsys.readouterr().err


def test_plan_marks_the_holes_the_scenario_screws(capsys):
    import json

    from cell.cli import main

    assert main(["plan", "--scenario", "fast", "--max-holes", "2", "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    screwed = [r["hole_id"] for r in plan["holes"] if r["screw"]]
    assert plan["holes_screwed"] == 2 == plan["predicted_run"]["holes"]
    assert screwed == plan["sequence"][:2]          # the first two in plan order, as simulate takes them
    assert len(plan["holes"]) == 30                 # the table still lists every hole


def test_an_unreachable_presenter_feeder_is_named(tmp_path, capsys):
    # was "the arm cannot reach the stop over (20.00, -900.00) mm ... move the plate closer"
    from pathlib import Path

    from cell.cli import main

    f = tmp_path / "farfeed.yaml"
    f.write_text("feeder:\n  kind: presenter\n  positions_mm: {M2: [20, -900], M2.5: [60, -40], M3: [100, -40], "
                 "M3.5: [140, -40], M4: [180, -40], M5: [220, -40]}\n")
    panel = str(Path(__file__).resolve().parents[1] / "models/panels/paper_plate.yaml")
    assert main(["plan", panel, "--scenario", str(f)]) == 2
    assert f"{f}: feeder.positions_mm.M2: the presenter feeder at (20.00, -900.00) mm" in capsys.readouterr().err
