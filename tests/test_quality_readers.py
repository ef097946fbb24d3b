"""Every reader variant a station may export, and one-line errors naming file and field."""
import json

import numpy as np
import pytest

from models.errors import InputError
from quality import read_curve

A = [0.0, 10.0, 20.0, 30.0]
T = [0.1, 0.2, 0.9, 1.4]


def _check(c, angle=A, torque=T):
    assert np.allclose(c.angle_deg, angle) and np.allclose(c.torque_Nm, torque)


@pytest.mark.parametrize("name,text", [
    ("plain.csv", "angle_deg,torque_Nm\n" + "".join(f"{a},{t}\n" for a, t in zip(A, T))),
    ("semicolon.csv", "angle_deg;torque_Nm\n" + "".join(f"{a:g};{t:g}\n".replace(".", ",") for a, t in zip(A, T))),
    ("brackets.csv", "Angle [deg];Torque [Nm]\n" + "".join(f"{a:g};{t:g}\n".replace(".", ",") for a, t in zip(A, T))),
    ("parens.csv", "Torque (Nm),Angle (deg)\n" + "".join(f"{t},{a}\n" for a, t in zip(A, T))),
    ("tabs.txt", "Angle (°)\tTorque (Nm)\n" + "".join(f"{a}\t{t}\n" for a, t in zip(A, T))),
    ("ncm.csv", "angle_deg,torque_Ncm\n" + "".join(f"{a},{100 * t}\n" for a, t in zip(A, T))),
    ("meta.csv", "Station: 3\nProgram;Final 1.4 Nm\nDate;2024-01-02\n\nangle_deg,torque_Nm\n"
                 + "".join(f"{a},{t}\n" for a, t in zip(A, T))),
])
def test_text_variants_read_the_same_curve(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    _check(read_curve(p))


def test_atlas_copco_cp1252_with_metadata_and_time(tmp_path):
    p = tmp_path / "atlas.csv"
    body = "Prüfstand;Linie 4\nWerkzeug;ST-Wrench\ntime(ms);torque(Nm);angle(°)\n" + "".join(
        f"{i};{t:g};{a:g}\n".replace(".", ",") for i, (a, t) in enumerate(zip(A, T)))
    p.write_bytes(body.encode("cp1252"))
    c = read_curve(p)
    _check(c)
    assert np.allclose(c.time_s, [0, 0.001, 0.002, 0.003])


def test_signed_station_reads_negative_curves(tmp_path):
    p = tmp_path / "left.csv"
    p.write_text("angle_deg,torque_Nm\n" + "".join(f"{-a},{-t}\n" for a, t in zip(A, T)))
    _check(read_curve(p), [-a for a in A], [-t for t in T])


def test_duplicate_time_stamp_names_the_line(tmp_path):
    p = tmp_path / "dup.csv"
    p.write_text("time(ms);torque(Nm);angle(°)\n0;0,1;0\n1;0,2;5\n1;0,3;6\n2;0,9;9\n")
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert str(p) in str(e.value) and "line 4" in str(e.value) and "duplicate" in str(e.value)


def _cs351(fmt=True):
    steps = [{"name": "Finding", "graph": {"angle values": [0, 5, 10], "torque values": [0.0, 0.1, 0.2],
                                           "time values": [0, 0.01, 0.02]}},
             {"name": "Final", "graph": {"angle values": [10, 15, 20], "torque values": [0.2, 0.8, 1.4],
                                         "time values": [0.02, 0.03, 0.04]}}]
    d = {"result": "OK", "torque unit": "Nm", "tightening steps": steps}
    if fmt:
        d["format"] = "channel"
    return d


@pytest.mark.parametrize("fmt", [True, False])
def test_cs351_with_and_without_format_key(tmp_path, fmt):
    p = tmp_path / "run.json"
    p.write_text(json.dumps(_cs351(fmt)))
    c = read_curve(p)
    assert c.label == "ok" and c.n_steps == 2 and c.step_names == ("Finding", "Final")
    assert np.allclose(c.angle_deg, [0, 5, 10, 15, 20])  # the shared boundary sample kept once


@pytest.mark.parametrize("name,text,field", [
    ("e.csv", "", "file"),
    ("h.csv", "foo,bar\n1,2\n", "header"),
    ("u.csv", "angle_deg,torque_lbf\n0,1\n", "header"),
    ("n.csv", "angle_deg,torque_Nm\n0,1\n5,abc\n", "line 3"),
    ("f.csv", "angle_deg,torque_Nm\n0,nan\n", "line 2"),
    ("r.csv", "angle_deg,torque_Nm\n0,1\n5\n", "line 3"),
    ("b.csv", "angle_deg,torque_Nm\n0,1\n50,1\n10,1\n", "angle_deg"),
    ("t.csv", "time(min);torque(Nm);angle(°)\n0;1;0\n", "header"),
    ("s.csv", "angle_deg,torque_Nm\n", "file"),
    ("j.json", "{not json", "json"),
    ("k.json", json.dumps({"format": "channel"}), "tightening steps"),
    ("m.json", json.dumps({**_cs351(), "format": "curve"}), "format"),
    ("w.json", json.dumps({**_cs351(), "torque unit": "lbf.in"}), "torque unit"),
])
def test_bad_input_is_one_line_naming_file_and_field(tmp_path, name, text, field):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(InputError) as e:
        read_curve(p)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and field in msg


def test_templates_file_not_utf8_or_non_finite_is_one_line_error(tmp_path):
    import json as _json

    from models.errors import InputError
    from quality import fit_templates
    from quality.process_model import synthetic_curves
    from quality.templates import TemplateSet

    ts = fit_templates([c for c in synthetic_curves("M3", 4, np.random.default_rng(5)) if c.label == "ok"])
    good = tmp_path / "t.json"
    ts.save(good)
    assert TemplateSet.load(good).acceptance["n"] == 4
    text = good.read_text(encoding="utf-8")
    d = _json.loads(text)
    cases = {"latin1.json": text.replace('"ok"', '"\u00f6k"', 1).encode("cp1252"),
             "bom16.json": text.encode("utf-16"),
             "nan.json": text.replace(str(d["templates"][0]["reject_radius"]), "NaN", 1).encode(),
             "huge.json": text.replace(str(d["templates"][0]["reject_radius"]), "1e999", 1).encode()}
    for name, raw in cases.items():
        p = tmp_path / name
        p.write_bytes(raw)
        with pytest.raises(InputError) as e:
            TemplateSet.load(p)
        msg = str(e.value)
        assert name in msg and "\n" not in msg, msg
        assert ("UTF-8" in msg) if name in ("latin1.json", "bom16.json") else ("finite" in msg), msg
    d["templates"][0]["phases"][0][1][1] = float("inf")
    with pytest.raises(InputError, match=r"templates\[0\]\.phases\[0\]\[1\]\[1\]"):
        TemplateSet.from_json(d, "mem")
