"""`tune` for the robust method: per-sensor k_sigma from the residuals' scores (|r| - floor) / std.

The checks are against the robust method's own decision: re-simulating with the
k_sigma that `tune` derives must raise exactly the false alarms `tune` counts.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import diagbench as db
from diagbench.core.errors import ConfigError
from diagbench.diagnosis.residuals import RESIDUALS, SUMS
from diagbench.diagnosis.adaptive import AdaptiveEvaluator, read_robust
from diagbench.core.signals import SENSORS
from tests.paths import ROOT


BASE = """name: robust_nofloor
vehicle: sedan
maneuver:
  kind: double_lane_change
  speed: 120 km/h
duration: 4 s
seed: 1
diagnosis:
  method: robust
  robust: {floor_ay: 0.01, floor_yaw_rate: 0.0005, floor_roll_rate: 0.0005, persistence: 2}
"""


def test_a_score_crosses_k_exactly_where_its_residual_crosses_the_adaptive_limit():
    rng = np.random.default_rng(4)
    n, T = 5, 300
    std = rng.uniform(0.001, 0.2, size=(n, T, 3, 3))
    settings = read_robust({"k_sigma": 4, "k_sigma_yaw_rate": 2.5, "k_sigma_roll_rate": 7,
                            "floor_ay": 0.05, "floor_yaw_rate": 0.0, "floor_roll_rate": 0.002})
    ev = AdaptiveEvaluator({"ay": 1.0, "yaw_rate": 0.1, "roll_rate": 0.1}, 1, settings)
    assert ev.k == {"ay": 4.0, "yaw_rate": 2.5, "roll_rate": 7.0}  # ay falls back to k_sigma
    values = {r: rng.uniform(0, 2, size=(n, T)) for r in RESIDUALS}
    limits, scores = ev.limits(std), ev.scores(values, std)
    idx = {s: i for i, s in enumerate(SENSORS)}
    for name, (sensor, observer) in RESIDUALS.items():
        expect = settings[f"floor_{sensor}"] + ev.k[sensor] * std[..., idx[observer], idx[sensor]]
        np.testing.assert_allclose(limits[name], expect, rtol=1e-15)
        assert np.array_equal(scores[name] > ev.k[sensor], values[name] > limits[name]), name


def test_per_sensor_k_sigma_is_validated():
    with pytest.raises(ConfigError, match="k_sigma_ay"):
        read_robust({"k_sigma_ay": 0.5})
    with pytest.raises(ConfigError, match="k_sigma_roll_rate"):
        read_robust({"k_sigma_roll_rate": "2 m/s"})
    assert "k_sigma_ay" not in read_robust(None)  # default: the common k_sigma


@pytest.fixture(scope="module")
def robust_sweep(tmp_path_factory):
    from diagbench.studies import load_study, run_sweep
    from diagbench.studies.runner import load_sweep

    d = tmp_path_factory.mktemp("robust_tune")
    (d / "base.yaml").write_text(BASE)
    (d / "study.yaml").write_text("name: robust_tiny\nscenario: base.yaml\nruns: 6\nseed: 1\naxes:\n  duration: [4 s]\n")
    study = load_study(d / "study.yaml")
    run_sweep(study, d / "out")
    return d, study, load_sweep(d / "out", study.runs)


def _with_k(path: Path, k: dict) -> db.Scenario:
    raw = yaml.safe_load(BASE)
    raw["diagnosis"]["robust"].update({f"k_sigma_{s}": v for s, v in k.items()})
    path.write_text(yaml.safe_dump(raw))
    return db.load_scenario(path)


def test_the_scores_a_sweep_keeps_predict_the_robust_decisions_of_a_resimulation(robust_sweep, tmp_path):
    """Each sensor's k_sigma at a value between the sweep's fault-free peak scores: exactly the runs above it alarm."""
    from diagbench.studies.batches import RESIDUAL_NAMES

    d, study, data = robust_sweep
    col = {r: i for i, r in enumerate(RESIDUAL_NAMES)}
    tried = 0
    for s in SENSORS:
        a, b = SUMS[s]
        peak = np.maximum(data.ff_peak[:, col[a]], data.ff_peak[:, col[b]])
        k = float(np.median(peak))
        if k < 1.0:  # the smallest k_sigma a scenario accepts
            continue
        tried += 1
        sc = _with_k(tmp_path / f"k_{s}.yaml", {**{x: 1000.0 for x in SENSORS}, s: k})
        run = db.simulate(sc, study.runs)
        alarmed = np.array([bool(m["alarms"]) for m in run.metrics])
        assert np.array_equal(alarmed, peak > k), s
        assert 0 < alarmed.sum() < study.runs  # the check is not vacuous
    assert tried >= 2


def test_tune_recommends_k_sigma_and_writes_a_snippet_a_scenario_loads(robust_sweep, tmp_path, capsys):
    from diagbench.cli.main import main

    d, study, data = robust_sweep
    out = d / "out"
    assert main(["tune", str(d / "study.yaml"), "--out", str(out), "--false-alarm-rate", "3000 /h"]) == 0
    text = capsys.readouterr().out
    assert "sigma" in text
    r = yaml.safe_load((out / "tune.json").read_text())
    assert r["method"] == "robust" and r["threshold_units"] == {s: "sigma" for s in SENSORS}
    snippet = yaml.safe_load((out / "thresholds.yaml").read_text())["diagnosis"]
    assert snippet["method"] == "robust"
    # what the study ran with is kept, and the k_sigma are the recommended values
    assert snippet["robust"]["persistence"] == 2 and snippet["robust"]["floor_ay"] == 0.01
    raw = yaml.safe_load(BASE)
    raw["diagnosis"] = snippet
    (tmp_path / "tuned.yaml").write_text(yaml.safe_dump(raw))
    sc = db.load_scenario(tmp_path / "tuned.yaml")
    for s in SENSORS:
        assert snippet["robust"][f"k_sigma_{s}"] == pytest.approx(r["recommended"][s]["value"])
        assert r["recommended"][s]["value"] >= 1.0
    # re-simulated at the recommended k_sigma, the fault-free runs raise the false alarms tune counted
    run = db.simulate(sc, study.runs)
    assert sum(bool(m["alarms"]) for m in run.metrics) == r["system"]["false_alarm_runs"]
    report = (out / "report.md").read_text()
    assert "Method robust" in report and "k_sigma" in report


def test_a_robust_sweep_folder_is_not_resumed_as_a_paper_sweep(tmp_path):
    from diagbench.studies import load_study

    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "paper.yaml").write_text(BASE.replace("method: robust", "method: paper").replace(
        "  robust: {floor_ay: 0.01, floor_yaw_rate: 0.0005, floor_roll_rate: 0.0005, persistence: 2}\n", ""))
    st = "runs: 2\nseed: 3\naxes:\n  duration: [4 s]\n"
    (tmp_path / "s1.yaml").write_text("name: a\nscenario: base.yaml\n" + st)
    (tmp_path / "s2.yaml").write_text("name: a\nscenario: paper.yaml\n" + st)
    m1, m2 = load_study(tmp_path / "s1.yaml").manifest(), load_study(tmp_path / "s2.yaml").manifest()
    assert m1.get("reduced") == "scores" and "reduced" not in m2


def test_the_shipped_robust_study_expands_and_can_demonstrate_its_target():
    from diagbench.studies import load_study
    from diagbench.studies.confidence import upper_bound

    st = load_study(ROOT / "fault_scenarios" / "study_robust_tuning.yaml")
    st.check()
    assert st.base.diagnosis.method == "robust"
    ff = sum(st.run(i).fault is None for i in range(st.runs))
    # with no false alarm, the fault-free runs are enough to show the target at the study's confidence
    p_target = -np.expm1(-st.tune["false_alarm_rate"] * 10.0)
    assert upper_bound(0, ff, st.tune["confidence"]) <= p_target
