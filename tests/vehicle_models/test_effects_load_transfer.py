"""longitudinal_load_transfer: the plant's wheel loads and linearisation under a_x against the analytic forms."""
import dataclasses

import numpy as np
import pytest

from diagbench.core.signals import G
from vehicle_models.effects.chassis import axle_stiffness_scale
from vehicle_models.effects import EFFECTS, EffectChain, effects_of
from vehicle_models.integrate import run_plant
from vehicle_models.linear import linear_matrices
from vehicle_models.params import load_vehicle, vehicle_from_dict
from vehicle_models.plant import NonlinearPlant
from vehicle_models.response import simulate_model

SEDAN = load_vehicle("sedan")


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


def _equivalent(v, ax, gain):
    """The vehicle whose linear model is the plant's at a_x: stiffnesses (and camber thrust) at the moved loads."""
    sf, sr = axle_stiffness_scale(v, ax, gain)
    return v.replace(cornering_stiffness_front=v.cornering_stiffness_front * sf,
                     cornering_stiffness_rear=v.cornering_stiffness_rear * sr,
                     camber_thrust_front=v.camber_thrust_front * sf)


def test_schema_and_flags():
    cls = EFFECTS["longitudinal_load_transfer"]
    assert cls.category == "physics" and cls.nonlinear and not cls.linear and set(cls.params) == {"gain"}
    assert EffectChain(effects_of({"longitudinal_load_transfer": {"gain": 0.8}})).vehicle(SEDAN).pitch_transfer == 0.8


@pytest.mark.parametrize("ax", [-6.0, -2.0, 3.0])
def test_wheel_loads_move_front_when_braking(ax):
    gain = 1.0
    v = EffectChain(effects_of({"longitudinal_load_transfer": {"gain": gain}})).vehicle(SEDAN)
    out = NonlinearPlant(v).outputs(0.0, np.zeros((1, 7)), np.array([[0.0, 20.0, ax]]))
    front = out["fz_front_left"][0] + out["fz_front_right"][0]
    rear = out["fz_rear_left"][0] + out["fz_rear_right"][0]
    L = v.wheelbase
    dfz = v.mass * ax * v.cg_height / L
    assert front == pytest.approx(v.mass * G * v.lr / L - dfz, rel=1e-12)
    assert rear == pytest.approx(v.mass * G * v.lf / L + dfz, rel=1e-12)
    assert (front > v.mass * G * v.lr / L) == (ax < 0)  # braking loads the front


@pytest.mark.parametrize("ax,gain", [(-5.0, 1.0), (-3.0, 1.7), (2.5, 1.0), (0.0, 1.0)])
def test_plant_linearises_to_the_scheduled_stiffnesses(ax, gain):
    """Jacobian at straight running under a_x == linear model with C(a_x) = C r (1 - eps (r - 1))."""
    v = EffectChain(effects_of({"longitudinal_load_transfer": {"gain": gain}})).vehicle(SEDAN)
    plant = NonlinearPlant(v)
    vx = 25.0
    A, B, _, _ = linear_matrices(_equivalent(SEDAN, ax, gain), vx)
    J = _jacobian(lambda xx, uu: plant.derivatives(0.0, xx, uu)[0, :4], np.zeros(7), np.array([[0.0, vx, ax]]))
    np.testing.assert_allclose(J[:, :4], A, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(J[:, 7], B[:, 0], rtol=1e-6)
    # first order: C_f (1 - (1 - eps) gain a_x h / (g l_r))
    sf, sr = axle_stiffness_scale(SEDAN, ax, gain)
    eps = SEDAN.tyres.stiffness_load_sensitivity
    assert sf == pytest.approx(1 - (1 - eps) * gain * ax * SEDAN.cg_height / (G * SEDAN.lr), abs=0.02)
    assert (sf > 1) == (ax < 0) or ax == 0


def test_braking_makes_the_car_more_oversteering():
    """Quasi-steady yaw gain under braking: higher than at constant speed (front grips more, rear less)."""
    v = EffectChain(effects_of({"longitudinal_load_transfer": {"gain": 1.0}})).vehicle(SEDAN)
    vx = 25.0
    ss = []
    for ax in (0.0, -4.0):
        A, B, C, D = linear_matrices(_equivalent(SEDAN, ax, 1.0), vx)
        ss.append((D - C @ np.linalg.solve(A, B))[1, 0])
    assert ss[1] > 1.05 * ss[0]


def test_no_effect_at_constant_speed_and_without_the_effect():
    t = np.arange(0.0, 3.0, 0.002)
    steer = 0.02 * np.sin(2 * np.pi * 0.5 * t)[None]
    with_fx = EffectChain(effects_of({"longitudinal_load_transfer": {"gain": 1.0}})).vehicle(SEDAN)
    a = run_plant(NonlinearPlant(with_fx), t, np.full(t.size, 25.0), steer)[1]
    b = run_plant(NonlinearPlant(SEDAN), t, np.full(t.size, 25.0), steer)[1]
    for k in ("ay", "yaw_rate", "roll_rate"):
        np.testing.assert_array_equal(a[k], b[k])
    # braking without the effect: the numbers of the plant before the effect existed (a_x enters nowhere)
    speed = 25.0 - 4.0 * t
    c = run_plant(NonlinearPlant(SEDAN), t, speed, steer)[1]
    d = run_plant(NonlinearPlant(SEDAN), t, speed, steer, accel=np.zeros(t.size))[1]
    for k in ("ay", "yaw_rate", "roll_rate"):
        np.testing.assert_array_equal(c[k], d[k])


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_braking_in_a_turn_on_the_plant(kernel):
    """Braking in a steady turn: the effect raises the yaw rate (the rear loses stiffness) on both loops."""
    dt = 0.002
    t = np.arange(0.0, 6.0, dt)
    speed = np.where(t < 2.0, 25.0, 25.0 - 5.0 * (t - 2.0))
    steer = np.full((1, t.size), 0.02)
    accel = np.where(t < 2.0, 0.0, -5.0)
    v = EffectChain(effects_of({"longitudinal_load_transfer": {"gain": 1.0}})).vehicle(SEDAN)
    a = run_plant(NonlinearPlant(v), t, speed, steer, kernel=kernel, accel=accel)[1]
    b = run_plant(NonlinearPlant(SEDAN), t, speed, steer, kernel=kernel, accel=accel)[1]
    before, after = t < 2.0, t > 3.0
    np.testing.assert_array_equal(a["yaw_rate"][0, before], b["yaw_rate"][0, before])
    assert np.all(a["yaw_rate"][0, after] > b["yaw_rate"][0, after])
    # the default a_x of run_plant is the speed's derivative
    c = run_plant(NonlinearPlant(v), t, speed, steer, kernel=kernel)[1]
    late = t > 2.5  # (the central difference smooths the corner of the speed at 2 s over one step)
    np.testing.assert_allclose(c["yaw_rate"][0, late], a["yaw_rate"][0, late], rtol=0,
                               atol=2e-4 * np.abs(a["yaw_rate"]).max())


def test_validation_model_uses_the_speed_series():
    """simulate_model (nonlinear path): a_x from the measured speed reaches the plant."""
    dt = 0.01
    t = np.arange(0.0, 6.0, dt)
    speed = np.where(t < 2.0, 25.0, 25.0 - 4.0 * (t - 2.0))
    steer = np.full(t.size, 0.02)
    sat = {"tire_saturation": {"friction": 1.0}}
    a = simulate_model(SEDAN, t, steer, speed, effects_of({**sat, "longitudinal_load_transfer": {"gain": 1.0}}))
    b = simulate_model(SEDAN, t, steer, speed, effects_of(sat))
    assert np.all(a["yaw_rate"][t > 3.0] > b["yaw_rate"][t > 3.0])
    # a_x is the speed's slope over AX_WINDOW (0.5 s): it starts half a window before the braking does
    from vehicle_models.effects.chain import AX_WINDOW

    calm = t < 2.0 - AX_WINDOW / 2 - dt
    np.testing.assert_allclose(a["yaw_rate"][calm], b["yaw_rate"][calm], rtol=0, atol=1e-12)


def test_vehicle_file_round_trip():
    d = SEDAN.to_dict()
    d["effects"] = {"longitudinal_load_transfer": {"gain": 1.2}}
    v = vehicle_from_dict(d)
    assert v.effects == {"longitudinal_load_transfer": {"gain": 1.2}}
    assert vehicle_from_dict(v.to_dict()).effects == v.effects
    assert dataclasses.replace(v).pitch_transfer == 0.0  # the effect acts through the chain, not the file


@pytest.mark.parametrize("ax", [-5.0, 2.0])
def test_observer_model_scheduled_on_ax_is_the_plant_linearisation(ax):
    chain = EffectChain(effects_of({"longitudinal_load_transfer": {"gain": 1.3}}))
    assert chain.ax_scheduled and not EffectChain([]).ax_scheduled
    m = chain.observer_model(SEDAN, 25.0, pade=False, ax=ax)
    plant = NonlinearPlant(chain.vehicle(SEDAN))
    J = _jacobian(lambda xx, uu: plant.derivatives(0.0, xx, uu)[0, :4], np.zeros(7), np.array([[0.0, 25.0, ax]]))
    np.testing.assert_allclose(J[:, :4], m.A, rtol=0, atol=1e-6 * np.abs(m.A).max())
    np.testing.assert_allclose(J[:, 7], m.B[:, 0], rtol=1e-6)
    # without ax: the static-load model (what the observers use)
    np.testing.assert_allclose(chain.observer_model(SEDAN, 25.0, pade=False).A, linear_matrices(SEDAN, 25.0)[0])


@pytest.mark.parametrize("ax", [-5.0, 2.0])
def test_linear_tyre_plant_is_the_scheduled_model(ax):
    """The validation model's plant without tire_saturation (linear tyres) linearises to observer_model(ax=)."""
    chain = EffectChain(effects_of({"longitudinal_load_transfer": {"gain": 1.0}}))
    v = chain.model_vehicle(SEDAN)
    assert v.linear_tyres
    m = chain.observer_model(SEDAN, 25.0, pade=False, ax=ax)
    plant = NonlinearPlant(v)
    J = _jacobian(lambda xx, uu: plant.derivatives(0.0, xx, uu)[0, :4], np.zeros(7), np.array([[0.0, 25.0, ax]]))
    np.testing.assert_allclose(J[:, :4], m.A, rtol=0, atol=1e-6 * np.abs(m.A).max())
    np.testing.assert_allclose(J[:, 7], m.B[:, 0], rtol=1e-6)
    # and the forces are linear in the slip at any size: F = C(a_x) alpha
    out = plant.outputs(0.0, np.array([[0.0, 0.0, 0, 0, 0, 0, 0]]), np.array([[0.2, 25.0, ax]]))
    sf, _ = axle_stiffness_scale(SEDAN, ax, 1.0)
    assert out["force_front"][0] == pytest.approx(SEDAN.cornering_stiffness_front * sf * 0.2, rel=1e-12)
