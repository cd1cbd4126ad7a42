"""Issue 9, end to end: the validation loop (``diagbench compare | explain``) on realistic test-track logs.

The logs come from :func:`~diagbench.validation.tracklog.make_track_log` / ``make_track_day``:
the nonlinear plant with hidden effects, then what a logger does (stray samples after a gap, a
steer held at the CAN rate, late sensors, a start mid-turn, error codes, spikes, braking, a wrong
mapping).  Every test checks what the user SEES (``note:`` / ``warning:`` lines, the one-line
error, report.md) and GETS (the JSON numbers, the files) against the truth the generator knows.
"""
import json
import re

import numpy as np
import pytest
import yaml

from diagbench.cli.main import main
from diagbench.measurements.logs import load_inputs
from diagbench.validation.tracklog import make_track_day, make_track_log
from vehicle_models.params import load_vehicle

pytestmark = pytest.mark.slow

DEG = np.pi / 180.0


# ----------------------------------------------------------------------------- helpers

@pytest.fixture(scope="module")
def sedan_as_truth(sedan, tmp_path_factory):
    """The sedan file with the tyre saturation every track log has (friction 1.0): the truth minus ``hidden``."""
    assert "tire_saturation" not in sedan.effects
    d = sedan.to_dict()
    d["effects"] = {"tire_saturation": {"friction": float(sedan.friction)}}
    p = tmp_path_factory.mktemp("vehicles") / "sedan_saturating.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return p


def cli(args, capsys):
    code = main([str(a) for a in args])
    o = capsys.readouterr()
    return code, o.out, o.err


def notes(out):
    return [ln[len("note: "):] for ln in out.splitlines() if ln.startswith("note: ")]


def warnings_(out):
    return [ln[len("warning: "):] for ln in out.splitlines() if ln.startswith("warning: ")]


def compare(tmp_path, capsys, data, *extra, vehicle="sedan", out="c"):
    args = ["compare", "--vehicle", vehicle]
    for d in (data if isinstance(data, (list, tuple)) else [data]):
        args += ["--data", d]
    code, so, se = cli(args + ["--out", tmp_path / out, *extra], capsys)
    assert code == 0, se
    return json.loads((tmp_path / out / "compare.json").read_text()), so


def explain(tmp_path, capsys, data, vehicle, *extra, out="e"):
    args = ["explain", "--vehicle", vehicle]
    for d in (data if isinstance(data, (list, tuple)) else [data]):
        args += ["--data", d]
    code, so, se = cli(args + ["--out", tmp_path / out, *extra], capsys)
    assert code == 0, se
    return json.loads((tmp_path / out / "explain.json").read_text()), so


def one_error_line(code, out, err):
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("diagbench: error:"), err
    return lines[0]


def decreasing(history):
    e = [h["overall_nrmse"] for h in history]
    return all(b <= a + 1e-4 for a, b in zip(e, e[1:])), e


# ----------------------------------------------------------------------------- 1. stray sample after a gap
def test_stray_last_sample_after_a_gap_is_dropped_and_said(tmp_path, capsys, sedan):
    log = make_track_log(sedan, "random_steer", duration=20.0, seed=1, stray_sample_after_gap=5.0)
    path, _ = log.write(tmp_path / "stray.csv")
    doc, out = compare(tmp_path, capsys, path)
    ns = notes(out)
    gaps = [float(m.group(1)) for n in ns for m in [re.search(r"gap of ([\d.]+) s", n)] if m]
    assert gaps and gaps[0] == pytest.approx(log.stray_gap, abs=0.01), ns
    assert any(re.search(r"left out 1 sample", n) for n in ns), ns
    # GET: one segment over the main log, the stray sample listed as dropped
    [seg] = doc["data"]["segments"]
    main_end = log.time[-2]
    assert seg["t0"] == pytest.approx(0.0, abs=1e-6) and seg["t1"] == pytest.approx(main_end, abs=1e-6)
    assert seg["samples"] == log.time.size - 1
    [d] = doc["data"]["dropped"]
    assert d["t0"] == pytest.approx(log.stray_time) and d["stop"] - d["start"] == 1


# ----------------------------------------------------------------------------- 2. held steer
@pytest.mark.parametrize("hz", [20, 10])
def test_held_steer_is_named_with_its_rate_and_rebuilding_it_lowers_the_error(tmp_path, capsys, sedan, hz):
    log = make_track_log(sedan, "random_steer", duration=20.0, seed=2, held_steer_hz=hz)
    path, _ = log.write(tmp_path / "held.csv")
    rebuilt, out = compare(tmp_path, capsys, path, out="rebuilt")
    held_notes = [n for n in notes(out) if n.startswith("steer:") and "sample-and-hold" in n]
    assert len(held_notes) == 1, notes(out)
    rate = float(re.search(r"([\d.]+) Hz updates", held_notes[0]).group(1))
    assert rate == pytest.approx(log.held_hz, rel=0.1)
    assert doc_held_rate(rebuilt) == pytest.approx(log.held_hz, rel=0.1)
    kept, out_k = compare(tmp_path, capsys, path, "--keep-held", out="kept")
    assert any(n.startswith("steer:") and "sample-and-hold" in n for n in notes(out_k))
    e_rebuilt = rebuilt["signals"]["yaw_rate"]["nrmse"]
    e_kept = kept["signals"]["yaw_rate"]["nrmse"]
    assert e_rebuilt < e_kept, (e_rebuilt, e_kept)


def doc_held_rate(doc):
    [held] = doc["data"]["held"].values()
    return held["steer"]["rate_hz"]


# ----------------------------------------------------------------------------- 3. late accelerometer
def test_late_accelerometer_is_found_as_a_sensor_delay(tmp_path, capsys, sedan, sedan_as_truth):
    log = make_track_log(sedan, "random_steer", duration=30.0, seed=3, sensor_delay={"ay": 0.04})
    path, _ = log.write(tmp_path / "late_ay.csv")
    doc, out = explain(tmp_path, capsys, path, sedan_as_truth, "--candidates",
                       "sensor_delay,steering_dead_time,steering_lag,sensor_bias")
    assert doc["verdict"] == "sensor_delay"
    assert doc["verdict_params"]["ay"] == pytest.approx(log.delays["ay"], abs=0.01)
    assert abs(doc["verdict_params"]["roll_rate"]) < 0.01  # only the accelerometer is late
    assert "verdict: sensor_delay" in out
    ok, e = decreasing(doc["error_history"])
    assert ok and e[-1] < 0.7 * e[0], e
    ext = yaml.safe_load((tmp_path / "e" / "vehicle_extended.yaml").read_text())
    assert ext["effects"]["sensor_delay"]["ay"] == pytest.approx(log.delays["ay"], abs=0.01)


# ----------------------------------------------------------------------------- 4. start in a turn
def test_start_in_a_turn_shows_no_start_up_transient(tmp_path, capsys, sedan):
    log = make_track_log(sedan, "random_steer", duration=20.0, seed=4, start_in_turn=True)
    r0 = log.clean["yaw_rate"][0]
    assert abs(r0) > 5 * DEG  # the log really starts turning
    path, _ = log.write(tmp_path / "turn.csv")
    doc, out = compare(tmp_path, capsys, path)
    early = [iv for iv in doc["where_it_fails"]["yaw_rate"]["intervals"] if iv["start"] < 0.5]
    assert not early, early
    # the first second of the model (as compare runs it) against the true yaw rate
    v, _, inp = load_inputs("sedan", [path])
    y = inp.simulate([(v, [])])[0]
    first = inp.log_time < 1.0
    truth = np.interp(inp.log_time[first], log.time, log.clean["yaw_rate"])
    rms = np.sqrt(np.mean((y[first, 1] - truth) ** 2))
    assert rms < 0.3 * DEG and rms < 0.03 * abs(r0), np.rad2deg(rms)


# ----------------------------------------------------------------------------- 5. error codes and spikes
@pytest.mark.parametrize("held_hz", [None, 20])
def test_error_codes_and_spikes_are_counted_in_the_notes(tmp_path, capsys, sedan, held_hz):
    log = make_track_log(sedan, "random_steer", duration=20.0, seed=5, error_codes=3, spikes=4,
                         held_steer_hz=held_hz)
    path, _ = log.write(tmp_path / "glitches.csv")
    doc, out = compare(tmp_path, capsys, path)
    ns = notes(out)

    def count(sig):
        found = [int(m.group(1)) for n in ns for m in [re.match(rf"{sig}: (\d+) invalid samples? \(", n)] if m]
        assert len(found) <= 1, ns
        return found[0] if found else 0

    assert count("steer") == log.error_index.size
    assert any(n.startswith("steer:") and "beyond the physical limit" in n and "2.79e+04 deg" in n for n in ns), ns
    for k in ("ay", "yaw_rate"):
        assert count(k) == log.spike_index[k].size, (k, ns)
    [inv] = doc["data"]["invalid"].values()
    assert inv["steer"]["limit"] == log.error_index.size
    assert doc["signals"]["yaw_rate"]["fit_percent"] > 90  # the glitches did not reach the model


# ----------------------------------------------------------------------------- 6. speed falling
def test_braking_out_of_the_manoeuvre_is_used(tmp_path, capsys, sedan):
    log = make_track_log(sedan, "random_steer", duration=20.0, seed=6, brake_from=12.0)
    assert log.clean["speed"].min() == pytest.approx(5.0)  # the generator brakes to 5 m/s, not below
    path, _ = log.write(tmp_path / "brake.csv")
    doc, out = compare(tmp_path, capsys, path)
    assert not [n for n in notes(out) if "speed below" in n]  # never below 2 m/s: nothing cut
    [seg] = doc["data"]["segments"]
    assert seg["t0"] == pytest.approx(0.0) and seg["t1"] == pytest.approx(log.time[-1])
    assert doc["signals"]["yaw_rate"]["fit_percent"] > 90


def test_speed_below_2_m_s_is_cut_and_said(tmp_path, capsys, sedan):
    log = make_track_log(sedan, "random_steer", duration=20.0, seed=6, speed=(1.2, 8.0), peak_ay=2.0)
    fast = log.clean["speed"] >= 2.0
    assert (~fast).any()
    path, _ = log.write(tmp_path / "slow.csv")
    doc, out = compare(tmp_path, capsys, path)
    cut = [n for n in notes(out) if "speed below 2 m/s" in n]
    assert len(cut) == 1, notes(out)
    n_slow = int(re.search(r"\((\d+) samples", cut[0]).group(1))
    assert n_slow == pytest.approx(int((~fast).sum()), rel=0.05)
    lo, hi = log.time[fast][0], log.time[fast][-1]
    for s in doc["data"]["segments"]:
        assert s["t0"] >= lo - 0.1 and s["t1"] <= hi + 0.1, (s, lo, hi)
    assert sum(s["duration"] for s in doc["data"]["segments"]) > 0.9 * (hi - lo)


# ----------------------------------------------------------------------------- 7. limit manoeuvre
def test_step_steer_to_the_limit_is_explained_by_tyre_saturation(tmp_path, capsys, sedan):
    assert "tire_saturation" not in sedan.effects  # the shipped file lacks it: the truth has it
    log = make_track_log(sedan, "step_steer", duration=25.0, seed=7)
    truth_mu = log.effects["tire_saturation"]["friction"]
    path, _ = log.write(tmp_path / "step.csv")
    doc, out = explain(tmp_path, capsys, path, "sedan", "--candidates",
                       "tire_saturation,cornering_stiffness_scale,steering_lag,tire_relaxation")
    assert doc["verdict"] == "tire_saturation"
    assert "verdict: tire_saturation" in out
    assert doc["verdict_params"]["friction"] == pytest.approx(truth_mu, rel=0.2)
    row = next(r for r in doc["ranking"] if r["effect"] == "tire_saturation")
    assert row["significant"] and not row["at_bound"]
    drop = max(row["regimes"], key=lambda r: r["nrmse_before"] - r["nrmse_after"])
    assert drop["abs_ay_from"] >= 6.0, row["regimes"]  # the gain is at the limit, not in the gentle driving
    ext = yaml.safe_load((tmp_path / "e" / "vehicle_extended.yaml").read_text())
    assert ext["effects"]["tire_saturation"]["friction"] == pytest.approx(truth_mu, rel=0.2)
    assert "Verdict: tire_saturation" in (tmp_path / "e" / "report.md").read_text()


# ----------------------------------------------------------------------------- 8. several logs of one car
def test_several_logs_of_one_car_name_the_steering_dead_time(tmp_path, capsys, sedan, sedan_as_truth):
    day = make_track_day(sedan, [{"maneuver": "random_steer"}, {"maneuver": "step_steer"}], seed=8,
                         duration=15.0, hidden={"steering_dead_time": {"dead_time": 0.06}})
    paths = [d.write(tmp_path / f"run{i}.csv")[0] for i, d in enumerate(day)]
    doc, out = explain(tmp_path, capsys, paths, sedan_as_truth, "--candidates",
                       "steering_dead_time,steering_lag,tire_relaxation")
    assert doc["scoring"] == "logs"
    assert doc["verdict"] == "steering_dead_time"
    assert doc["verdict_params"]["dead_time"] == pytest.approx(0.06, abs=0.01)
    assert {s["log"] for s in doc["data"]["segments"]} == {"run0.csv", "run1.csv"}
    assert any(n.startswith("run0.csv:") for n in notes(out)) and any(n.startswith("run1.csv:") for n in notes(out))
    ok, e = decreasing(doc["error_history"])
    assert ok and e[-1] < 0.5 * e[0], e
    ext = yaml.safe_load((tmp_path / "e" / "vehicle_extended.yaml").read_text())
    assert ext["effects"]["steering_dead_time"]["dead_time"] == pytest.approx(0.06, abs=0.01)


# ----------------------------------------------------------------------------- 9. deg/rad mix-up
@pytest.mark.parametrize("fmt", ["csv", "vbo"])
def test_deg_rad_mixup_is_one_line_asking_whether_it_is_deg(tmp_path, capsys, sedan, fmt):
    log = make_track_log(sedan, "random_steer", duration=20.0, seed=9)
    path, mapping = log.write(tmp_path / f"mix.{fmt}", mapping_error="deg_rad_mixup")
    line = one_error_line(*cli(["compare", "--vehicle", "sedan", "--data", path, "--mapping", mapping,
                                "--out", tmp_path / "o"], capsys))
    assert "is it deg?" in line
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- 10. clean log
def test_clean_log_gets_no_verdict_and_the_advice_names_noise(tmp_path, capsys, sedan, sedan_as_truth):
    log = make_track_log(sedan, "random_steer", duration=12.0, seed=10)
    assert not log.hidden and set(log.effects) == {"tire_saturation"}  # truth = sedan_as_truth
    path, _ = log.write(tmp_path / "clean.csv")
    doc, out = explain(tmp_path, capsys, path, sedan_as_truth)
    assert doc["verdict"] is None
    assert "noise" in doc["advice"]
    assert "verdict: None" in out
    assert not warnings_(out) and not doc["warnings"]  # nothing to warn about on a clean log
    ext = yaml.safe_load((tmp_path / "e" / "vehicle_extended.yaml").read_text())
    assert set(ext.get("effects") or {}) == {"tire_saturation"}


# ----------------------------------------------------------------------------- 11. --start / --end
def test_start_end_cut_the_log(tmp_path, capsys, sedan):
    log = make_track_log(sedan, "random_steer", duration=30.0, seed=11)
    path, _ = log.write(tmp_path / "cut.csv")
    doc, out = compare(tmp_path, capsys, path, "--start", "5", "--end", "22.5")
    assert doc["data"]["segments"]
    for s in doc["data"]["segments"]:
        assert 5.0 - 1e-6 <= s["t0"] and s["t1"] <= 22.5 + 1e-6, s
    assert sum(s["duration"] for s in doc["data"]["segments"]) == pytest.approx(17.5, abs=0.1)
    for k in ("yaw_rate",):
        for iv in doc["where_it_fails"][k]["intervals"]:
            assert 5.0 - 1e-6 <= iv["start"] and iv["end"] <= 22.5 + 1e-6
    assert any("start = 5 s" in n and "end = 22.5 s" in n for n in notes(out)), notes(out)


@pytest.mark.parametrize("cut", [("10", "10"), ("12", "5")])
def test_start_not_before_end_is_a_one_line_error(tmp_path, capsys, sedan, cut):
    log = make_track_log(sedan, "random_steer", duration=10.0, seed=11)
    path, _ = log.write(tmp_path / "cut.csv")
    line = one_error_line(*cli(["compare", "--vehicle", "sedan", "--data", path, "--start", cut[0],
                                "--end", cut[1], "--out", tmp_path / "o"], capsys))
    assert "--start" in line or "--end" in line
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- 12. steering ratio missing
def test_steering_wheel_column_without_a_steering_ratio_is_a_one_line_error(tmp_path, capsys, sedan):
    d = sedan.to_dict()
    d["steering"].pop("ratio")
    car = tmp_path / "no_ratio.yaml"
    car.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    assert load_vehicle(car).steering.ratio is None
    log = make_track_log(sedan, "random_steer", duration=10.0, seed=12, steering_wheel=True)
    path, mapping = log.write(tmp_path / "wheel.csv")
    assert mapping is None and "steering_wheel [deg]" in path.read_text().splitlines()[0]
    line = one_error_line(*cli(["compare", "--vehicle", car, "--data", path, "--out", tmp_path / "o"], capsys))
    assert re.search(r"steering ratio|steering_ratio|steering\.ratio", line), line
    assert not (tmp_path / "o").exists()
    # the same log with the ratio in the vehicle file loads (the ratio was the only problem)
    doc, out = compare(tmp_path, capsys, path)
    assert any("steering_wheel / 15.5" in n for n in notes(out)), notes(out)
