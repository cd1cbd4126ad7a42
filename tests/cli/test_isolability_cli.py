"""``diagbench isolability`` and the run report's isolability section: what they print and write, bad input."""
import json
import math

import numpy as np
import pytest
import yaml

from diagbench.cli.main import main
from diagbench.core.signals import DISPLAY_UNITS
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"
YAW = SCEN / "paper_yaw_rate_fault.yaml"


def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def _table(text: str, title_start: str) -> list:
    """The rows (lists of cells) of the aligned table whose title starts with ``title_start``."""
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(title_start))
    rows = []
    for ln in lines[i + 1:]:
        if not ln.strip():
            break
        rows.append(ln.split())
    return rows


def test_prints_the_matrix_and_writes_it_whole(tmp_path, capsys):
    code, out, err = run_cli(["isolability", str(YAW), "--ay", "0, 4 m/s^2", "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err
    fsm = _table(out, "Fault signature matrix")
    assert fsm[0][:8] == ["residual", "compares", "ay", "yaw_rate*", "roll_rate", "steer", "steering_actuator", "speed"]
    # by hand: L1 compares the ay sensor with the yaw-rate observer (steer, speed, yaw rate): all but roll_rate
    assert [r for r in fsm if r[0] == "L1"][0][-6:] == ["1", "1", "0", "1", "1", "1"]
    assert [r for r in fsm if r[0] == "R1"][0][-6:] == ["1", "0", "1", "1", "1", "1"]
    model = _table(out, "Model structure")
    assert [r for r in model if r[0] == "steer"][0][1:] == ["1", "1", "1", "-", "0", "1"]
    assert "steer, steering_actuator, speed enter the same residuals" in out
    data = json.loads((tmp_path / "o" / "isolability.json").read_text())
    assert data["scenario"] == "paper_yaw_rate_fault" and data["injected"] == ["yaw_rate"]
    md = (tmp_path / "o" / "isolability.md").read_text()
    assert "## The structural model" in md and "| m_steer | steer = delta_cmd" in md
    # the minimal detectable bias: a bias must at least exceed the threshold (the residual adds its own noise),
    # and the table shows the JSON's SI value in display units
    import diagbench as db

    thr = db.load_scenario(YAW).diagnosis.thresholds
    rows = data["minimal_detectable"]["rows"]
    assert [r["ay"] for r in rows] == [0.0, 4.0] and data["minimal_detectable"]["speed"] == pytest.approx(85 / 3.6)
    printed = _table(out, "Minimal detectable")
    for row, line in zip(rows, printed[1:]):
        for k, s in enumerate(("ay", "yaw_rate", "roll_rate")):
            assert row["bias"][s] > thr[s]
            assert float(line[2 + k]) == pytest.approx(row["bias"][s] * DISPLAY_UNITS[s].scale, abs=0.006)
    assert rows[0]["ay_reached"] < 0.1 and rows[1]["ay_reached"] == pytest.approx(4.0, rel=0.05)  # the plant's
    assert rows[1]["bias"]["yaw_rate"] > rows[0]["bias"]["yaw_rate"]  # cornering: a less exact model, larger


def test_json_structure_only(capsys):
    code, out, _ = run_cli(["isolability", str(SCEN / "paper_dlc_85kmh.yaml"), "--structure-only", "--json"], capsys)
    assert code == 0
    data = json.loads(out)
    assert data["minimal_detectable"] is None and data["injected"] == []
    assert data["model"]["redundancy"] == 3 and data["not_told_apart"] == [["steer", "steering_actuator", "speed"]]


@pytest.mark.parametrize("case, pattern", [
    ("missing", "not found"),
    ("bad_yaml", "not valid YAML"),
    ("unknown_key", "no_such_key"),
    ("bad_ay", "--ay"),
    ("negative_ay", "--ay: expected values >= 0"),
    ("bad_speed", "--speed"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case, pattern):
    path, extra = tmp_path / "s.yaml", ["--structure-only"]
    d = yaml.safe_load(YAW.read_text())
    d["vehicle"] = "sedan"
    if case == "bad_yaml":
        path.write_text("name: [unclosed\n")
    elif case == "unknown_key":
        d["no_such_key"] = 1
    if case not in ("missing", "bad_yaml"):
        path.write_text(yaml.safe_dump(d))
    extra = {"bad_ay": ["--ay", "fast"], "negative_ay": ["--ay", "0, -2"], "bad_speed": ["--speed", "3 m"]}.get(case, extra)
    code, out, err = run_cli(["isolability", str(path), *extra], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and pattern in err, err
    assert err.startswith("diagbench: error:") and not out


def test_the_run_report_shows_the_same_matrix(tmp_path, capsys):
    d = yaml.safe_load(YAW.read_text())
    d.update(duration="3.5 s", vehicle="sedan")
    sc = tmp_path / "s.yaml"
    sc.write_text(yaml.safe_dump(d))
    assert run_cli(["run", str(sc), "--out", str(tmp_path / "run")], capsys)[0] == 0
    assert run_cli(["isolability", str(sc), "--structure-only", "--out", str(tmp_path / "iso")], capsys)[0] == 0
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    iso = json.loads((tmp_path / "iso" / "isolability.json").read_text())
    assert s["isolability"]["signature_matrix"] == iso["signature_matrix"]
    assert s["isolability"]["residual_isolable"] == iso["residual_isolable"]
    report = (tmp_path / "run" / "report.md").read_text()
    assert "## Isolability (from the model's structure)" in report
    assert "| L1 | ay vs yaw_rate observer | 1 | 1 | 0 | 1 | 1 | 1 |" in report
    assert "yaw_rate\\*" in report  # the injected fault, marked
    assert np.isfinite(s["max_lateral_accel"])
