"""A templates file is checked field by field at load (quality/template_check.py): an edited or
damaged file is refused in one line naming the field, never judged with a window silently opened
(second fuzzing round: an ok_label naming no template let 178 of 182 real NOK runs through, a
short acceptance array 131 of 182) and never a traceback."""
import copy
import json

import numpy as np
import pytest

from models.errors import InputError
from quality.curve import Curve
from quality.templates import TemplateSet, fit_templates
from quality.verdict import classify_curve


def good_run(rng, peak=1.4, release=True):
    """A two-step run made by hand: rundown at ~0.05 Nm to 1500 deg, a rise to ``peak``, then
    (``release``) the tool lets go: the torque falls to ~0 over a few samples."""
    a0 = np.linspace(0.0, 1500.0 + rng.normal(0, 20), 80)
    t0 = 0.05 + rng.normal(0, 0.004, a0.size)
    p = peak * (1 + rng.normal(0, 0.01))
    a1 = a0[-1] + np.linspace(0.0, 30.0 + rng.normal(0, 1.5), 40)[1:]
    t1 = 0.05 + (p - 0.05) * ((a1 - a0[-1]) / (a1[-1] - a0[-1])) ** 1.3
    a, t = np.concatenate([a0, a1]), np.concatenate([t0, t1])
    st = np.concatenate([np.zeros(a0.size, int), np.ones(a1.size, int)])
    if release:
        a = np.concatenate([a, a[-1] + np.array([0.1, 0.2, 0.3, 0.3])])
        t = np.concatenate([t, p * np.array([0.6, 0.2, 0.05, 0.01])])
        st = np.concatenate([st, np.ones(4, int)])
    return Curve(a, t, None, st, label="ok")


@pytest.fixture(scope="module")
def doc():
    rng = np.random.default_rng(7)
    ts = fit_templates([good_run(rng) for _ in range(12)])
    return json.loads(json.dumps(ts.to_json()))


def _write(tmp_path, d, name="t.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def _refused(tmp_path, d, field):
    with pytest.raises(InputError) as e:
        TemplateSet.load(_write(tmp_path, d))
    msg = str(e.value)
    assert f": {field}:" in msg and "\n" not in msg, msg
    return msg


def test_a_fresh_fit_loads(tmp_path, doc):
    ts = TemplateSet.load(_write(tmp_path, doc))
    assert ts.labels == ["ok"] and ts.acceptance["n"] == 12


# ------------------------------------------------------------------ A: ok_label names no template

def test_ok_label_naming_no_template_is_refused(tmp_path, doc):
    d = copy.deepcopy(doc)
    d["ok_label"] = "good"
    msg = _refused(tmp_path, d, "ok_label")
    assert "'good' names no template" in msg


def test_labelled_file_without_its_ok_templates_is_refused(tmp_path, doc):
    d = copy.deepcopy(doc)
    for t in d["templates"]:
        t["label"] = "nok"
    d["exemplars"] = None
    _refused(tmp_path, d, "ok_label")


# ------------------------------------------------------------------ B: array lengths

@pytest.mark.parametrize("edit, field", [
    (lambda a: a["component_scores"].pop(), "acceptance.component_scores"),
    (lambda a: a.__setitem__("component_scores", a["component_scores"][:1]), "acceptance.component_scores"),
    (lambda a: a["component_scores"][1].pop(), "acceptance.component_scores[1]"),
    (lambda a: a.__setitem__("feature_median", a["feature_median"][:1]), "acceptance.feature_median"),
    (lambda a: a["feature_median"].append(1.0), "acceptance.feature_median"),
    (lambda a: a["scale_low"].pop(), "acceptance.scale_low"),
    (lambda a: a["scale_high"].append(1.0), "acceptance.scale_high"),
    (lambda a: a["component_sides"].pop(), "acceptance.component_sides"),
    (lambda a: a["component_sides"][2].pop(), "acceptance.component_sides[2]"),
    (lambda a: a.pop("clamp_snug_Nm"), "acceptance.feature_median"),
    (lambda a: a["feature_loo"][3].pop(), "acceptance.feature_loo[3]"),
    (lambda a: a["d_loo"].pop(), "acceptance.d_loo"),
])
def test_a_short_or_long_acceptance_array_is_refused(tmp_path, doc, edit, field):
    d = copy.deepcopy(doc)
    edit(d["acceptance"])
    _refused(tmp_path, d, field)


def test_a_short_array_would_have_opened_the_window(doc):
    """Why B matters (independent of the loader): with one feature_median entry the verdict's zip
    drops the angle windows, so a run far outside them scores 0 there."""
    from quality import conformal
    acc = doc["acceptance"]
    feats = [acc["feature_median"][0], 1e6, 1e6]
    short = dict(acc, feature_median=acc["feature_median"][:1])
    assert len(conformal.score(0.0, feats, short)[2]) == 1      # the angle components are gone


# ------------------------------------------------------------------ C: types and ranges

@pytest.mark.parametrize("edit, field", [
    (lambda d: d["acceptance"].__setitem__("alpha", 0), "acceptance.alpha"),
    (lambda d: d["acceptance"].__setitem__("alpha", 5), "acceptance.alpha"),
    (lambda d: d["acceptance"].__setitem__("alpha", 1), "acceptance.alpha"),
    (lambda d: d.__setitem__("templates", []), "templates"),
    (lambda d: d["normaliser"].__setitem__("torque_scale_Nm", 0), "normaliser.torque_scale_Nm"),
    (lambda d: d["normaliser"]["phase_angle_scale_deg"].__setitem__(0, -1.0), "normaliser.phase_angle_scale_deg[0]"),
    (lambda d: d["acceptance"].__setitem__("angle_threshold_Nm", "1.2"), "acceptance.angle_threshold_Nm"),
    (lambda d: d["acceptance"].__setitem__("n", 4000), "acceptance.n"),
    (lambda d: d["acceptance"].__setitem__("n", 0), "acceptance.n"),
    (lambda d: d["acceptance"].__setitem__("n", 3.5), "acceptance.n"),
    (lambda d: d["acceptance"]["scale_low"].__setitem__(0, -0.5), "acceptance.scale_low[0]"),
    (lambda d: d["acceptance"]["scale_high"].__setitem__(1, 0), "acceptance.scale_high[1]"),
    (lambda d: d["acceptance"].__setitem__("scale_shape", -1), "acceptance.scale_shape"),
    (lambda d: d["acceptance"].__setitem__("margin", [0, 100, 0]), "acceptance.margin[1]"),
    (lambda d: d["acceptance"].__setitem__("margin", [0, -5, 0]), "acceptance.margin[1]"),
    (lambda d: d["templates"][0].__setitem__("n_phases", 7), "templates[0].phases"),
    (lambda d: d["templates"][0]["coeffs"][0].append(0.0), "templates[0].coeffs[0]"),
    (lambda d: d["templates"][0].__setitem__("reject_radius", -1), "templates[0].reject_radius"),
    (lambda d: d["exemplars"][0].__setitem__("label", "nok"), "exemplars[0].label"),
    (lambda d: d["acceptance"]["component_scores"][0].__setitem__(0, -3), "acceptance.component_scores[0][0]"),
    (lambda d: d["acceptance"]["component_sides"][1].__setitem__(0, 0), "acceptance.component_sides[1][0]"),
    (lambda d: d["teaching"].__setitem__("torque_window_Nm", [2.0, 1.0]), "teaching.torque_window_Nm"),
    (lambda d: d.__setitem__("reject_factor", "3"), "reject_factor"),
])
def test_an_edited_field_is_refused_in_one_line(tmp_path, doc, edit, field):
    d = copy.deepcopy(doc)
    edit(d)
    _refused(tmp_path, d, field)


def test_a_refused_file_exits_2_with_one_line(tmp_path, doc, capsys):
    from cell.cli import main
    d = copy.deepcopy(doc)
    d["acceptance"]["alpha"] = 0
    run = tmp_path / "run.csv"
    c = good_run(np.random.default_rng(1))
    run.write_text("angle_deg,torque_Nm\n" + "".join(f"{a:g},{t:g}\n" for a, t in zip(c.angle_deg, c.torque_Nm)))
    assert main(["quality", "classify", str(_write(tmp_path, d)), str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert "acceptance.alpha" in err and len(err.splitlines()) == 1


def test_old_files_without_the_new_keys_still_load(tmp_path, doc):
    """Backward compatibility: keys a file may lack (written before them) are not required."""
    d = copy.deepcopy(doc)
    for k in ("release", "exemplars"):
        d.pop(k, None)
    for k in ("component_sides", "d_loo", "feature_loo", "components", "features", "margin", "sides"):
        d["acceptance"].pop(k, None)
    ts = TemplateSet.load(_write(tmp_path, d))
    assert classify_curve(good_run(np.random.default_rng(3)), ts).label in ("ok", "unknown")
