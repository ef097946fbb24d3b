"""The fuzzing pass's reader findings: the measured torque column is the one read (never a setpoint,
limit or reference), one cumulative-angle rule with or without time, thousands separators refused,
ambiguous or missing units refused with a message that says so, UTF-16, 1-based step columns."""
import json

import numpy as np
import pytest

from cell.cli import main
from models.errors import InputError
from quality.readers import read_curve

# a small good-looking run: rundown then a final rise to 1.4 Nm (hand-made, not a fixture)
from tightening_files import ANG, TQ, _cs351, _csv  # noqa: E402,F401 (shared with the other quality tests)


# ------------------------------------------------------------------ 2. which column is the torque

@pytest.mark.parametrize("header,order", [
    ("Angle (deg);Torque reference (Nm);Torque (Nm)", "a r m"),
    ("Target torque (Nm);Torque (Nm);Angle (deg)", "r m a"),
    ("Angle (deg);Torque max (Nm);Torque actual (Nm)", "a r m"),
    ("Angle (deg);Torque red (Nm);Torque (Nm)", "a r m"),
    ("Angle threshold (deg);Torque (Nm);Angle (deg)", "ra m a"),
])
def test_the_measured_torque_is_read_not_a_setpoint(tmp_path, header, order):
    meas, ref = TQ * 0.8, np.full(TQ.size, 1.4)          # under-torqued run; the reference says 1.4
    cols = {"a": ANG, "r": ref, "m": meas, "ra": np.full(ANG.size, 30.0)}
    lines = [header] + [";".join(f"{cols[k][i]:g}".replace(".", ",") for k in order.split()) for i in range(ANG.size)]
    p = tmp_path / "c.csv"
    p.write_text("\n".join(lines) + "\n")
    c = read_curve(p)
    assert np.allclose(c.torque_Nm, meas) and np.allclose(c.angle_deg, ANG)


@pytest.mark.parametrize("header", ["angle_deg,torque_ref_Nm,torque_red_Nm", "angle_deg,torque_Nm,torque_Ncm",
                                    "angle_deg,target_torque_Nm"])
def test_no_clear_measured_torque_is_refused(tmp_path, header):
    p = tmp_path / "c.csv"
    n = header.count(",")
    p.write_text(header + "\n" + "".join(f"{a:g}" + f",{t:g}" * n + "\n" for a, t in zip(ANG, TQ)))
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert "header" in str(e.value) and "measured" in str(e.value)


# ------------------------------------------------------------------ 3. one angle rule, with or without time

def test_two_runs_in_one_timed_file_are_refused(tmp_path):
    a = np.concatenate([ANG, ANG[:60]])
    t = np.concatenate([TQ, TQ[:60]])
    tm = np.arange(a.size) * 0.002
    p = _csv(tmp_path / "two.csv", a, t, "angle_deg,torque_Nm,time_s", tm)
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert "angle steps back" in str(e.value) and "line 123" in str(e.value)


def test_step_back_mid_run_with_time_is_refused(tmp_path):
    a = ANG.copy()
    a[60:] -= 300.0
    p = _csv(tmp_path / "back.csv", a, TQ, "angle_deg,torque_Nm,time_s", np.arange(a.size) * 0.002)
    with pytest.raises(InputError):
        read_curve(p)


def test_gradual_second_run_after_a_reversal_is_refused(tmp_path):
    back = np.arange(1800 - 4.5, -1, -4.5)
    again = np.arange(0 + 4.5, 400, 4.5)
    a = np.concatenate([ANG, back, again])
    t = np.concatenate([TQ, np.full(back.size, 0.01), np.full(again.size, 0.05)])
    p = _csv(tmp_path / "again.csv", a, t, "angle_deg,torque_Nm,time_s", np.arange(a.size) * 0.002)
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert "forward again" in str(e.value)


def test_reversal_at_the_traces_end_is_read(tmp_path):
    a = np.concatenate([ANG, 1800 - np.arange(1, 20) * 2.0])
    t = np.concatenate([TQ, np.linspace(1.2, 0.0, 19)])
    c = read_curve(_csv(tmp_path / "rev.csv", a, t, "angle_deg,torque_Nm,time_s", np.arange(a.size) * 0.002))
    assert np.allclose(c.angle_deg, a)


def test_us_thousands_separator_in_a_semicolon_trace_is_refused(tmp_path):
    lines = ["time(ms);torque(Nm);angle(°)"]
    for i, (a, t) in enumerate(zip(ANG, TQ)):
        lines.append(f"{1.2 * i:.4f};{t:.4f};{a:,.2f}")          # 1,776.00: US thousands separator
    p = tmp_path / "atlas.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert "thousands" in str(e.value)
    lines = ["time(ms);torque(Nm);angle(°)"] + [f"{1.2 * i:.4f};{t:.4f};{a:,.0f}" for i, (a, t) in enumerate(zip(ANG, TQ))]
    p.write_text("\n".join(lines) + "\n")                       # 1,776 alone: mixed with decimal points elsewhere
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert "mixed" in str(e.value)


# ------------------------------------------------------------------ 6, 9, 11. units, steps, encodings

def test_grad_is_refused_as_ambiguous(tmp_path):
    with pytest.raises(InputError) as e:
        read_curve(_csv(tmp_path / "g.csv", header="Angle (grad),Torque (Nm)"))
    assert "ambiguous" in str(e.value) and "400" in str(e.value)


def test_header_without_units_says_no_unit(tmp_path):
    with pytest.raises(InputError) as e:
        read_curve(_csv(tmp_path / "g.csv", header="angle,torque"))
    assert "no unit in 'angle'" in str(e.value) and "wrong units" not in str(e.value)


def test_utf16_with_bom_is_read_and_without_bom_refused(tmp_path):
    text = "angle_deg,torque_Nm\n" + "".join(f"{a:g},{t:g}\n" for a, t in zip(ANG, TQ))
    p = tmp_path / "u16.csv"
    p.write_bytes(text.encode("utf-16"))
    assert np.allclose(read_curve(p).torque_Nm, TQ)
    p.write_bytes(text.encode("utf-16-le"))
    with pytest.raises(InputError) as e:
        read_curve(p)
    assert "UTF-16" in str(e.value) and "UTF-8" in str(e.value)


def test_one_based_step_column_is_said_in_the_verdict(tmp_path, capsys):
    for i in range(5):
        _cs351(tmp_path / "g" / f"ok{i}.json", "OK", 1.4 + 0.01 * i)
    assert main(["quality", "fit", str(tmp_path / "g"), "--good", "-o", str(tmp_path / "t.json")]) == 0
    step = np.where(ANG < 1500, 1, 2)                            # a one-step CS351 run, numbered from 1
    p = _csv(tmp_path / "s.csv", header="angle_deg,torque_Nm,step", extra=step)
    capsys.readouterr()
    assert main(["quality", "classify", str(tmp_path / "t.json"), str(p), "--json"]) == 0
    (r,) = json.loads(capsys.readouterr().out)
    assert r["label"] != "ok" and "starts at 1" in r["reason"]


