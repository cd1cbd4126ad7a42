"""`run` honours the vehicle file's effects: in the plant, the sensors and the observers."""
import numpy as np
import pytest
import yaml

from diagbench.diagnosis.residuals import SENSORS, ThresholdEvaluator
from diagbench.simulation.scenario import load_scenario
from diagbench.simulation.pipeline import simulate
from observers.bank import ObserverBank
from vehicle_models.params import G, shipped_vehicles

EFFECTS = {"steering_dead_time": {"dead_time": 0.05}, "accel_lever_arm": {"x": 0.8}, "roll_gravity": {}}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    d = tmp_path_factory.mktemp("fx")
    v = yaml.safe_load(shipped_vehicles()["sedan"].read_text())
    v["effects"] = EFFECTS
    (d / "car.yaml").write_text(yaml.safe_dump(v))
    (d / "s.yaml").write_text(yaml.safe_dump({
        "name": "fx", "vehicle": "car.yaml", "seed": 3, "duration": "8 s",
        "maneuver": {"kind": "double_lane_change", "speed": "70 km/h"},
        "sensors": {k: {"noise_std": 0.0, "resolution": 0.0} for k in SENSORS}}))
    sc = load_scenario(d / "s.yaml")
    return sc, simulate(sc, 1)


def test_sensor_sees_lever_arm_and_roll(result):
    sc, r = result
    # the accelerometer reads the CG value + x * yaw acceleration + g sin(roll) (noise switched off)
    yaw_acc = np.gradient(r.true["yaw_rate"][0], r.t)
    expected = r.true["ay"][0] + 0.8 * yaw_acc + G * np.sin(r.true["roll"][0])
    err = r.measured["ay"][0] - expected
    assert np.abs(err).max() < 0.05 * np.abs(r.true["ay"][0]).max()
    assert np.abs(r.measured["ay"][0] - r.true["ay"][0]).max() > 0.1  # and that is not the CG value


def test_dead_time_delays_the_vehicle(result):
    sc, r = result
    steer, yaw = r.steer[0], r.true["yaw_rate"][0]
    first_steer = r.t[np.argmax(np.abs(steer) > 1e-4)]
    first_yaw = r.t[np.argmax(np.abs(yaw) > 1e-5)]
    assert first_yaw - first_steer >= 0.05 - 0.011


def test_observers_with_the_effects_have_smaller_residuals(result):
    sc, r = result
    y = np.stack([r.measured[s] for s in SENSORS], axis=-1)
    rng = (float(r.speed.min()), float(r.speed.max()))
    plain = ObserverBank(sc.vehicle, None, 0.01, speed_range=rng, effects={}).run(y, r.steer, r.speed)
    ev = ThresholdEvaluator(sc.diagnosis.thresholds)
    with_fx = max(v.max() for v in r.residuals.margin().values())
    without = max(v.max() for v in ev.evaluate(y, plain).margin().values())
    assert with_fx < 0.7 * without, (with_fx, without)
