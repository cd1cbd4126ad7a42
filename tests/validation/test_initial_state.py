"""Each piece's initial state fitted over a window (issue 15, item 1).

Checked against the truth of simulated logs that start every way a real log
starts — from the project's own model (exact: the estimate must reproduce the
noise-free truth) and from the independent reference simulator of
``tests/refsim`` (compare of a clean log is at its noise floor from any start).
"""
import json
from pathlib import Path

import numpy as np
import pytest

from diagbench.validation.explain import noise_floor
from tests.refsim.logs import STARTS, make_log, write_csv
from tests.refsim.model import CARS, linear_equivalent_yaml
from vehicle_models.effects import effects_of
from vehicle_models.params import load_vehicle
from vehicle_models.initial_estimate import INITIAL_WINDOW, estimate_initial_state
from vehicle_models.response import simulate_models
from tests.paths import ROOT

DT = 0.01



def _log(vehicle, effects, cut=3.0, gain=1.0, seed=1):
    """Noise-free truth of ``effects`` cut ``cut`` s into a manoeuvre (every state moving at the cut)."""
    t = np.arange(0.0, 33.0, DT)
    steer = gain * (np.deg2rad(1.5) * np.sin(2 * np.pi * 0.4 * t) + np.deg2rad(1.0) * np.sin(2 * np.pi * 1.1 * t))
    speed = 25.0 + 2.0 * np.sin(0.1 * t)
    truth = simulate_models([(vehicle, effects_of(effects))], t, steer, speed)[0]
    k = int(round(cut / DT))
    return t[k:] - t[k], steer[k:], speed[k:], truth[k:]


def _nrmse(a, b):
    return np.sqrt(np.mean((a - b) ** 2, axis=0)) / np.std(b, axis=0)


@pytest.mark.parametrize("effects", [
    {},
    {"accel_lever_arm": {"x": 0.8}},
    {"sensor_delay": {"ay": 0.04, "yaw_rate": 0.0, "roll_rate": 0.0}, "steering_dead_time": {"dead_time": 0.06},
     "tire_relaxation": {"relaxation_length": 0.6}},
    {"steer_offset": {"offset": 0.005}, "steering_lag": {"time_constant": 0.05}},
])
def test_window_estimate_reproduces_a_start_mid_manoeuvre(sedan, effects):
    """Linear models, measurement chain included: the estimate is the truth up to the noise it averages."""
    t, steer, speed, truth = _log(sedan, effects)
    rng = np.random.default_rng(4)
    y = truth + rng.standard_normal(truth.shape) * [0.05, np.deg2rad(0.15), np.deg2rad(0.15)]
    got = {m: _nrmse(simulate_models([(sedan, effects_of(effects))], t, steer, speed, y=y, initial=m)[0], truth)
           for m in ("estimate", "steady", "zero")}
    assert np.all(got["estimate"] < 0.01), got
    # the old one-sample start and the start from rest leave a transient the window estimate does not
    assert np.max(got["zero"]) > 5 * np.max(got["estimate"]), got
    assert np.max(got["steady"]) > np.max(got["estimate"]), got


def test_nonlinear_start_is_refined_on_the_plant(sedan):
    """Tyre saturation: the linear estimate is far off at the limit; Gauss-Newton on the plant recovers the start."""
    effects = {"tire_saturation": {"friction": 0.9}}
    t, steer, speed, truth = _log(sedan, effects, gain=2.5)
    assert np.max(np.abs(truth[:, 0])) > 6.0  # at the limit
    y = truth + np.random.default_rng(5).standard_normal(truth.shape) * [0.05, np.deg2rad(0.15), np.deg2rad(0.15)]
    est = simulate_models([(sedan, effects_of(effects))], t, steer, speed, y=y)[0]
    assert np.all(_nrmse(est, truth) < 0.01), _nrmse(est, truth)


def test_exact_for_noise_free_data_of_the_model(sedan):
    """Least squares through the model's own free and forced response: exact for its own data."""
    t, steer, speed, truth = _log(sedan, {"accel_lever_arm": {"x": 0.5}})
    x = estimate_initial_state(sedan, effects_of({"accel_lever_arm": {"x": 0.5}}), t, steer, speed, truth)
    y = simulate_models([(sedan, effects_of({"accel_lever_arm": {"x": 0.5}}))], t, steer, speed, y=truth)[0]
    assert x.shape == (4,)
    assert np.max(np.abs(y - truth) / np.std(truth, axis=0)) < 1e-5


def test_bad_initial_is_named(sedan):
    from diagbench.core.errors import ArgumentError

    t, steer, speed, truth = _log(sedan, {})
    with pytest.raises(ArgumentError, match="initial"):
        simulate_models([(sedan, [])], t, steer, speed, y=truth, initial="rest")


@pytest.mark.slow
@pytest.mark.parametrize("start", STARTS)
def test_compare_of_a_clean_reference_log_is_at_its_noise_floor_from_any_start(tmp_path, start):
    """A log of the independent simulator with nothing hidden: compare at its noise floor, the start included."""
    import diagbench as db

    car = CARS["sedan"]
    log = make_log(car, excitation="random", start=start, hidden={}, duration=30.0, noise="low", seed=11)
    (tmp_path / "car.yaml").write_text(linear_equivalent_yaml(car), encoding="utf-8")
    csv = write_csv(log, tmp_path / "log.csv")
    r = db.compare(str(tmp_path / "car.yaml"), str(csv))
    y = r.inputs.y
    floor = noise_floor(y)
    for k in ("ay", "yaw_rate", "roll_rate"):
        nrmse = r.summary["signals"][k]["nrmse"]
        # the floor plus what the reference car's tanh tyres and two-track geometry add (a few per cent)
        assert nrmse < floor[k] + 0.05, (k, nrmse, floor[k])
        st = r.summary["startup"]["signals"][k]
        # no start-up transient: the first seconds are no worse than the rest (beyond noise)
        assert st["nrmse_start"] < st["nrmse_rest"] + 0.05, (k, st)
    assert r.summary["startup"]["initial"] == "estimate"
    assert r.summary["startup"]["window_s"] == INITIAL_WINDOW


def test_cli_initial_option_and_startup_section(tmp_path, capsys):
    from diagbench.cli.main import main

    car = CARS["sedan"]
    log = make_log(car, excitation="steps", start="step", hidden={}, duration=12.0, noise="low", seed=2)
    (tmp_path / "car.yaml").write_text(linear_equivalent_yaml(car), encoding="utf-8")
    csv = write_csv(log, tmp_path / "log.csv")
    res = {}
    for mode in ("estimate", "zero"):
        out = tmp_path / mode
        code = main(["compare", "--vehicle", str(tmp_path / "car.yaml"), "--data", str(csv), "--out", str(out),
                     "--initial", mode])
        assert code == 0, capsys.readouterr().err
        doc = json.loads((out / "compare.json").read_text())
        assert doc["startup"]["initial"] == mode
        assert "## Start-up" in (out / "report.md").read_text()
        res[mode] = doc["overall_nrmse"]
    # this log starts straight with all states 0: rest is right, and the estimate finds it
    assert res["estimate"] == pytest.approx(res["zero"], abs=0.01)
    with pytest.raises(SystemExit) as ex:
        main(["compare", "--vehicle", str(tmp_path / "car.yaml"), "--data", str(csv), "--out", str(tmp_path / "bad"),
              "--initial", "rest"])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and "--initial" in err and "rest" in err
    assert not (tmp_path / "bad").exists()
