"""The command line: outputs, exit codes and a one-line error for every bad input path."""
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from diagbench.cli.main import main
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"


def write(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False) if not isinstance(data, str) else data)
    return path


def base_scenario(**changes):
    d = yaml.safe_load((SCEN / "paper_yaw_rate_fault.yaml").read_text())
    d.update(changes)
    return d


def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_run_writes_outputs_and_is_byte_identical(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    code, out, _ = run_cli(["run", str(SCEN / "paper_yaw_rate_fault.yaml"), "--out", str(a)], capsys)
    assert code == 0 and "isolated yaw_rate" in out
    run_cli(["run", str(SCEN / "paper_yaw_rate_fault.yaml"), "--out", str(b)], capsys)
    for f in ("summary.json", "report.md", "signals.csv", "fig_sensors_observers.png", "fig_signatures.png",
              "fig_plant_vs_linear.png"):
        assert (a / f).is_file()
        assert hashlib.sha256((a / f).read_bytes()).digest() == hashlib.sha256((b / f).read_bytes()).digest(), f
    s = json.loads((a / "summary.json").read_text())
    for key in ("scenario", "faults", "alarms", "first_alarm_time", "detection_delay", "isolated_sensor",
                "isolation_correct", "false_alarm", "max_lateral_accel"):
        assert key in s
    assert s["faults"] == [{"sensor": "yaw_rate", "kind": "bias", "start": 3.0, "end": None,
                            "magnitude": pytest.approx(0.20943951023931956)}]
    assert set(s["alarms"][0]) == {"time", "sensor", "sums"}
    header = (a / "signals.csv").read_text().splitlines()[0].split(",")
    assert {"time", "meas_yaw_rate", "est_yaw_rate_by_ay", "res_Y1", "decision"} <= set(header)


def test_run_exit_code_zero_when_faults_found_as_subprocess(tmp_path):
    p = subprocess.run([sys.executable, "-m", "diagbench.cli.main", "run", str(SCEN / "paper_dlc_100kmh.yaml"),
                        "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "false alarm True" in p.stdout


BAD = {
    "unknown key": (lambda d: d.update(maneuvre=d.pop("maneuver")), r"unknown key 'maneuvre' \(did you mean 'maneuver'\?\)"),
    "wrong unit": (lambda d: d["maneuver"].update(speed="85 kg"), r"maneuver.speed: unit 'kg' is a mass, expected a speed"),
    "speed near zero": (lambda d: d["maneuver"].update(speed="0.5 km/h"), r"speed"),
    "unknown maneuver": (lambda d: d["maneuver"].update(kind="double_lane_chnage"), r"did you mean 'double_lane_change'"),
    "missing vehicle file": (lambda d: d.update(vehicle="cars/nope.yaml"), r"nope.yaml: vehicle file not found"),
    "bad fault sensor": (lambda d: d["faults"][0].update(sensor="yawrate"), r"did you mean 'yaw_rate'"),
    "fault unit": (lambda d: d["faults"][0].update(magnitude="12 m/s"), r"expected an angular_rate"),
    "fault after end": (lambda d: d["faults"][0].update(start="20 s"), r"after the end of the run"),
    "bad threshold": (lambda d: d.update(diagnosis={"thresholds": {"yaw_rate": "-3 deg/s"}}), r"must be > 0"),
    "bad poles": (lambda d: d.update(diagnosis={"poles": {"ay": [-1, -2]}}), r"list of 4 poles"),
    "unstable poles": (lambda d: d.update(diagnosis={"poles": {"ay": [1, -2, -3, -4]}}), r"pole"),
    "bad seed": (lambda d: d.update(seed=-3), r"seed: expected a non-negative integer"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_inputs_one_line_error(tmp_path, capsys, case):
    d = base_scenario()
    BAD[case][0](d)
    scen = write(tmp_path / "s.yaml", d)
    before = scen.read_bytes()
    out_dir = tmp_path / "out"
    code, out, err = run_cli(["run", str(scen), "--out", str(out_dir)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("diagbench: error: ")
    import re
    assert re.search(BAD[case][1], lines[0]), lines[0]
    assert "Traceback" not in err
    assert not out_dir.exists()  # nothing written
    assert scen.read_bytes() == before  # the user's file is untouched


def _vehicle(tmp_path, **changes):
    v = yaml.safe_load((ROOT / "vehicle_models" / "vehicles" / "sedan.yaml").read_text())
    v.update(changes)
    return write(tmp_path / "car.yaml", v)


@pytest.mark.parametrize("changes, pattern", [
    ({"mass": -1650}, r"car.yaml.mass: must be > 0"),
    ({"sprung_mas": 1480}, r"unknown key 'sprung_mas' \(did you mean 'sprung_mass'\?\)"),
    ({"roll_arm": 0.0, "ixz": 0.0, "camber_thrust_front": 0.0, "roll_steer_rear": 0.0},
     r"observer '(ay|yaw_rate|roll_rate)': pair \(A, C_\w+\) is not observable"),
])
def test_bad_vehicle_inputs(tmp_path, capsys, changes, pattern):
    import re
    _vehicle(tmp_path, **changes)
    scen = write(tmp_path / "s.yaml", base_scenario(vehicle="car.yaml"))
    code, _, err = run_cli(["run", str(scen), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and re.search(pattern, err), err
    assert len(err.strip().splitlines()) == 1


def test_missing_and_malformed_scenario_files(tmp_path, capsys):
    code, _, err = run_cli(["run", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "scenario file not found" in err
    bad = write(tmp_path / "bad.yaml", "name: [unclosed\n")
    code, _, err = run_cli(["run", str(bad), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "is not valid YAML" in err
    lst = write(tmp_path / "list.yaml", "- a\n- b\n")
    code, _, err = run_cli(["check", str(lst)], capsys)
    assert code == 2 and "expected a mapping" in err


def test_check_and_vehicles_commands(capsys):
    code, out, _ = run_cli(["check", str(SCEN / "paper_dlc_85kmh.yaml")], capsys)
    assert code == 0 and "ok" in out
    code, out, _ = run_cli(["vehicles"], capsys)
    assert code == 0 and "sedan" in out and "suv" in out


def test_out_that_is_a_file_is_refused_before_running(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("keep me")
    code, _, err = run_cli(["run", str(SCEN / "paper_dlc_85kmh.yaml"), "--out", str(f)], capsys)
    assert code == 2 and "--out must be a folder" in err
    assert f.read_text() == "keep me"
    assert [p.name for p in tmp_path.iterdir()] == ["taken"]  # no staging folder left behind


STUDY = SCEN / "study_threshold_tuning.yaml"


def test_a_study_file_given_to_run_is_named_as_one(tmp_path, capsys):
    out = tmp_path / "o"
    code, _, err = run_cli(["run", str(STUDY), "--out", str(out)], capsys)
    assert code == 2 and err == (f"diagbench: error: {STUDY} is a study file (a base scenario plus axes), not a "
                                 "scenario: use `diagbench sweep` / `diagbench tune` (or "
                                 "diagbench.studies.load_study)\n"), err
    assert not out.exists()


def _small_study(tmp_path, **changes):
    d = {"name": "small", "scenario": str(SCEN / "paper_dlc_85kmh.yaml"), "runs": 6, "seed": 1,
         "axes": {"speed": ["60 km/h", "80 km/h"], "duration": ["2 s"],
                  "fault.sensor": {"choice": ["none", "yaw_rate"]}, "fault.kind": ["bias"],
                  "fault.magnitude": {"yaw_rate": {"choice": ["6 deg/s"]}}, "fault.start": {"uniform": ["0.5 s", "1 s"]}}}
    d.update(changes)
    return write(tmp_path / "study.yaml", d)


def test_check_of_a_study_checks_it_as_sweep_would_without_simulating(tmp_path, capsys, monkeypatch):
    import diagbench.simulation.pipeline as batch

    called = []
    monkeypatch.setattr(batch, "simulate_plant", lambda *a, **k: called.append(1))
    path = _small_study(tmp_path)
    code, out, err = run_cli(["check", str(path)], capsys)
    assert code == 0, err
    assert out == (f"{path}: ok (study small: 6 runs, 2 design(s); base scenario {SCEN / 'paper_dlc_85kmh.yaml'}; "
                   "method paper; observers designed for 58-80 km/h)\n"), out
    bad = _small_study(tmp_path, axes={"duration": ["2 s"], "fault.sensor": {"choice": ["yaw_rate"]},
                                       "fault.kind": ["bias"], "fault.magnitude": {"yaw_rate": {"choice": ["6 deg/s"]}},
                                       "fault.start": {"uniform": ["2.5 s", "3 s"]}})
    code, _, err = run_cli(["check", str(bad)], capsys)  # what sweep refuses before it simulates
    assert code == 2 and err.count("\n") == 1 and "after the end of the run (2 s)" in err, err
    code, _, err = run_cli(["check", str(_small_study(tmp_path, axs={}))], capsys)  # a study's own key errors
    assert code == 2 and "unknown key 'axs' (did you mean 'axes'?)" in err, err
    assert not called


def test_tune_or_sweep_on_a_folder_that_is_not_a_sweep_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    import diagbench.studies as studies

    def never(*a, **k):
        raise AssertionError("the study was loaded")

    monkeypatch.setattr(studies, "load_study", never)
    out = tmp_path / "notes"
    out.mkdir()
    (out / "n.txt").write_text("mine")
    for cmd in ("tune", "sweep"):
        code, _, err = run_cli([cmd, str(STUDY), "--out", str(out)], capsys)
        assert code == 2 and err == (f"diagbench: error: {out}: --out exists and is not empty and holds no sweep; "
                                     "choose a new folder, or --force to start again\n"), err
    assert [p.name for p in out.iterdir()] == ["n.txt"]


def test_a_scenario_given_to_sweep_or_tune_is_named_as_one(tmp_path, capsys):
    scen = SCEN / "paper_dlc_85kmh.yaml"
    for cmd in ("sweep", "tune"):
        code, _, err = run_cli([cmd, str(scen), "--out", str(tmp_path / "o")], capsys)
        assert code == 2 and err == (f"diagbench: error: {scen} is a scenario file, not a study: use `diagbench run` / "
                                     "`diagbench check`, or write a study file whose 'scenario:' names it (see "
                                     "fault_scenarios/study_*.yaml)\n"), err
    assert not (tmp_path / "o").exists()
