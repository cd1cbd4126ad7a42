"""roll_bump_stop: the plant's roll balance against the analytic bump-stop balance, symmetry, no effect below."""
import numpy as np
import pytest

from vehicle_models.effects.chassis import roll_stop_balance
from vehicle_models.effects import EFFECTS, EffectChain, effects_of
from vehicle_models.integrate import run_plant
from vehicle_models.linear import linear_matrices
from vehicle_models.params import load_vehicle, vehicle_from_dict
from vehicle_models.plant import NonlinearPlant
from vehicle_models.response import simulate_model

SEDAN = load_vehicle("sedan")
STOP = {"roll_bump_stop": {"angle": 0.03, "stiffness": 3e5}}


def _steady(v, steer, vx=20.0, T=8.0, dt=0.002, kernel=None):
    t = np.arange(0.0, T, dt)
    plant = NonlinearPlant(v)
    steer = np.atleast_1d(np.asarray(steer, float))
    _, rec = run_plant(plant, t, np.full(t.size, vx), np.repeat(steer[:, None], t.size, axis=1),
                       signals=("ay", "roll", "roll_rate", "yaw_rate"), kernel=kernel)
    return rec


def test_schema_and_flags():
    cls = EFFECTS["roll_bump_stop"]
    assert cls.category == "physics" and cls.nonlinear and not cls.linear
    assert set(cls.params) == {"angle", "stiffness"}
    v = EffectChain(effects_of(STOP)).vehicle(SEDAN)
    assert (v.roll_stop_angle, v.roll_stop_stiffness) == (0.03, 3e5)
    assert (SEDAN.roll_stop_angle, SEDAN.roll_stop_stiffness) == (0.0, 0.0)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_steady_roll_is_the_bump_stop_balance(kernel):
    v = EffectChain(effects_of(STOP)).vehicle(SEDAN)
    rec = _steady(v, [0.08, -0.08, 0.006], kernel=kernel)
    ay, phi = rec["ay"][:, -1], rec["roll"][:, -1]
    assert abs(ay[0]) > 5.0 and abs(phi[0]) > 0.03 > abs(phi[2])  # beyond the stop, and one below it
    want = roll_stop_balance(v, ay, 0.03, 3e5)
    np.testing.assert_allclose(phi, want, rtol=1e-6)
    # the stop takes roll: less than the linear suspension's roll gradient at that a_y
    free = roll_stop_balance(v, ay, 0.03, 0.0)
    assert abs(phi[0]) < abs(free[0]) - 0.005
    # hand check of the balance beyond the stop: M_s h_s (a_y + g phi) = k_s phi + K_b (phi - phi_0)
    mh = v.sprung_mass * v.roll_arm
    assert mh * (ay[0] + 9.80665 * phi[0]) == pytest.approx(v.roll_stiffness * phi[0] + 3e5 * (phi[0] - 0.03),
                                                            rel=1e-6)


def test_symmetric():
    v = EffectChain(effects_of(STOP)).vehicle(SEDAN)
    rec = _steady(v, [0.08, -0.08], T=3.0)
    for k in ("ay", "roll", "roll_rate", "yaw_rate"):
        np.testing.assert_allclose(rec[k][0], -rec[k][1], rtol=0, atol=1e-12 * np.abs(rec[k][0]).max())


def test_no_effect_below_the_stop_angle():
    v = EffectChain(effects_of({"roll_bump_stop": {"angle": 0.05, "stiffness": 5e5}})).vehicle(SEDAN)
    a, b = _steady(v, [0.01, -0.012], T=3.0), _steady(SEDAN, [0.01, -0.012], T=3.0)
    assert np.abs(a["roll"]).max() < 0.05
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def _roll(v, t, steer, speed, effects):
    chain = EffectChain(effects_of(effects))
    _, rec = run_plant(NonlinearPlant(chain.vehicle(v)), t, speed, chain.steer_series(steer, t[1] - t[0])[None],
                       signals=("roll",))
    return rec["roll"][0]


def test_limit_step_steer_roll_rate_falls():
    """A limit step steer through the validation model: the stop caps the roll and changes the roll rate."""
    dt = 0.01
    t = np.arange(0.0, 4.0, dt)
    steer = np.where(t > 0.5, 0.12, 0.0)
    speed = np.full(t.size, 22.0)
    sat = {"tire_saturation": {"friction": 1.0}}
    plain = simulate_model(SEDAN, t, steer, speed, effects_of(sat))
    stop = simulate_model(SEDAN, t, steer, speed, effects_of({**sat, **STOP}))
    assert np.abs(plain["ay"]).max() > 7.5
    # the model's roll, and the roll rate once the stop is reached, differ from the linear suspension's
    roll_p, roll_s = _roll(SEDAN, t, steer, speed, sat), _roll(SEDAN, t, steer, speed, {**sat, **STOP})
    assert np.abs(roll_s).max() < 0.85 * np.abs(roll_p).max()
    engaged = np.abs(roll_s) > 0.03
    assert engaged.any()
    d = np.abs(stop["roll_rate"] - plain["roll_rate"])
    assert d.max() > 0.2 * np.abs(plain["roll_rate"]).max()
    assert d[t < t[np.argmax(engaged)]].max() < 1e-12
    np.testing.assert_array_equal(stop["yaw_rate"][t < 0.5], plain["yaw_rate"][t < 0.5])


def test_vehicle_file_round_trip():
    d = SEDAN.to_dict()
    d["effects"] = {"roll_bump_stop": {"angle": "3 deg", "stiffness": "200 kN m/rad"}}
    v = vehicle_from_dict(d)
    assert v.effects["roll_bump_stop"] == {"angle": pytest.approx(np.deg2rad(3)), "stiffness": pytest.approx(2e5)}
    assert vehicle_from_dict(v.to_dict()).effects == v.effects
    assert "roll_stop_angle" not in v.to_dict()


def test_validation_plant_keeps_linear_tyres_without_tire_saturation():
    """A chain that needs the plant only for the stop keeps the linear tyres (no saturation for free)."""
    assert EffectChain(effects_of(STOP)).model_vehicle(SEDAN).linear_tyres
    assert not EffectChain(effects_of({**STOP, "tire_saturation": {"friction": 0.9}})).model_vehicle(SEDAN).linear_tyres
    assert not EffectChain(effects_of(STOP)).vehicle(SEDAN).linear_tyres  # a scenario's car: Magic Formula tyres
    v = EffectChain(effects_of(STOP)).model_vehicle(SEDAN)
    plant = NonlinearPlant(v)
    A, B, _, _ = linear_matrices(SEDAN, 25.0)
    h = 1e-6
    J = np.stack([(plant.derivatives(0.0, np.eye(7)[i][None] * h, np.array([[0.0, 25.0]]))[0, :4]
                   - plant.derivatives(0.0, -np.eye(7)[i][None] * h, np.array([[0.0, 25.0]]))[0, :4]) / (2 * h)
                  for i in range(4)], axis=1)
    np.testing.assert_allclose(J, A, rtol=0, atol=1e-6 * np.abs(A).max())
    # the tyres stay linear at the limit: a_y follows the steer instead of saturating near mu g
    for kernel in ("numpy", "numba"):
        lin = _steady(v, [0.1, 0.2], T=4.0, kernel=kernel)["ay"][:, -1]
        assert lin[1] == pytest.approx(2 * lin[0], rel=0.05) and lin[1] > 12.0
    mf = _steady(EffectChain(effects_of(STOP)).vehicle(SEDAN), [0.2], T=4.0)["ay"][0, -1]
    assert mf < 10.5
