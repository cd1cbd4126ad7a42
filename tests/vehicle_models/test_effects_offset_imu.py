"""steer_offset and imu_misalignment: physics, the linear (observer) forms, the vehicle file."""
import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from diagbench.core.signals import G
from vehicle_models.effects.sensors import mount_rotation
from vehicle_models.effects import EFFECTS, EffectChain, augmented_matrices, effects_of, make_effect
from vehicle_models.linear import steady_state_yaw_gain
from vehicle_models.params import load_vehicle, vehicle_from_dict
from vehicle_models.response import simulate_model

SEDAN = load_vehicle("sedan")
DT = 0.01
OFFSET = 0.01  # rad road wheel (0.57 deg)


def _log(T=1500, seed=0):
    t = np.arange(T) * DT
    ph = np.random.default_rng(seed).uniform(0, 6, 2)
    steer = 0.02 * (np.sin(2 * np.pi * 0.4 * t + ph[0]) + 0.5 * np.sin(2 * np.pi * 1.3 * t + ph[1]))
    speed = 22.0 + 3.0 * np.sin(2 * np.pi * 0.05 * t)
    return t, steer, speed


# ------------------------------------------------------------------ steer_offset
def test_steer_offset_schema_and_category():
    cls = EFFECTS["steer_offset"]
    assert cls.category == "sensor" and set(cls.params) == {"offset"}
    spec = cls.params["offset"]
    assert spec.lower == pytest.approx(-np.deg2rad(2.0), rel=0.01) and spec.upper == -spec.lower
    # a value given in deg (road wheel) is read as such; a steering-wheel offset is divided by the ratio
    e = make_effect("steer_offset", {"offset": "0.5 deg"})
    assert e.values["offset"] == pytest.approx(np.deg2rad(0.5))


def test_steer_offset_series_and_stream_subtract_it():
    chain = EffectChain(effects_of({"steer_offset": {"offset": OFFSET}, "steering_dead_time": {"dead_time": 0.03},
                                    "steering_lag": {"time_constant": 0.05}}))
    assert chain.steer_offset == OFFSET
    assert [e.name for e in chain.vehicle_part()] == ["steering_dead_time", "steering_lag", "steer_offset"]
    plain = EffectChain(effects_of({"steering_dead_time": {"dead_time": 0.03}, "steering_lag": {"time_constant": 0.05}}))
    _, steer, _ = _log(400)
    np.testing.assert_allclose(chain.steer_series(steer + OFFSET, DT), plain.steer_series(steer, DT), atol=1e-15)
    path = chain.steer_stream(DT, 1)
    stream = np.array([path.step(s)[0] for s in steer + OFFSET])
    np.testing.assert_allclose(stream, chain.steer_series(steer + OFFSET, DT), atol=1e-15)
    assert augmented_matrices(SEDAN, 25.0, chain.effects).input_offset == OFFSET


def test_steer_offset_on_the_nonlinear_path_is_the_clean_model():
    """A log made with the offset, modelled with the effect == the model on the clean steer (to 1e-12)."""
    t, steer, speed = _log()
    sat = {"tire_saturation": {"friction": 0.9}}
    with_fx = simulate_model(SEDAN, t, steer + OFFSET, speed,
                             effects_of({**sat, "steer_offset": {"offset": OFFSET}}))
    clean = simulate_model(SEDAN, t, steer, speed, effects_of(sat))
    for k in clean:
        np.testing.assert_allclose(with_fx[k], clean[k], rtol=0, atol=1e-12 * np.abs(clean[k]).max())
    blind = simulate_model(SEDAN, t, steer + OFFSET, speed, effects_of(sat))
    assert np.abs(blind["yaw_rate"] - clean["yaw_rate"]).max() > 0.02  # the offset is not small


def test_steer_offset_on_the_linear_path_is_the_clean_model():
    t, steer, speed = _log()
    with_fx = simulate_model(SEDAN, t, steer + OFFSET, speed, effects_of({"steer_offset": {"offset": OFFSET}}))
    clean = simulate_model(SEDAN, t, steer, speed, [])
    for k in clean:
        np.testing.assert_allclose(with_fx[k], clean[k], rtol=0, atol=1e-12 * np.abs(clean[k]).max())


def test_steer_offset_linear_form_is_the_clean_model():
    """The observer model driven by delta_meas - input_offset (exact ZOH) == the plain model on the clean steer."""
    m = augmented_matrices(SEDAN, 25.0, effects_of({"steer_offset": {"offset": OFFSET}}))
    k = m.A.shape[0]
    E = expm(np.block([[m.A, m.B], [np.zeros((1, k + 1))]]) * DT)
    Ad, Bd = E[:k, :k], E[:k, k:]
    _, steer, _ = _log(600)

    def run(u):
        x, out = np.zeros(k), []
        for uk in u:
            out.append(m.C @ x + m.D[:, 0] * uk + m.offset)
            x = Ad @ x + Bd[:, 0] * uk
        return np.array(out)

    np.testing.assert_allclose(run(steer + OFFSET - m.input_offset), run(steer), atol=1e-15)


def test_steer_offset_steady_state_yaw_bias_is_gain_times_offset():
    v = SEDAN.replace(roll_steer_rear=0.0, camber_thrust_front=0.0)  # the textbook gain v/(L + K v^2) is exact
    vx = 25.0
    gain = steady_state_yaw_gain(v, vx)
    m = augmented_matrices(v, vx, effects_of({"steer_offset": {"offset": OFFSET}}))
    dc = m.D[:, 0] - m.C @ np.linalg.solve(m.A, m.B[:, 0])  # steady-state gains of the outputs
    np.testing.assert_allclose(dc[1] * (0.0 - m.input_offset), -gain * OFFSET, rtol=1e-10)
    # the plant (nonlinear path), straight-ahead measured steer: the yaw rate settles at -gain * offset
    t = np.arange(1500) * DT
    off = 0.002  # small: the plant is linear here
    y = simulate_model(v, t, np.zeros(t.size), np.full(t.size, vx),
                       effects_of({"tire_saturation": {"friction": 1.0}, "steer_offset": {"offset": off}}))
    assert y["yaw_rate"][-1] == pytest.approx(-gain * off, rel=2e-3)
    assert y["ay"][-1] == pytest.approx(-gain * off * vx, rel=2e-3)


def test_steer_offset_vehicle_file_round_trip():
    d = SEDAN.to_dict()
    d["effects"] = {"steer_offset": {"offset": 0.01}}
    v = vehicle_from_dict(d)
    assert v.effects == {"steer_offset": {"offset": 0.01}}
    assert vehicle_from_dict(v.to_dict()).effects == v.effects
    assert EffectChain.of(v).steer_offset == 0.01


# ------------------------------------------------------------------ imu_misalignment
ANGLES = [(0.05, 0.0, 0.0), (0.0, 0.04, 0.0), (0.0, 0.0, -0.06), (0.1, -0.07, 0.15), (-0.17, 0.17, -0.17)]


def _signals(n=50, seed=1):
    rng = np.random.default_rng(seed)
    return {"ay": rng.normal(0, 4, n), "yaw_rate": rng.normal(0, 0.3, n), "roll_rate": rng.normal(0, 0.1, n),
            "roll": rng.normal(0, 0.03, n), "yaw_acc": rng.normal(0, 1, n), "roll_acc": rng.normal(0, 1, n),
            "ax": rng.normal(0, 3, n), "speed": np.full(n, 20.0)}


@pytest.mark.parametrize("angles", ANGLES)
def test_mount_rotation_is_scipys_zyx(angles):
    np.testing.assert_allclose(mount_rotation(*angles), Rotation.from_euler("ZYX", angles).as_matrix(), atol=1e-15)


@pytest.mark.parametrize("roll_gravity", [False, True])
@pytest.mark.parametrize("angles", ANGLES)
def test_imu_misalignment_is_the_rotated_specific_force_and_rate(angles, roll_gravity):
    """Independent computation: the body-frame vectors rotated into the sensor frame by scipy."""
    yaw, pitch, roll = angles
    fx = {"imu_misalignment": {"yaw": yaw, "pitch": pitch, "roll": roll}}
    if roll_gravity:
        fx["roll_gravity"] = {}
    sig = _signals()
    out = EffectChain(effects_of(fx)).sensor_signals(sig)
    phi = sig["roll"]
    # specific force at the accelerometer in the (rolled) body frame: a - g, gravity (0, 0, -g) in the world
    if roll_gravity:
        f_body = np.stack([sig["ax"], sig["ay"] + G * np.sin(phi), G * np.cos(phi)], axis=-1)
    else:  # the model's accelerometer does not see the body roll: level body
        f_body = np.stack([sig["ax"], sig["ay"], np.full(phi.size, G)], axis=-1)
    w_body = np.stack([sig["roll_rate"], np.zeros(phi.size), sig["yaw_rate"]], axis=-1)
    rot = Rotation.from_euler("ZYX", [yaw, pitch, roll])  # sensor -> body
    f_s, w_s = rot.inv().apply(f_body), rot.inv().apply(w_body)
    np.testing.assert_allclose(out["ay"], f_s[:, 1], atol=1e-12)
    np.testing.assert_allclose(out["roll_rate"], w_s[:, 0], atol=1e-14)
    np.testing.assert_allclose(out["yaw_rate"], w_s[:, 2], atol=1e-14)


def test_imu_misalignment_small_angle_signs():
    a = 0.01
    base = _signals()
    for angles, want in [((a, 0, 0), {"ay": base["ay"] - a * base["ax"]}),
                         ((0, 0, a), {"ay": base["ay"] + a * G}),
                         ((0, a, 0), {"yaw_rate": base["yaw_rate"] + a * base["roll_rate"],
                                      "roll_rate": base["roll_rate"] - a * base["yaw_rate"]})]:
        out = EffectChain(effects_of({"imu_misalignment": dict(zip(("yaw", "pitch", "roll"), angles))})) \
            .sensor_signals(base)
        for k, v in want.items():
            np.testing.assert_allclose(out[k], v, atol=2e-4 * np.abs(v).max())


@pytest.mark.parametrize("angles", ANGLES)
def test_imu_misalignment_observer_rows_equal_the_signals_at_constant_speed(angles):
    """Linear form: the rotated output rows and offset reproduce nonlinear_output with a_x = 0."""
    fx = effects_of({"imu_misalignment": dict(zip(("yaw", "pitch", "roll"), angles)),
                     "sensor_bias": {"ay": 0.2, "yaw_rate": 0.01, "roll_rate": -0.01}, "roll_gravity": {}})
    m0 = augmented_matrices(SEDAN, 25.0, [])
    m = augmented_matrices(SEDAN, 25.0, fx)
    rng = np.random.default_rng(3)
    x, u = rng.normal(0, 0.05, (40, 4)), rng.normal(0, 0.02, 40)
    y0 = x @ m0.C.T + u[:, None] * m0.D[:, 0]
    xd = x @ m0.A.T + u[:, None] * m0.B[:, 0]
    sig = {"ay": y0[:, 0], "yaw_rate": y0[:, 1], "roll_rate": y0[:, 2], "roll": x[:, 3], "yaw_acc": xd[:, 1],
           "roll_acc": xd[:, 2], "ax": np.zeros(40)}
    out = EffectChain(fx).sensor_signals(sig)
    lin = x @ m.C.T + u[:, None] * m.D[:, 0] + m.offset
    # roll_gravity is linear in the observers (g phi, and g for g cos phi): compare to first order in phi
    np.testing.assert_allclose(lin[:, 0], out["ay"], atol=G * 0.5 * np.max(x[:, 3] ** 2) * 1.01 + 1e-12)
    np.testing.assert_allclose(lin[:, 1], out["yaw_rate"], atol=1e-14)
    np.testing.assert_allclose(lin[:, 2], out["roll_rate"], atol=1e-14)


def test_imu_misalignment_vehicle_file_round_trip():
    d = SEDAN.to_dict()
    d["effects"] = {"imu_misalignment": {"yaw": "2 deg", "roll": "-1 deg"}}
    v = vehicle_from_dict(d)
    assert v.effects["imu_misalignment"] == {"yaw": pytest.approx(np.deg2rad(2)), "pitch": 0.0,
                                             "roll": pytest.approx(np.deg2rad(-1))}
    assert vehicle_from_dict(v.to_dict()).effects == v.effects
    for p in ("yaw", "pitch", "roll"):
        spec = EFFECTS["imu_misalignment"].params[p]
        assert spec.upper == pytest.approx(np.deg2rad(10), rel=1e-3) and spec.lower == -spec.upper
    assert dataclasses.replace(SEDAN).effects == {}
