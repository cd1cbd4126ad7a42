import itertools

import numpy as np
import pytest

from diagbench.core.errors import ConfigError
from diagbench.diagnosis.metrics import run_metrics
from diagbench.diagnosis.methods import make_evaluator
from diagbench.diagnosis.residuals import DECISIONS, SENSORS, ThresholdEvaluator, signature_matches
from tests.paths import SCENARIOS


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


def test_one_persistence_for_bits_and_for_values():
    """``persistent`` debounces bits (k ones in a row) and, on values, answers every threshold at once."""
    from diagbench.diagnosis.residuals import persistent

    rng = np.random.default_rng(4)
    r = rng.random((3, 40))
    for k in (1, 2, 3, 7, 40, 41):
        for thr in (0.2, 0.5, 0.8):
            raw = (r > thr).astype(np.int32)
            c = np.cumsum(raw, axis=1)  # k consecutive ones: the count over the last k samples is k
            want = ((c - np.concatenate([np.zeros_like(c[:, :k]), c[:, :-k]], axis=1)) >= k).astype(np.int32)
            np.testing.assert_array_equal(persistent(raw, k, fill=0), want)
            np.testing.assert_array_equal(persistent(r, k) > thr, want.astype(bool))


def test_the_method_registry_names_both_evaluators_and_builds_each_methods():
    from diagbench.diagnosis.adaptive import AdaptiveEvaluator
    from diagbench.diagnosis.methods import EVALUATORS, METHODS, NAMED_EVALUATORS, evaluator_of
    from diagbench.simulation.scenario import load_scenario
    from pathlib import Path

    assert EVALUATORS == {"threshold": ThresholdEvaluator, "adaptive": AdaptiveEvaluator}
    assert tuple(METHODS) == ("paper", "robust") and NAMED_EVALUATORS == ("threshold",)
    sc = load_scenario(SCENARIOS / "paper_dlc_100kmh.yaml")
    assert isinstance(evaluator_of(sc.diagnosis), ThresholdEvaluator)
    assert isinstance(evaluator_of(sc.replace(method="robust").diagnosis), AdaptiveEvaluator)


def test_run_diagnosis_evaluates_each_run_at_its_own_thresholds():
    """A study's batch: one observer run, each run's residuals at its own thresholds, scores for every threshold."""
    import dataclasses
    from pathlib import Path

    from diagbench.diagnosis.methods import evaluate, run_diagnosis
    from diagbench.simulation.scenario import load_scenario

    d = load_scenario(SCENARIOS / "paper_dlc_100kmh.yaml").diagnosis
    rng = np.random.default_rng(1)
    y, est = rng.normal(size=(4, 30, 3)) * 0.1, rng.normal(size=(4, 30, 3, 3)) * 0.1

    class Bank:
        def run(self, measured, steer, speed):
            return est

    thr = [{"ay": 0.1, "yaw_rate": 0.1, "roll_rate": 0.1}, {"ay": 0.2, "yaw_rate": 0.1, "roll_rate": 0.1}] * 2
    out = run_diagnosis(None, d, np.zeros((4, 30)), np.full((4, 30), 20.0), y, bank=Bank(), thresholds=thr,
                        scores=True)
    assert out.residuals is None and [idx for idx, _ in out.groups] == [[0, 2], [1, 3]]
    for idx, res in out.groups:
        want = evaluate(dataclasses.replace(d, thresholds=thr[idx[0]]), y[idx], est[idx])
        np.testing.assert_array_equal(res.decision, want.decision)
    whole = run_diagnosis(None, d, np.zeros((4, 30)), np.full((4, 30), 20.0), y, bank=Bank())
    assert whole.groups == () and whole.scores is None
    for name, v in whole.residuals.values.items():
        np.testing.assert_array_equal(out.scores[name], v)  # the paper's score is the residual itself
