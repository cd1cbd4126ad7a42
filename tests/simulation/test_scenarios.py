"""Each shipped scenario's outcome (issue: 'each with a test asserting its outcome')."""
import json
from pathlib import Path

import numpy as np
import pytest

from diagbench.reporting.run import summary_dict
from diagbench.simulation.scenario import load_scenario
from diagbench.simulation.pipeline import simulate
from tests.paths import SCENARIOS as SCEN

ECU_DT = 0.01


@pytest.fixture(scope="module")
def results():
    cache = {}

    def get(name):
        if name not in cache:
            sc = load_scenario(SCEN / f"{name}.yaml")
            cache[name] = simulate(sc, n_runs=1, with_linear=True)
        return cache[name]

    return get


@pytest.mark.parametrize("name, sensor", [("paper_yaw_rate_fault", "yaw_rate"),
                                          ("paper_roll_rate_fault", "roll_rate"),
                                          ("paper_lateral_accel_fault", "ay")])
def test_fault_scenarios_detect_and_isolate(results, name, sensor):
    r = results(name)
    s = summary_dict(r)
    start = r.faults[0].start
    assert start == pytest.approx(3.0)
    assert s["faults"][0]["sensor"] == sensor
    # first alarm within one ECU step after the fault, none before
    assert s["first_alarm_time"] is not None and start - 1e-9 <= s["first_alarm_time"] <= start + ECU_DT + 1e-9
    assert s["detection_delay"] is not None and s["detection_delay"] <= ECU_DT + 1e-9
    assert s["isolated_sensor"] == sensor and s["isolation_correct"] is True
    assert s["false_alarm"] is False
    assert all(a["time"] >= start - 1e-9 for a in s["alarms"])
    # the signature is the paper's: the faulty sensor's residual sum is 2 at the alarm
    assert s["alarms"][0]["sums"][sensor] == 2


def test_yaw_fault_signature_shape(results):
    """Paper fig. 10: Y1+Y2 turns to 2 as the fault appears; the other sums stay below 2."""
    r = results("paper_yaw_rate_fault")
    k = int(np.searchsorted(r.t, 3.0 - 1e-9))
    sums = r.residuals.sums
    assert sums["yaw_rate"][0, k:].min() == 2 or np.mean(sums["yaw_rate"][0, k:] == 2) > 0.95
    assert sums["yaw_rate"][0, :k].max() == 0
    assert sums["ay"][0].max() <= 1 and sums["roll_rate"][0].max() <= 1


def test_dlc_85_no_alarm(results):
    s = summary_dict(results("paper_dlc_85kmh"))
    assert s["alarms"] == [] and s["false_alarm"] is False and s["first_alarm_time"] is None
    assert s["isolation_correct"] is None and s["detection_delay"] is None
    # the paper's 85 km/h lane change is a real limit-ish manoeuvre, not a straight line
    assert 4.0 < s["max_lateral_accel"] < 7.0


def test_dlc_100_false_alarms_reported_and_explained(results):
    r = results("paper_dlc_100kmh")
    s = summary_dict(r)
    assert s["false_alarm"] is True and s["alarms"]
    assert s["faults"] == [] and s["isolation_correct"] is None
    v = s["validity"]
    # the first false alarm happens outside the linear region: tyre forces well below C_alpha*alpha
    fa = v["false_alarms"][0]
    assert abs(fa["ay"]) > v["linear_limit_ay"]
    assert max(fa["tyre_force_deviation_front"], fa["tyre_force_deviation_rear"]) > 0.10
    assert "false alarm" in v["explanation"] and "linear" in v["explanation"]
    # and it is faster than 85 km/h: more lateral acceleration
    s85 = summary_dict(results("paper_dlc_85kmh"))
    assert s["max_lateral_accel"] > s85["max_lateral_accel"]


def test_plant_vs_linear_small_at_85_larger_at_100(results):
    """Paper figs. 7 and 11: the linear model's disparity widens at 100 km/h."""
    def nrmse(r):
        y, yl = r.true["yaw_rate"][0], r.linear["yaw_rate"][0]
        return np.linalg.norm(y - yl) / np.linalg.norm(y - y.mean())
    assert nrmse(results("paper_dlc_100kmh")) > 1.3 * nrmse(results("paper_dlc_85kmh"))


def test_batch_of_runs_equals_single_runs():
    sc = load_scenario(SCEN / "paper_yaw_rate_fault.yaml")
    one = simulate(sc, 1)
    three = simulate(sc, 3)
    for k in ("ay", "yaw_rate", "roll_rate"):
        np.testing.assert_array_equal(one.measured[k][0], three.measured[k][0])
    np.testing.assert_array_equal(one.residuals.decision[0], three.residuals.decision[0])
    # runs differ in their noise only
    assert not np.array_equal(three.measured["ay"][0], three.measured["ay"][1])
    assert [m["isolated_sensor"] for m in three.metrics] == ["yaw_rate"] * 3


def test_every_shipped_scenario_loads_and_round_trips():
    for p in sorted(SCEN.glob("*.yaml")):
        if p.name.startswith("study_"):
            continue  # a study file (diagbench sweep / tune), not a scenario
        sc = load_scenario(p)
        d = sc.to_dict()
        json.dumps(d)
        assert d["name"] == p.stem


@pytest.mark.slow
@pytest.mark.parametrize("fault", [
    {"kind": "drift", "magnitude": "4 deg/s/s"},
    {"kind": "stuck"},
    {"kind": "scale", "magnitude": 1.6},
    {"kind": "noise", "magnitude": "6 deg/s"},
    {"kind": "dropout"},
    {"kind": "bias", "magnitude": "-12 deg/s", "end": "5 s"},
])
def test_every_fault_kind_is_detected_and_isolated_in_the_lane_change(fault):
    import yaml as _yaml

    from diagbench.simulation.scenario import scenario_from_dict

    d = _yaml.safe_load((SCEN / "paper_yaw_rate_fault.yaml").read_text())
    d["faults"] = [{"sensor": "yaw_rate", "start": "2.5 s", **fault}]
    sc = scenario_from_dict(d, "inline", base_dir=SCEN)
    s = summary_dict(simulate(sc, 1))
    assert all(a["time"] >= 2.5 - 1e-9 for a in s["alarms"])  # nothing before the fault
    if "end" not in fault:
        assert s["false_alarm"] is False
    else:
        # a fault that heals leaves the yaw-rate observer's state corrupted for a moment: its recovery
        # transient (observer poles ~ -5 1/s) raises an alarm after the end, which counts as a false alarm
        assert all(a["time"] < 5.0 + 1.0 for a in s["alarms"])
    assert s["isolated_sensor"] == "yaw_rate" and s["isolation_correct"] is True
    assert s["detection_delay"] is not None and s["detection_delay"] < 2.0


@pytest.mark.parametrize("kind", ["step_steer", "sine_with_dwell", "steady_state", "straight"])
def test_every_maneuver_kind_runs_fault_free_without_alarm(kind):
    from diagbench.simulation.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": kind, "vehicle": "sedan", "maneuver": {"kind": kind, "speed": "60 km/h"},
                             "duration": "6 s", "seed": 1}, "inline")
    r = simulate(sc, 1)
    s = summary_dict(r)
    assert s["alarms"] == []
    assert np.all(np.isfinite(r.estimates))
