"""Study files: grid and random axes expand as documented, bad files give one-line errors, the tuner's statistics."""
import math
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from scipy import stats

from diagbench.core.errors import ConfigError
from diagbench.studies import load_study
from diagbench.studies.runner import SweepData
from diagbench.studies.confidence import clopper_pearson, rate_per_hour, upper_bound
from diagbench.studies.tune import recommend_threshold, tune
from tests.paths import ROOT

BASE = str(ROOT / "fault_scenarios" / "paper_dlc_85kmh.yaml")


def study_file(tmp_path, **changes) -> Path:
    d = {"name": "s", "scenario": BASE, "seed": 5, "axes": {}}
    d.update(changes)
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


# ------------------------------------------------------------------ grid axes
def test_grid_is_the_product_last_axis_fastest_and_runs_cycle(tmp_path):
    st = load_study(study_file(tmp_path, runs=12, axes={
        "speed": ["60 km/h", "80 km/h"], "thresholds.yaw_rate": ["3 deg/s", "4 deg/s", "5 deg/s"]}))
    assert st.grid_size == 6 and st.runs == 12
    got = [(round(st.run(i).design["speed"] * 3.6), round(math.degrees(st.run(i).thresholds["yaw_rate"])))
           for i in range(12)]
    expect = [(v, t) for v in (60, 80) for t in (3, 4, 5)]
    assert got == expect + expect  # run i takes grid point i mod G
    assert all(st.run(i).thresholds["ay"] == 1.2 for i in range(12))  # not an axis: the base scenario's value


def test_default_run_count_is_one_run_per_grid_point(tmp_path):
    st = load_study(study_file(tmp_path, axes={"speed": ["60 km/h", "70 km/h"], "duration": ["2 s", "3 s", "4 s"]}))
    assert st.runs == 6
    assert len({st.run(i).design_key for i in range(6)}) == 6


# ------------------------------------------------------------------ random axes
RANDOM_AXES = {
    "fault.sensor": {"choice": ["none", "ay", "yaw_rate"], "weights": [2, 1, 1]},
    "fault.kind": ["bias"],
    "fault.magnitude": {"ay": {"uniform": ["0.5 m/s^2", "2 m/s^2"]}, "yaw_rate": {"choice": ["2 deg/s", "5 deg/s"]}},
    "fault.start": {"uniform": ["2 s", "6 s"]},
    "thresholds.ay": {"loguniform": ["0.5 m/s^2", "2 m/s^2"]},
    "seed": {"integers": [10, 12]},
}


def test_random_axes_follow_their_distributions_and_units(tmp_path):
    st = load_study(study_file(tmp_path, runs=2000, axes=RANDOM_AXES))
    specs = [st.run(i) for i in range(2000)]
    sensors = [s.fault["sensor"] if s.fault else "none" for s in specs]
    share = {k: sensors.count(k) / 2000 for k in ("none", "ay", "yaw_rate")}
    assert share["none"] == pytest.approx(0.5, abs=0.04) and share["ay"] == pytest.approx(0.25, abs=0.03)
    ay = [s.fault["magnitude"] for s in specs if s.fault and s.fault["sensor"] == "ay"]
    yaw = {round(math.degrees(s.fault["magnitude"]), 9) for s in specs if s.fault and s.fault["sensor"] == "yaw_rate"}
    assert 0.5 <= min(ay) and max(ay) < 2.0 and yaw == {2.0, 5.0}  # the yaw-rate values in rad/s
    starts = [s.fault["start"] for s in specs if s.fault]
    assert 2.0 <= min(starts) and max(starts) < 6.0
    thr = np.log([s.thresholds["ay"] for s in specs])
    assert thr.min() >= np.log(0.5) and thr.max() < np.log(2.0)
    assert np.mean(thr) == pytest.approx(0.5 * (np.log(0.5) + np.log(2.0)), abs=0.03)  # log-uniform
    assert {s.noise_seed for s in specs} == {10, 11, 12}  # integers: inclusive bounds
    assert all(s.fault is None or s.fault["kind"] == "bias" for s in specs)


def test_draws_are_the_documented_generator_and_a_prefix_of_a_longer_study(tmp_path):
    st = load_study(study_file(tmp_path, runs=50, axes={"fault.start": {"uniform": ["1 s", "5 s"]},
                                                        "fault.sensor": ["yaw_rate"],
                                                        "fault.magnitude": ["3 deg/s"]}))
    for i in (0, 7, 49):
        rng = np.random.default_rng(np.random.SeedSequence(5, spawn_key=(i, zlib.crc32(b"fault.start"))))
        assert st.run(i).fault["start"] == rng.uniform(1.0, 5.0)
    longer = st.with_runs(5000)
    assert all(longer.run(i) == st.run(i) for i in range(50))
    # another axis does not change this axis's draws
    other = load_study(study_file(tmp_path, runs=50, axes={"fault.start": {"uniform": ["1 s", "5 s"]},
                                                           "fault.sensor": ["yaw_rate"], "fault.magnitude": ["3 deg/s"],
                                                           "thresholds.ay": {"uniform": [1, 2]}}))
    assert [other.run(i).fault["start"] for i in range(50)] == [st.run(i).fault["start"] for i in range(50)]


def test_noise_generator_matches_simulate(tmp_path):
    from diagbench.simulation.sensors import run_generators

    st = load_study(study_file(tmp_path, runs=3))
    assert st.run(2).rng(st.seed).standard_normal() == run_generators(5, 3)[2].standard_normal()
    st2 = load_study(study_file(tmp_path, runs=3, axes={"seed": [17]}))
    assert st2.run(1).rng(st2.seed).standard_normal() == run_generators(17, 1)[0].standard_normal()


def test_design_axes_build_scenarios(tmp_path):
    st = load_study(study_file(tmp_path, axes={
        "maneuver": [{"kind": "step_steer", "amplitude": "1 deg"}, {"kind": "double_lane_change"}],
        "poles.yaw_rate": [["-5+9j", "-5-9j", -8, -14]], "vehicle.mass": ["-5 %", "5 %"]}))
    kinds = [st.design_scenario(st.run(i)).maneuver.kind for i in range(st.runs)]
    assert kinds == ["step_steer", "step_steer", "double_lane_change", "double_lane_change"]
    assert st.design_scenario(st.run(0)).maneuver.speed(0.0) == pytest.approx(85 / 3.6)  # the base speed is kept
    assert [dict(st.run(i).vehicle)["mass"] for i in range(2)] == [-0.05, 0.05]
    st.check()


# ------------------------------------------------------------------ bad files
@pytest.mark.parametrize("changes, words", [
    ({"axis": {}}, ["unknown key 'axis'", "did you mean 'axes'"]),
    ({"axes": {"sped": [1]}}, ["axes.sped", "did you mean 'speed'"]),
    ({"axes": {"speed": ["80 kg"]}}, ["axes.speed", "mass"]),
    ({"axes": {"speed": []}}, ["axes.speed", "empty list"]),
    ({"axes": {"speed": {"uniform": [1, 2], "normal": [1, 2]}}}, ["axes.speed", "exactly one distribution"]),
    ({"axes": {"speed": {"uniform": [1]}}}, ["axes.speed.uniform", "2 values"]),
    ({"axes": {"fault.sensor": {"choice": ["ay"], "weights": [-1]}}}, ["weights"]),
    ({"axes": {"fault.sensor": ["yaw"]}}, ["fault.sensor", "did you mean 'yaw_rate'"]),
    ({"axes": {"thresholds.yaw": [1]}}, ["thresholds.yaw", "unknown sensor"]),
    ({"axes": {"vehicle.masss": ["5 %"]}}, ["vehicle.masss", "did you mean 'mass'"]),
    ({"axes": {"fault.sensor": ["ay"], "fault.magnitude": ["1 m/s^2"]}}, ["need a start"]),
    ({"axes": {"fault.sensor": ["ay"], "fault.start": ["9 s"], "fault.magnitude": ["1 m/s^2"]}},
     ["fault.start", "after the end of the run"]),
    ({"axes": {"fault.sensor": ["yaw_rate"], "fault.start": ["1 s"], "fault.magnitude": ["3 m/s^2"]}},
     ["fault.magnitude", "angular_rate"]),
    ({"axes": {"speed": ["1 km/h"]}}, ["axes speed=0.277778", "maneuver.speed", "at least 1 m/s"]),
    ({"runs": 0}, ["runs", "integer >= 1"]),
    ({"scenario": "nowhere.yaml"}, ["scenario", "not found"]),
    ({"tune": {"confidence": 2}}, ["tune.confidence"]),
    ({"tune": {"false_alarm_rate": "1 m"}}, ["tune.false_alarm_rate", "frequency"]),
])
def test_bad_study_files_give_one_line_errors(tmp_path, changes, words):
    path = study_file(tmp_path, **changes)
    with pytest.raises(ConfigError) as err:
        load_study(path).check()
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    for w in words:
        assert w in msg


def test_shipped_study_expands(tmp_path):
    st = load_study(ROOT / "fault_scenarios" / "study_threshold_tuning.yaml", runs=3000)
    st.check()
    ff = sum(st.run(i).fault is None for i in range(st.runs))
    assert ff / st.runs == pytest.approx(0.5, abs=0.03)
    assert st.tune["false_alarm_rate"] == pytest.approx(0.1 / 3600)
    assert {st.design_scenario(st.run(i)).duration for i in range(10)} == {10.0}


# ------------------------------------------------------------------ statistics
@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (1, 5000), (37, 1000)])
def test_clopper_pearson_matches_scipy(k, n):
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert clopper_pearson(k, n, 0.95) == pytest.approx((ci.low, ci.high), abs=1e-12)
    one = stats.binomtest(k, n, alternative="less").proportion_ci(confidence_level=0.9, method="exact")
    assert upper_bound(k, n, 0.9) == pytest.approx(one.high, abs=1e-12)


def test_rate_per_hour_is_poisson():
    assert rate_per_hour(1 - math.exp(-0.5), 3600.0) == pytest.approx(0.5)


def _synthetic(n_ff, T_steps, sigma, seed=0):
    """Fault-free runs whose yaw-rate pair peaks are the max of T |N(0, sigma)| samples."""
    rng = np.random.default_rng(seed)
    peaks = np.abs(rng.normal(0.0, sigma, (n_ff, T_steps))).max(axis=1)
    ff_peak = np.full((n_ff, 6), 1e-6)
    ff_peak[:, 2] = peaks  # Y1 (yaw-rate residual)
    rows = [{"fault_sensor": "", "fault_kind": "", "fault_magnitude": "", "fault_start": "", "speed": "20.0",
             "max_lateral_accel": "4.0"} for _ in range(n_ff)]
    return SweepData(rows, np.arange(n_ff), ff_peak, np.full(n_ff, 10.0), np.full((n_ff, 5), np.nan),
                     np.full((n_ff, 5), np.nan))


def test_tuner_recovers_a_known_false_alarm_rate():
    sigma, T, n = 0.01, 100, 20000
    data = _synthetic(n, T, sigma)
    study = SimpleNamespace(name="synthetic", source="synthetic", base=SimpleNamespace(diagnosis=SimpleNamespace(
        ecu_rate=100.0, thresholds={"ay": 1.0, "yaw_rate": 0.035, "roll_rate": 1.0})),
        tune={"false_alarm_rate": 36.0 / 3600, "confidence": 0.95, "detect_within": 0.02,
              "detection_probability": 0.9, "horizon": 0.04})
    r = tune(data, study)

    def p_true(thr):  # P(max of T |N(0, sigma)| > thr)
        return 1.0 - (2 * stats.norm.cdf(thr / sigma) - 1) ** T

    sen = r["sensors"]["yaw_rate"]
    grid = np.asarray(sen["thresholds"])
    for j in np.flatnonzero((grid > 0.025) & (grid < 0.04))[::10]:
        k = round(sen["false_alarm_probability"][j] * n)
        lo, hi = clopper_pearson(k, n, 0.999)
        assert lo <= p_true(grid[j]) <= hi  # the estimate brackets the true per-run probability
        assert sen["false_alarm_rate_per_hour"][j] == pytest.approx(rate_per_hour(k / n, 10.0))
    # the recommended threshold keeps the true rate below the target (36 /h = 0.1 per 10 s run)
    thr = r["recommended"]["yaw_rate"]["threshold"]
    assert rate_per_hour(p_true(thr), 10.0) <= 36.0
    assert rate_per_hour(p_true(thr), 10.0) >= 0.8 * 36.0  # and is not far more conservative with 20000 runs
    assert r["demonstrated"] and r["baseline"]["false_alarm_runs"] == int(np.sum(data.ff_peak[:, 2] > 0.035))


def test_recommendation_needs_enough_runs():
    r = recommend_threshold(np.linspace(0, 1, 100), p_max=1e-3)
    assert not r["demonstrated"] and r["thresholds"] == [1.0]
    assert r["runs_needed"] == math.ceil(math.log(0.05) / math.log(1 - 1e-3))  # about 3 / p
    assert upper_bound(0, r["runs_needed"]) <= 1e-3 < upper_bound(0, r["runs_needed"] - 1)


class _Tty:
    def __init__(self, tty):
        self.text, self.tty = "", tty

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_shows_runs_rate_and_time_left_on_a_terminal_only():
    from diagbench.cli.progress import Progress

    term, pipe = _Tty(True), _Tty(False)
    for stream in (term, pipe):
        bar = Progress(100, done=20, stream=stream)
        bar.t0 -= 2.0  # 2 s ago
        bar(40)
        bar.close()
    assert "40/100 runs" in term.text and "runs/s" in term.text and "left" in term.text
    assert "10.0 runs/s" in term.text or "9.9 runs/s" in term.text  # 20 runs in 2 s (resumed runs not counted)
    assert pipe.text == ""
