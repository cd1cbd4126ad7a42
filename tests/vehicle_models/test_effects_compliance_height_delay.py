"""The effects real logs need: steering_compliance, accel_height, sensor_delay — physics, observers and `run`."""
import dataclasses

import numpy as np
import pytest
import yaml

from diagbench.core.signals import SENSORS
from vehicle_models.effects import EffectChain, augmented_matrices, effects_of
from vehicle_models.linear import body_matrices, linear_matrices, linear_model
from vehicle_models.params import load_vehicle, shipped_vehicles
from vehicle_models.plant import NonlinearPlant

SEDAN = load_vehicle("sedan")
KC = 3e-6  # rad/N: 0.17 deg/kN, a typical passenger-car steering compliance


def _jacobian(f, x, u, h=1e-6):
    cols = []
    for i in range(x.size + 1):
        d = np.zeros(x.size + 1)
        d[i] = h
        xp, up = x + d[:-1], u.copy()
        up[0, 0] += d[-1]
        xm, um = x - d[:-1], u.copy()
        um[0, 0] -= d[-1]
        cols.append((f(xp[None], up) - f(xm[None], um)) / (2 * h))
    return np.stack(cols, axis=1)


def test_compliance_is_a_front_stiffness_of_c_over_one_plus_kc():
    """Independent form: F = C (delta - kc F - ...) gives C_eff = C / (1 + kc C)."""
    v = EffectChain(effects_of({"steering_compliance": {"compliance": KC}})).vehicle(SEDAN)
    cf = SEDAN.cornering_stiffness_front
    eff = SEDAN.replace(cornering_stiffness_front=cf / (1 + KC * cf),
                        camber_thrust_front=SEDAN.camber_thrust_front / (1 + KC * cf))
    np.testing.assert_allclose(body_matrices(v, 25.0)[0], linear_matrices(eff, 25.0)[0], rtol=1e-10, atol=1e-9)
    # the car understeers more: the steady-state yaw gain falls
    assert linear_model(v, 25.0).steady_state()["out_yaw_rate"] < linear_model(SEDAN, 25.0).steady_state()[
        "out_yaw_rate"]


def test_plant_with_compliance_linearises_to_the_linear_model():
    v = EffectChain(effects_of({"steering_compliance": {"compliance": KC}})).vehicle(SEDAN)
    plant = NonlinearPlant(v)
    A, B, _, _ = linear_matrices(v, 25.0)
    x = np.zeros(7)
    u = np.array([[0.0, 25.0]])
    J = _jacobian(lambda xx, uu: plant.derivatives(0.0, xx, uu)[0, :4], x, u)
    np.testing.assert_allclose(J[:, :4], A, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(J[:, 7], B[:, 0], rtol=1e-6)


def test_plant_compliance_solves_the_steer_loss_at_the_limit():
    """At a large steer the tyre sees delta_kin - kc F_yf(tyre slip): check the solved slip satisfies it."""
    v = EffectChain(effects_of({"steering_compliance": {"compliance": KC}})).vehicle(SEDAN)
    plant = NonlinearPlant(v)
    x = np.array([[0.5, 0.3, 0.0, 0.02, 0, 0, 0]])
    u = np.array([[0.08, 20.0]])
    out = plant.outputs(0.0, x, u)
    free = NonlinearPlant(SEDAN).outputs(0.0, x, u)
    kin = free["slip_front"][0]  # without compliance the tyre sees the kinematic slip
    assert out["slip_front"][0] == pytest.approx(kin - KC * out["force_front"][0], rel=2e-3)


def test_accel_height_sign_and_linear_form():
    """A point z above the roll axis: a = p_dot x r, with p_dot along +x and r = (0, 0, z): a_y = -z p_dot."""
    z, p_dot = 0.4, 2.0
    sig = {k: np.zeros(1) for k in ("ay", "yaw_rate", "roll_rate", "roll", "yaw_acc")}
    sig["roll_acc"] = np.array([p_dot])
    out = EffectChain(effects_of({"accel_height": {"z": z}})).sensor_signals(sig)
    assert out["ay"][0] == pytest.approx(np.cross([p_dot, 0, 0], [0, 0, z])[1])
    m = augmented_matrices(SEDAN, 20.0, effects_of({"accel_height": {"z": z}}))
    A, B, C, D = linear_matrices(SEDAN, 20.0)
    np.testing.assert_allclose(m.C[0], C[0] - z * A[2])
    np.testing.assert_allclose(m.D[0], D[0] - z * B[2])


def test_sensor_delay_shifts_only_that_sensor_and_refuses_negative_in_run():
    chain = EffectChain(effects_of({"sensor_delay": {"ay": 0.04, "yaw_rate": 0.0, "roll_rate": 0.0}}))
    t = np.arange(200) * 0.01
    sig = {k: np.sin(3 * t + i) for i, k in enumerate(("ay", "yaw_rate", "roll_rate", "roll", "yaw_acc", "roll_acc"))}
    out = chain.sensor_signals(sig, dt=0.01)
    np.testing.assert_allclose(out["ay"][4:], sig["ay"][:-4], atol=1e-12)
    np.testing.assert_array_equal(out["yaw_rate"], sig["yaw_rate"])
    neg = EffectChain(effects_of({"sensor_delay": {"ay": -0.02, "yaw_rate": 0.0, "roll_rate": 0.0}}))
    with pytest.raises(Exception, match="negative latency"):
        neg.sensor_signals(sig, dt=0.01, causal=True)


def test_observer_model_of_a_late_sensor():
    """Padé state on the late sensor's row: DC unchanged, and it is observable from that sensor only."""
    eff = effects_of({"sensor_delay": {"ay": 0.04, "yaw_rate": 0.0, "roll_rate": 0.0}})
    m = augmented_matrices(SEDAN, 25.0, eff, pade=True)
    A, B, C, D = linear_matrices(SEDAN, 25.0)
    assert m.states[-1] == "ay_delay_pade_state" and m.output_states == {"ay": 4}
    dc = C @ -np.linalg.solve(A, B[:, 0]) + D[:, 0]
    np.testing.assert_allclose(m.C @ -np.linalg.solve(m.A, m.B[:, 0]) + m.D[:, 0], dc, rtol=1e-9, atol=1e-12)
    from observers.bank import ObserverBank

    bank = ObserverBank(SEDAN, None, 0.01, speed_range=(20, 30), effects=eff)
    for s, obs in bank.observers.items():
        rho = np.abs(np.linalg.eigvals(obs.error_matrix(np.array([25.0]))[0])).max()
        assert rho < 1.0, s
        if s != "ay":  # the other observers leave the a_y delay state alone: zero gain there
            assert np.all(obs.L[:, 4] == 0.0)


@pytest.fixture(scope="module")
def late_run(tmp_path_factory):
    from diagbench.simulation.scenario import load_scenario
    from diagbench.simulation.pipeline import simulate

    d = tmp_path_factory.mktemp("late")
    v = yaml.safe_load(shipped_vehicles()["sedan"].read_text())
    v["effects"] = {"sensor_delay": {"ay": 0.05}}
    (d / "car.yaml").write_text(yaml.safe_dump(v))
    (d / "s.yaml").write_text(yaml.safe_dump({
        "name": "late", "vehicle": "car.yaml", "seed": 1, "duration": "8 s",
        "maneuver": {"kind": "double_lane_change", "speed": "70 km/h"},
        "sensors": {k: {"noise_std": 0.0, "resolution": 0.0} for k in SENSORS}}))
    sc = load_scenario(d / "s.yaml")
    return sc, simulate(sc, 1)


def test_run_delays_the_late_sensor_and_its_observers_know_it(late_run):
    from observers.bank import ObserverBank
    from diagbench.diagnosis.residuals import ThresholdEvaluator

    sc, r = late_run
    k = 5  # 50 ms at the 100 Hz ECU
    np.testing.assert_allclose(r.measured["ay"][0, k:], r.true["ay"][0, :-k], atol=1e-9)
    np.testing.assert_allclose(r.measured["yaw_rate"][0], r.true["yaw_rate"][0], atol=1e-9)
    y = np.stack([r.measured[s] for s in SENSORS], axis=-1)
    rng = (float(r.speed.min()), float(r.speed.max()))
    unaware = ObserverBank(sc.vehicle, None, 0.01, speed_range=rng, effects={}).run(y, r.steer, r.speed)
    ev = ThresholdEvaluator(sc.diagnosis.thresholds)
    aware = max(v.max() for k_, v in r.residuals.margin().items() if k_.startswith("L"))
    blind = max(v.max() for k_, v in ev.evaluate(y, unaware).margin().items() if k_.startswith("L"))
    assert aware < 0.8 * blind, (aware, blind)


def test_vehicle_file_round_trip_of_the_new_effects():
    d = SEDAN.to_dict()
    d["effects"] = {"steering_compliance": {"compliance": "0.2 deg/kN"}, "accel_height": {"z": "30 cm"},
                    "sensor_delay": {"ay": "40 ms"}}
    from vehicle_models.params import vehicle_from_dict

    v = vehicle_from_dict(d)
    assert v.effects["steering_compliance"]["compliance"] == pytest.approx(np.deg2rad(0.2) / 1000)
    assert v.effects["sensor_delay"] == {"ay": pytest.approx(0.04), "yaw_rate": 0.0, "roll_rate": 0.0}
    assert vehicle_from_dict(v.to_dict()).effects == v.effects
    assert dataclasses.replace(SEDAN).steering.compliance == 0.0
