import itertools

import numpy as np
import pytest

from diagbench.core.errors import ConfigError
from diagbench.diagnosis.metrics import run_metrics
from diagbench.diagnosis.methods import make_evaluator
from diagbench.diagnosis.residuals import DECISIONS, SENSORS, ThresholdEvaluator, signature_matches


def table2(Y, R, L):
    """Paper Table 2 read directly: a sum of 2 names the sensor, the others are 0 or 1."""
    if Y + R + L == 0:
        return "none"
    twos = [s for s, v in (("yaw_rate", Y), ("roll_rate", R), ("ay", L)) if v == 2]
    return twos[0] if len(twos) == 1 else "unknown"


def test_signature_table_all_64_patterns():
    for bits in itertools.product((0, 1), repeat=6):
        L1, L2, Y1, Y2, R1, R2 = bits
        sums = {"ay": np.array(L1 + L2), "yaw_rate": np.array(Y1 + Y2), "roll_rate": np.array(R1 + R2)}
        code = int(signature_matches(sums))
        assert DECISIONS[code] == table2(Y1 + Y2, R1 + R2, L1 + L2), bits


def _fake(n=1, T=5):
    meas = np.zeros((n, T, 3))
    est = np.zeros((n, T, 3, 3))
    return meas, est


def test_yaw_rate_fault_signature():
    """A yaw-rate sensor offset breaks Y1, Y2 (sensor vs both other observers) and the yaw observer's estimates."""
    meas, est = _fake()
    meas[0, 2:, 1] += 0.2  # yaw-rate sensor biased from step 2
    est[0, 2:, 1, 0] += 2.0  # yaw observer's a_y estimate corrupted
    ev = ThresholdEvaluator({"ay": 1.0, "yaw_rate": 0.05, "roll_rate": 0.05})
    res = ev.evaluate(meas, est)
    assert res.bits["Y1"][0].tolist() == [0, 0, 1, 1, 1]
    assert res.bits["Y2"][0].tolist() == [0, 0, 1, 1, 1]
    assert res.bits["L1"][0].tolist() == [0, 0, 1, 1, 1]
    assert res.bits["L2"][0].sum() == 0
    assert [DECISIONS[c] for c in res.decision[0]] == ["none", "none", "yaw_rate", "yaw_rate", "yaw_rate"]


def test_persistence_debounces():
    meas, est = _fake(T=8)
    meas[0, [1, 3, 4, 5, 6], 0] = 5.0
    ev = ThresholdEvaluator({"ay": 1.0, "yaw_rate": 0.05, "roll_rate": 0.05}, persistence=3)
    res = ev.evaluate(meas, est)
    assert res.bits["L1"][0].tolist() == [0, 0, 0, 0, 0, 1, 1, 0]


def test_missing_threshold_and_unknown_evaluator():
    with pytest.raises(ConfigError, match="missing"):
        ThresholdEvaluator({"ay": 1.0})
    with pytest.raises(ConfigError, match="did you mean 'threshold'"):
        make_evaluator("treshold", thresholds={})


class F:
    def __init__(self, sensor, start):
        self.sensor, self.start = sensor, start


def test_run_metrics_definitions():
    t = np.arange(10) * 0.01
    # decisions: unknown at 0.02 (no fault: a false alarm), none, yaw_rate from 0.05
    dec = np.array([0, 0, 4, 0, 0, 2, 2, 4, 2, 2])
    sums = {s: np.zeros(10, int) for s in SENSORS}
    active = t >= 0.05 - 1e-12
    m = run_metrics(t, dec, sums, [F("yaw_rate", 0.05)], active, 3.2)
    assert [a["time"] for a in m["alarms"]] == [0.02, 0.05, 0.07, 0.08]
    assert [a["sensor"] for a in m["alarms"]] == ["unknown", "yaw_rate", "unknown", "yaw_rate"]
    assert m["first_alarm_time"] == 0.02
    assert m["detection_delay"] == 0.0
    assert m["isolated_sensor"] == "yaw_rate" and m["isolation_correct"] is True
    assert m["false_alarm"] is True
    none = run_metrics(t, np.zeros(10, int), sums, [], np.zeros(10, bool), 1.0)
    assert none["alarms"] == [] and none["isolation_correct"] is None and none["false_alarm"] is False
    assert none["detection_delay"] is None and none["first_alarm_time"] is None
