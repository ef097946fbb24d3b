"""The `faults` scenario, run once: every fault the README "Faults" table lists is injected and
gives its documented outcome in the log, and the run goes on past each one.

The expectations below are the README table, kind by kind; the hole each fault sits on is read
from the scenario, so moving a fault to another hole keeps the test meaningful.
"""
import pytest

from cell.scenario import load_scenario
from cell.simulate import read_log, run_simulation

# README "Faults": fault -> verdict label of the tightening (None: never tightened)
TIGHTENING_FAULTS = {"missing_screw": "free_spin", "cross_thread": "cross_thread", "already_filled": "rehit",
                     "worn_thread": "stripped"}
NOT_FOUND_FAULTS = ("occluded_hole", "missing_hole")
README_TABLE = set(TIGHTENING_FAULTS) | set(NOT_FOUND_FAULTS) | {"dropped_frame", "laser_dropout"}


@pytest.fixture(scope="module")
def faults_run(tmp_path_factory):
    """The slow part (~1 min alone on 2 cores, ~3.5 min on a loaded machine): one run for every check."""
    out = tmp_path_factory.mktemp("faults_run")
    scenario = load_scenario("faults")
    report = run_simulation("faults", out, playback=False, plots=False, progress=False)
    recs = [r for r in read_log(out / "log.jsonl") if r.get("type", "hole") == "hole"]
    return scenario, report, {r["hole_id"]: r for r in recs}, recs


def _hole_of(scenario, kind):
    ids = [f.hole_id for f in scenario.faults if f.kind == kind]
    assert len(ids) == 1, f"the faults scenario should inject {kind} on exactly one hole, has {ids}"
    return ids[0]


def test_the_scenario_injects_every_fault_the_readme_lists(faults_run):
    scenario, _, by_id, recs = faults_run
    assert {f.kind for f in scenario.faults} == README_TABLE
    assert sorted(by_id) == sorted(scenario.holes) and len(recs) == len(scenario.holes)   # each hole once


@pytest.mark.parametrize("kind", sorted(TIGHTENING_FAULTS))
def test_tightening_fault_is_judged_reversed_and_marked_failed(faults_run, kind):
    scenario, _, by_id, _ = faults_run
    hid = _hole_of(scenario, kind)
    r = by_id[hid]
    assert r["verdict"]["label"] == TIGHTENING_FAULTS[kind], r["verdict"]
    assert r["result"] == "failed"
    assert r["reason"] == f"tightening judged {TIGHTENING_FAULTS[kind]}: reversed out", r["reason"]
    assert r["screwed_hole_id"] == hid and not r["wrong_hole"]     # the bit was over the right hole
    assert r["curve_file"]


@pytest.mark.parametrize("kind", NOT_FOUND_FAULTS)
def test_hole_not_found_is_never_replaced_by_a_neighbour(faults_run, kind):
    scenario, report, by_id, recs = faults_run
    hid = _hole_of(scenario, kind)
    r = by_id[hid]
    assert r["result"] == "failed" and r["reason"].startswith("hole not found"), r["reason"]
    assert r["screwed_hole_id"] is None and not (r.get("verdict") or {}).get("label")   # never tightened
    # no screw went anywhere but its own hole, and no hole got two screws
    screwed = [x["screwed_hole_id"] for x in recs if x["screwed_hole_id"] is not None]
    assert all(x["screwed_hole_id"] in (None, x["hole_id"]) for x in recs)
    assert len(screwed) == len(set(screwed)) and hid not in screwed
    assert report["summary"]["wrong_hole"] == 0


def test_dropped_frame_is_retaken_with_a_note(faults_run):
    _, _, _, recs = faults_run
    notes = [n for r in recs for n in r["notes"] if "frame dropped" in n]
    assert len(notes) == 1 and "retaken" in notes[0], notes


def test_laser_dropout_is_counted_in_the_framing_record(faults_run):
    scenario, report, _, _ = faults_run
    injected = sum(f.kind == "laser_dropout" for f in scenario.faults)
    assert report["framing"]["laser_dropouts_recovered"] >= injected >= 1
    assert report["calibration"]["frame_error"]["origin_mm"] < 3.0     # the frame is still good


def test_holes_without_a_fault_are_screwed_ok(faults_run):
    scenario, report, by_id, _ = faults_run
    faulty = {f.hole_id for f in scenario.faults if f.hole_id}
    clean = [h for h in scenario.holes if h not in faulty]
    assert clean, "the scenario should keep fault-free holes as a control"
    for hid in clean:
        r = by_id[hid]
        assert r["result"] == "ok" and r["screwed_hole_id"] == hid and r["final_error_mm"] <= 0.05, r
    assert report["summary"]["ok"] == len(clean) and report["summary"]["error"] is None
