"""The public API names a bad argument: ``ArgumentError`` naming it and what was expected, never a numpy,
pathlib or AttributeError from deep inside (issue 17, "Hardening II", item 7)."""
import inspect
from pathlib import Path

import pytest

import diagbench as db
from diagbench.core.errors import ArgumentError, ConfigError
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"
LOG = ROOT / "examples" / "track_log.csv"


@pytest.fixture(scope="module")
def sc():
    return db.load_scenario(SCEN / "paper_dlc_85kmh.yaml").replace(duration=1.0)


def one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


@pytest.mark.parametrize("n", [-1, 0, 2.5, True, "3", None])
def test_simulate_names_a_bad_n_runs(sc, n):
    with pytest.raises(ArgumentError) as err:
        db.simulate(sc, n_runs=n)
    assert one_line(err).startswith("n_runs: expected an integer >= 1 (the number of runs), got ")
    assert err.value.argument == "n_runs"


def test_simulate_refuses_a_path_with_a_hint_and_other_objects_by_name(sc):
    path = str(SCEN / "paper_dlc_85kmh.yaml")
    with pytest.raises(ArgumentError) as err:
        db.simulate(path, 1)
    assert one_line(err) == (f"scenario: expected a Scenario, got the path {path!r}; load it first: "
                             f"simulate(load_scenario({path!r}), n_runs)")
    for bad in (None, 1, {"name": "x"}):
        with pytest.raises(ArgumentError, match=r"^scenario: expected a Scenario \(from diagbench.load_scenario\), got"):
            db.simulate(bad)
    with pytest.raises(ArgumentError, match=r"^with_linear: expected True or False, got str 'yes'"):
        db.simulate(sc, 1, with_linear="yes")
    import numpy as np

    assert db.simulate(sc, np.int64(2)).n_runs == 2  # a numpy integer is an integer


@pytest.mark.parametrize("bad", [123, None, {"a": 1}, b"s.yaml", "", "  "])
def test_load_scenario_names_a_bad_path(bad):
    with pytest.raises(ArgumentError) as err:
        db.load_scenario(bad)
    assert one_line(err).startswith("path: expected the path of a scenario YAML file")


def test_load_scenario_of_a_folder_or_a_study_says_what_it_is():
    with pytest.raises(ConfigError, match=r"fault_scenarios: is a folder; expected a scenario YAML file"):
        db.load_scenario(SCEN)
    with pytest.raises(ConfigError, match=r"study_threshold_tuning.yaml is a study file \(a base scenario plus axes\)"):
        db.load_scenario(SCEN / "study_threshold_tuning.yaml")


def test_the_loaders_name_a_bad_path_or_option():
    for call, msg in ((lambda: db.load_vehicle(123), "path_or_name: expected a vehicle YAML file"),
                      (lambda: db.load_vehicle(None), "path_or_name: expected a vehicle YAML file"),
                      (lambda: db.load_vehicle("sedan", base=5), "base: expected a folder"),
                      (lambda: db.load_measurement(123), "path: expected the path of a measurement file"),
                      (lambda: db.load_measurement(None), "path: expected the path of a measurement file"),
                      (lambda: db.load_measurement(LOG, mapping=5), "mapping: expected a mapping file"),
                      (lambda: db.load_measurement(LOG, vehicle=5), "vehicle: expected a VehicleParams")):
        with pytest.raises(ArgumentError) as err:
            call()
        assert one_line(err).startswith(msg), str(err.value)


def test_compare_fit_and_explain_name_a_bad_argument_before_any_work():
    v = db.load_vehicle("sedan")
    for call, msg in ((lambda: db.compare(1, LOG), "vehicle: expected a VehicleParams"),
                      (lambda: db.compare(v, 2), "measurement: expected a Measurement"),
                      (lambda: db.compare(v, [LOG, None]), "measurement: expected a Measurement"),
                      (lambda: db.compare(v, LOG, baseline=3), "baseline: expected a VehicleParams"),
                      (lambda: db.fit(v, LOG, "izz"), "params: expected a list of names, e.g. ['izz'] (a str is "
                                                      "not split), got str 'izz'"),
                      (lambda: db.fit(v, LOG, [1]), "params: expected a list of names (str)"),
                      (lambda: db.fit(v, 1, ["izz"]), "measurement: expected a Measurement"),
                      (lambda: db.explain(v, 1), "measurement: expected a Measurement"),
                      (lambda: db.explain(v, LOG, candidates="steering_lag"), "candidates: expected a list of names"),
                      (lambda: db.explain(v, LOG, steps=0), "steps: expected an integer >= 1"),
                      (lambda: db.explain(v, LOG, steps=True), "steps: expected an integer >= 1")):
        with pytest.raises(ArgumentError) as err:
            call()
        assert one_line(err).startswith(msg), str(err.value)


def test_every_public_function_refuses_a_junk_argument_by_name():
    funcs = [n for n in db.__all__ if inspect.isfunction(getattr(db, n))]
    assert {"simulate", "load_scenario", "load_vehicle", "load_measurement", "compare", "fit", "explain"} <= set(funcs)
    for name in funcs:
        f = getattr(db, name)
        required = [p for p in inspect.signature(f).parameters.values()
                    if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        with pytest.raises(ArgumentError) as err:
            f(*[object()] * len(required))
        assert err.value.argument == required[0].name, (name, str(err.value))
        assert f.__name__ == name and f.__doc__  # still the documented function


def test_scenario_and_result_methods_name_a_bad_argument(sc):
    for call, msg in ((lambda: sc.replace(faults=1), "faults: expected a list of faults"),
                      (lambda: sc.replace(faults="none"), "faults: expected a list of faults"),
                      (lambda: sc.replace(thresholds=3), "thresholds: expected a mapping of sensor -> threshold"),
                      (lambda: sc.replace(poles=[1, 2]), "poles: expected a mapping"),
                      (lambda: sc.replace(maneuver="dlc"), "maneuver: expected a mapping")):
        with pytest.raises(ArgumentError) as err:
            call()
        assert one_line(err).startswith(msg), str(err.value)
    res = db.simulate(sc, 2)
    with pytest.raises(ArgumentError, match=r"^thresholds: expected a mapping"):
        res.reevaluate(thresholds=1)
    for i in (2, -3, "a", 1.0, True):
        with pytest.raises(ArgumentError, match=r"^i: expected the index of a run, 0 to 1, got "):
            res.run_signals(i)
    assert res.run_signals(-1)["time"] is res.t
