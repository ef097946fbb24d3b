"""One-class teaching with conformal acceptance: every fault class rejected from good runs alone,
signs and phase detection, p-value calibration on fresh good curves, CLI defaults."""
import json
import math

import numpy as np
import pytest

from cell.cli import build_parser, main
from quality import Curve, fit_templates
from quality.alt_process import simulate_forming
from quality.process_model import FAULT_TO_CLASS, ScrewCase, random_params, simulate_tightening
from quality.readers import write_csv_curve
from quality.verdict import classify_curve

FAULT_OF = {v: k for k, v in FAULT_TO_CLASS.items()}


def _vdi(cls, n, seed, size="M3"):
    rng = np.random.default_rng(seed)
    return [simulate_tightening(ScrewCase(size, FAULT_OF[cls], f"{cls}{i}"), 0.0, rng, random_params(rng),
                                period_s=float(rng.uniform(0.001, 0.003))) for i in range(n)]


def _plain(c):
    """The curve as a two-column export: no step column, no label."""
    return Curve(c.angle_deg, c.torque_Nm, source=c.source)


@pytest.fixture(scope="module")
def good_vdi():
    return fit_templates([Curve(c.angle_deg, c.torque_Nm, label="ok") for c in _vdi("ok", 40, 1)])


@pytest.fixture(scope="module")
def good_forming():
    rng = np.random.default_rng(2)
    return fit_templates([simulate_forming("ok", "M4", rng) for _ in range(40)])


@pytest.mark.parametrize("cls", ["cross_thread", "free_spin", "rehit", "stripped"])
def test_good_runs_alone_reject_every_fault_class(good_vdi, good_forming, cls):
    for c in _vdi(cls, 6, 10):
        v = classify_curve(_plain(c), good_vdi)
        assert v.label != "ok", v.reason
        assert v.p_value is not None and 0 < v.p_value <= 1 and v.reason
    rng = np.random.default_rng(11)
    for _ in range(6):
        v = classify_curve(simulate_forming(cls, "M4", rng), good_forming)
        assert v.label != "ok", v.reason
        assert "negative" in v.direction  # the forming station signs its curves


def test_fresh_good_runs_are_accepted_and_explained(good_vdi):
    vs = [classify_curve(_plain(c), good_vdi) for c in _vdi("ok", 30, 12)]
    assert sum(v.label == "ok" for v in vs) >= 27  # bound 3 components x 1/41 = 7 % expected at most
    v = vs[0]
    assert v.nearest == "ok" and v.direction.startswith("as recorded")
    assert set(v.to_json()) >= {"label", "nearest", "nearest_distance", "p_value", "radius", "direction", "reason"}


@pytest.mark.parametrize("sa,st", [(-1, 1), (1, -1), (-1, -1)])
def test_sign_conventions_give_the_same_verdict(good_vdi, sa, st):
    for c in _vdi("ok", 3, 13) + _vdi("stripped", 2, 14):
        ref = classify_curve(_plain(c), good_vdi)
        v = classify_curve(Curve(sa * c.angle_deg, st * c.torque_Nm), good_vdi)
        assert v.label == ref.label and v.p_value == pytest.approx(ref.p_value)
        assert v.nearest_distance == pytest.approx(ref.nearest_distance)
        assert "own direction" in v.direction


def test_any_sampling_rate_and_early_stop(good_vdi):
    """Every third sample (a slower export; the controller still records the shut-off sample that
    stopped it) changes no verdict; a run cut off before its final rise (the controller stopped
    early) is never ok."""
    for c in _vdi("ok", 4, 15) + _vdi("stripped", 2, 16):
        ref = classify_curve(_plain(c), good_vdi)
        idx = np.unique(np.r_[np.arange(0, len(c), 3), len(c) - 1])
        slow = classify_curve(Curve(c.angle_deg[idx], c.torque_Nm[idx]), good_vdi)
        assert slow.label == ref.label
    for c in _vdi("ok", 4, 17):
        k = int(np.argmax(c.step == 1))
        cut = classify_curve(Curve(c.angle_deg[: k // 2], c.torque_Nm[: k // 2]), good_vdi)
        assert cut.label != "ok", cut.reason


def test_unlike_every_template_is_never_ok(good_vdi):
    a = np.linspace(0, 2000, 400)
    for t in (np.full(400, 0.5), np.sin(a / 50.0) + 1.0, np.linspace(0, 3.0, 400)):
        assert classify_curve(Curve(a, t), good_vdi).label != "ok"


def test_p_values_are_calibrated_on_fresh_good_curves():
    """Property: with exact conformal radii (alpha attainable), the share of fresh good curves
    with p <= alpha is alpha within a binomial tolerance (calibration-set and test draws).
    Shape alone (guard off) is one test, so p is the plain conformal p-value."""
    alpha, n, R, m = 0.2, 40, 4, 60
    hits = 0
    for r in range(R):
        ts = fit_templates([Curve(c.angle_deg, c.torque_Nm, label="ok") for c in _vdi("ok", n, [40, r])])
        ps = [classify_curve(_plain(c), ts, guard=False, alpha=alpha).p_value for c in _vdi("ok", m, [41, r])]
        hits += sum(p <= alpha for p in ps)
    frac = hits / (R * m)
    sd = math.sqrt(alpha * (1 - alpha) * (1 / (R * m) + 1 / (R * (n + 2))))
    assert abs(frac - alpha) <= 3 * sd, (frac, sd)


def test_cli_defaults_one_class_csv_and_flags(tmp_path, capsys):
    good = tmp_path / "good"
    good.mkdir()
    for i, c in enumerate(_vdi("ok", 14, 20)):
        write_csv_curve(good / f"g{i:02d}.csv", _plain(c))
    bad = tmp_path / "bad"
    bad.mkdir()
    for cls in ("cross_thread", "free_spin", "rehit", "stripped"):
        write_csv_curve(bad / f"{cls}.csv", _plain(_vdi(cls, 1, 21)[0]))
    tj = tmp_path / "t.json"
    for flag in ("-o", "--out", "--output"):
        assert main(["quality", "fit", str(good), "--good", flag, str(tj), "--force"]) == 0
    capsys.readouterr()
    assert main(["quality", "classify", str(tj), str(bad), "--json"]) == 0  # no flag needed to be safe
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 4 and all(r["label"] != "ok" for r in rows)
    assert all(r["p_value"] is not None and r["reason"] and r["direction"] for r in rows)
    for extra in (["--guard"], ["--no-guard"], ["--alpha", "0.05"]):
        assert main(["quality", "classify", str(tj), str(bad), "--json", *extra]) == 0
        assert all(r["label"] != "ok" for r in json.loads(capsys.readouterr().out))
    png = tmp_path / "p.png"
    assert main(["quality", "plot", str(tj), str(bad), str(good / "g00.csv"), "--out", str(png)]) == 0
    assert png.stat().st_size > 5000
    with pytest.raises(SystemExit) as e:
        main(["quality", "classify", str(tj), str(bad), "--alpha", "2"])
    assert e.value.code == 2
    capsys.readouterr()
    assert main(["quality", "fit", str(good), "-o", str(tj), "--force"]) == 2  # plain CSV carries no label
    assert "no label" in capsys.readouterr().err


def test_every_quality_flag_has_a_sentence_of_help():
    parser = build_parser()
    q = next(a for a in parser._subparsers._group_actions[0].choices.items() if a[0] == "quality")[1]
    verbs = q._subparsers._group_actions[0]
    helps = {c.dest: c.help for c in verbs._choices_actions}
    assert set(helps) == {"fit", "classify", "evaluate", "plot"}
    for name, sp in verbs.choices.items():
        assert helps[name][0].isupper() and helps[name].endswith(".")
        for act in sp._actions:
            if act.dest == "help":
                continue
            assert act.help and act.help[0].isupper() and act.help.endswith("."), (name, act.dest, act.help)


def test_old_templates_file_falls_back_to_the_guarded_previous_rule(good_vdi, tmp_path):
    from quality.templates import TemplateSet
    d = good_vdi.to_json()
    d.pop("acceptance")
    old = TemplateSet.from_json(d)
    c = _vdi("stripped", 1, 30)[0]
    v = classify_curve(_plain(c), old)
    assert v.label != "ok" and v.p_value is None and "previous method" in v.reason


def test_fit_refuses_a_bad_alpha():
    from models.errors import InputError
    with pytest.raises(InputError, match="alpha"):
        fit_templates([Curve([0, 1, 2], [0, 1, 2], label="ok")], alpha=0.0)


def test_fit_calibrate_on_separate_good_runs(tmp_path, capsys):
    """Split conformal from the CLI: shapes from 8 good runs, accept region from 120 others; then
    alpha 0.1 is attainable with four Bonferroni tests, each window edge on the runs of its side
    (needs 39 a side; no small-n note) and every fault class is still rejected."""
    good, cal = tmp_path / "good", tmp_path / "cal"
    good.mkdir()
    cal.mkdir()
    for i, c in enumerate(_vdi("ok", 8, 50)):
        write_csv_curve(good / f"g{i}.csv", _plain(c))
    for i, c in enumerate(_vdi("ok", 120, 51)):
        write_csv_curve(cal / f"c{i:03d}.csv", _plain(c))
    tj = tmp_path / "t.json"
    assert main(["quality", "fit", str(good), "--good", "--calibrate", str(cal), "--alpha", "0.1", "-o", str(tj)]) == 0
    out = capsys.readouterr().out
    assert "split conformal on 120" in out and "too few" not in out
    rows = []
    for cls in ("cross_thread", "free_spin", "rehit", "stripped"):
        write_csv_curve(tmp_path / f"{cls}.csv", _plain(_vdi(cls, 1, 52)[0]))
        assert main(["quality", "classify", str(tj), str(tmp_path / f"{cls}.csv"), "--json"]) == 0
        rows += json.loads(capsys.readouterr().out)
    assert all(r["label"] != "ok" for r in rows)
    (cal / "bad.json").write_text("{}")
    assert main(["quality", "fit", str(good), "--good", "--calibrate", str(cal), "-o", str(tj), "--force"]) == 2
    assert "bad.json" in capsys.readouterr().err


def test_taught_failure_bounds_the_gap_beyond_the_good_runs():
    """Hand calculation: good runs' angle scores reach 1.0 on the low side, a taught failure sits
    at 1.2 (inside the radius 1.5): the low edge moves to 1.1, halfway; the high side and a
    failure among the good runs bound nothing."""
    from quality.conformal import failure_bound
    acc = {"component_scores": [[0.2, 0.5, 0.9], [0.3, 1.0, 0.6]], "component_sides": [[1, 1, 1], [1, -1, -1]],
           "failure_scores": [[0.4, 1.2], [0.1, 0.5]], "failure_sides": [[1, -1], [1, -1]]}
    radii = [1.0, 1.5]
    assert failure_bound([0.3, 1.15], [1, -1], acc, radii)[:2] == (1, pytest.approx(1.1))
    assert failure_bound([0.3, 1.05], [1, -1], acc, radii) is None
    assert failure_bound([0.3, 1.15], [1, 1], acc, radii) is None        # other side: no failure there
    acc["failure_bounds"] = False
    assert failure_bound([0.3, 1.15], [1, -1], acc, radii) is None
    acc["failure_bounds"] = True
    acc["failure_scores"] = [[0.1, 0.5]]                                 # among the good runs
    acc["failure_sides"] = [[1, -1]]
    assert failure_bound([0.3, 1.4], [1, -1], acc, radii) is None


def test_joint_score_hand_calculation():
    """Hand calculation on five runs, two components: run 0 (1, 5) is beyond the other runs'
    second component (1..4, largest 4): exponential tail scale = mean(2, 3, 4) - 1 = 2, so
    p = exp(-(5 - 4) / 2) / 5 and T = -log p; its first component ranks last (p = 1)."""
    from quality.conformal import component_p, decide, joint_scores
    assert component_p(5.0, [1.0, 2.0, 3.0, 4.0]) == pytest.approx(math.exp(-0.5) / 5)
    assert component_p(2.5, [1.0, 2.0, 3.0, 4.0]) == pytest.approx(3 / 5)
    T = joint_scores([[1, 2, 3, 4, 5.0], [5, 4, 3, 2, 1.0]])
    assert T[0] == pytest.approx(0.5 + math.log(5)) and T[4] == pytest.approx(T[0])
    assert T[2] == pytest.approx(-math.log(3 / 5))                  # (1 + 2 others >= 3) / 5
    acc = {"component_scores": [[1, 2, 3, 4, 5.0], [5, 4, 3, 2, 1.0]], "combine": "joint", "margin": 1.0}
    ok, p, radii, worst, exact = decide([3.5, 1.0], acc, 0.01)
    # p_1 = (1 + 2) / 6, p_2 = 1: T = log 2; T_i >= log 2 for runs 0, 1, 3, 4 (T_1 = -log(2/5))
    assert ok and not exact and p == pytest.approx(5 / 6)
    assert T[1] == pytest.approx(-math.log(2 / 5))
    # one radius on T, turned back per component; with five runs the tail step on T runs past
    # -log(alpha), so the cap holds: the edge is where p_1 = alpha
    g = 2.5                                                         # tail of 1..5: mean(1, 2, 3, 4)
    assert radii[0] == pytest.approx(5 + g * math.log(1 / (6 * 0.01)))
    assert decide([3.5, 1.0], dict(acc, margin=0.0), 0.01)[2][0] == pytest.approx(5.0)  # weight 0: largest
    assert not decide([radii[0] * 1.01, 1.0], acc, 0.01)[0] and decide([radii[0] * 0.99, 1.0], acc, 0.01)[0]
    # tail weight 0.5 on the first component: half the way beyond its largest score (5)
    assert decide([3.5, 1.0], dict(acc, margin=[0.5, 1.0]), 0.01)[2][0] == pytest.approx(5 + 0.5 * (radii[0] - 5))


def test_joint_p_values_uniform_on_fresh_good_scores():
    """Property: fresh draws from the calibration runs' distribution (three independent
    components) get joint p-values that are uniform: P(p <= a) = a within 3 sd; with 40 runs the
    joint test rejects about 1/(n + 1) of them, Bonferroni at its largest deviations up to three
    times that."""
    from quality.conformal import decide
    rng = np.random.default_rng(3)
    n, m = 200, 1500
    acc = {"component_scores": [list(rng.exponential(size=n)) for _ in range(3)], "combine": "joint",
           "margin": 1.0}
    ps = np.array([decide(list(rng.exponential(size=3)), acc, 0.1)[1] for _ in range(m)])
    for a in (0.1, 0.3, 0.6):
        sd = math.sqrt(a * (1 - a) * (1 / m + 1 / (n + 2)))
        assert abs(np.mean(ps <= a) - a) <= 3 * sd, (a, np.mean(ps <= a))
    acc = {"component_scores": [list(rng.exponential(size=40)) for _ in range(3)], "combine": "joint",
           "margin": 1.0}
    fresh = [list(rng.exponential(size=3)) for _ in range(m)]
    fr_joint = np.mean([not decide(f, acc, 0.01)[0] for f in fresh])
    fr_bonf = np.mean([not decide(f, dict(acc, combine="bonferroni", margin=0.0), 0.01)[0] for f in fresh])
    assert fr_joint < 0.06 and fr_bonf > fr_joint


def test_combine_key_joint_round_trips_and_unknown_is_refused(good_vdi, tmp_path):
    """A templates file says how its components are combined: "joint" loads and judges (one test,
    fresh good runs ok, a free spin not); files without the key are Bonferroni; an unknown value
    is one error naming the field."""
    from models.errors import InputError
    from quality.templates import TemplateSet
    d = good_vdi.to_json()
    d["acceptance"] = dict(d["acceptance"], combine="joint")
    p = tmp_path / "joint.json"
    p.write_text(json.dumps(d))
    ts = TemplateSet.load(p)
    assert sum(classify_curve(_plain(c), ts).label == "ok" for c in _vdi("ok", 10, 77)) >= 8
    assert classify_curve(_plain(_vdi("free_spin", 1, 78)[0]), ts).label != "ok"
    d["acceptance"]["combine"] = "fisher"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match="acceptance.combine"):
        TemplateSet.load(p)
