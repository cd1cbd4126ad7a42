"""The minimal detectable bias computed from fault-free runs predicts what injected faults do."""
from pathlib import Path

import numpy as np
import pytest

import diagbench as db
from diagbench.diagnosis.detectability import minimal_detectable_bias
from tests.paths import ROOT



@pytest.mark.parametrize("method", ["paper", "robust"])
def test_a_bias_above_the_minimum_is_isolated_and_one_well_below_is_not(method):
    sc = db.load_scenario(ROOT / "fault_scenarios" / "robust_dlc_100kmh.yaml").replace(
        maneuver={"kind": "steady_state", "speed": "20 m/s", "radius": "80 m"}, duration="9 s", method=method)
    free = db.simulate(sc, 2)
    assert not any(m["false_alarm"] for m in free.metrics)
    for sensor in ("yaw_rate", "ay"):
        b = minimal_detectable_bias(free, sensor, 0.95, start=5.0)
        assert np.isfinite(b) and b > 0
        for factor, found in ((1.25, True), (0.5, False)):
            fault = {"sensor": sensor, "kind": "bias", "start": 6.0, "magnitude": float(b * factor)}
            for m in db.simulate(sc.replace(faults=[fault]), 2).metrics:
                assert (m["isolated_sensor"] == sensor) is found, (sensor, factor, m["isolated_sensor"])


def test_a_method_that_false_alarms_has_no_minimal_detectable_fault():
    sc = db.load_scenario(ROOT / "fault_scenarios" / "paper_dlc_100kmh.yaml")
    r = db.simulate(sc, 1)
    assert r.metrics[0]["false_alarm"]
    assert np.isnan(minimal_detectable_bias(r, "yaw_rate")) or np.isnan(minimal_detectable_bias(r, "ay"))
