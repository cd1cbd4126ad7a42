"""The public Python API: ``import diagbench as db`` and the result objects scripts rely on."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import diagbench as db
from diagbench.core.errors import ConfigError
from tests.paths import ROOT

DLC100 = ROOT / "fault_scenarios" / "paper_dlc_100kmh.yaml"
YAW = ROOT / "fault_scenarios" / "paper_yaw_rate_fault.yaml"


def test_flat_namespace_names_the_entry_points():
    for name in ("load_scenario", "load_vehicle", "simulate", "load_measurement", "compare", "fit", "explain",
                 "Scenario", "BatchResult", "CompareResult", "FitResult", "ExplainResult", "Measurement"):
        obj = getattr(db, name)
        assert obj.__doc__ and "Parameters" in obj.__doc__ or name in ("Measurement",), name
    assert set(db.__all__) >= {"simulate", "compare", "fit", "explain"}
    with pytest.raises(AttributeError):
        db.no_such_name  # noqa: B018


def test_no_submodule_shadows_a_public_name():
    """Importing a submodule binds it on the package: a submodule named like an API function would shadow it."""
    import importlib
    import pkgutil

    subs = {m.name for m in pkgutil.iter_modules(db.__path__)}
    assert not subs & set(db.__all__), subs & set(db.__all__)
    for m in subs:
        importlib.import_module(f"diagbench.{m}")
    assert callable(db.simulate) and not hasattr(db.simulate, "__path__") and db.simulate.__name__ == "simulate"


def test_replace_validates_like_a_file():
    sc = db.load_scenario(DLC100)
    fast = sc.replace(speed="110 km/h", thresholds={"yaw_rate": "5 deg/s"}, seed=3)
    assert fast.maneuver.v0 == pytest.approx(110 / 3.6)
    assert fast.diagnosis.thresholds["yaw_rate"] == pytest.approx(np.deg2rad(5))
    assert fast.diagnosis.thresholds["ay"] == sc.diagnosis.thresholds["ay"] and fast.seed == 3
    assert sc.maneuver.v0 == pytest.approx(100 / 3.6)  # the original is untouched
    with pytest.raises(ConfigError, match="thresholds"):
        sc.replace(thresholds={"yaw": 0.1})
    with pytest.raises(ConfigError, match="speed"):
        sc.replace(speed="3 m")
    faulty = db.load_scenario(YAW).replace(faults=[])
    assert faulty.faults == ()


def test_reevaluate_equals_a_new_simulation_with_those_thresholds():
    """Re-running only the residual evaluation must give exactly what a full run with the new thresholds gives."""
    sc = db.load_scenario(YAW).replace(duration=5.0)
    res = db.simulate(sc, n_runs=3)
    thr = {"ay": 2.0, "yaw_rate": 0.2, "roll_rate": 0.1}
    again = db.simulate(sc.replace(thresholds=thr), n_runs=3)
    re = res.reevaluate(thresholds=thr)
    np.testing.assert_array_equal(re.residuals.decision, again.residuals.decision)
    assert re.metrics == again.metrics
    assert re.estimates is res.estimates  # nothing was simulated again
    assert res.scenario.diagnosis.thresholds != re.scenario.diagnosis.thresholds


def test_table_has_one_row_per_run_with_inputs_and_metrics():
    sc = db.load_scenario(YAW).replace(duration=5.0)
    res = db.simulate(sc, n_runs=4)
    rows = res.table()
    rows = rows.to_dict("records") if hasattr(rows, "to_dict") else rows
    assert [r["run"] for r in rows] == [0, 1, 2, 3]
    for r, m in zip(rows, res.metrics):
        assert r["false_alarm"] == m["false_alarm"] and r["detection_delay"] == m["detection_delay"]
        assert r["isolated_sensor"] == "yaw_rate" and r["threshold_yaw_rate"] == pytest.approx(0.07)
        assert r["peak_margin_Y1"] > 1.0  # a 12 deg/s fault against a 4 deg/s threshold
        assert "bias" in r["faults"]


def test_the_monte_carlo_example_runs(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "monte_carlo_thresholds.py"), "6"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 5 and lines[1].startswith("paper")
    # raising every threshold cannot add false alarms
    counts = [int(line.split()[3]) for line in lines[1:]]
    assert counts == sorted(counts, reverse=True)


def test_validation_calls_return_result_objects(tmp_path):
    from diagbench.validation.synth import make_measurement

    v = db.load_vehicle("sedan")
    d = make_measurement(v, {"steering_dead_time": {"dead_time": 0.07}}, duration=15.0, seed=2)
    from diagbench.measurements.inputs import ModelInputs

    inp = ModelInputs(d.t, d.steer, d.speed, d.y, source="synthetic")
    c = db.compare(v, inp)
    assert isinstance(c, db.CompareResult) and set(c.fit_percent()) == {"ay", "yaw_rate", "roll_rate"}
    f = db.fit(v, inp, ["cornering_stiffness_front"])
    assert isinstance(f, db.FitResult) and f.names == ["cornering_stiffness_front"]
    e = db.explain(v, inp, candidates=["steering_dead_time", "steering_lag"])
    assert isinstance(e, db.ExplainResult) and e.verdict == "steering_dead_time"
    assert e.verdict_params["dead_time"] == pytest.approx(0.07, abs=0.01)
    with pytest.raises(db.ArgumentError, match="names"):
        db.fit(v, inp, [])


def test_type_checkers_see_every_public_name_where_it_is_defined():
    """The ``TYPE_CHECKING`` block of diagbench/__init__.py imports each public name from the module that
    defines it (what an IDE resolves), and the studies and diagnosis entry points are public."""
    import ast

    tree = ast.parse((ROOT / "diagbench" / "__init__.py").read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    seen = {a.name: node.module for node in block.body for a in node.names}
    from diagbench import _API

    assert seen == {k: v for k, v in _API.items()}, set(seen) ^ set(_API)
    assert {"load_study", "sweep", "load_sweep", "tune", "EVALUATORS"} <= set(db.__all__)
    assert set(db.EVALUATORS) == {"threshold", "adaptive"}  # both methods' evaluators
