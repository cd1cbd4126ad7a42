"""Steering actuator: dead time, angle limit, exact first-order lag, rate limit."""
import numpy as np
import pytest

from diagbench.core.errors import ConfigError
from vehicle_models.actuators import SteeringActuator
from vehicle_models.component_params import SteeringParams

DT = 1e-3


def run(act, cmds):
    return np.array([act.step(c) for c in cmds])


def test_step_response_is_exact_first_order():
    tau = 0.05
    act = SteeringActuator(SteeringParams(time_constant=tau, max_rate=1e6), DT, 1)
    k = np.arange(1, 501)
    y = run(act, np.full((500, 1), 0.1))[:, 0]
    np.testing.assert_allclose(y, 0.1 * (1 - np.exp(-k * DT / tau)), rtol=0, atol=1e-9)


def test_step_response_after_dead_time():
    tau, dead = 0.03, 0.025
    act = SteeringActuator(SteeringParams(dead_time=dead, time_constant=tau, max_rate=1e6), DT, 1)
    n_dead = 25
    assert act.delay_samples == n_dead
    k = np.arange(1, 401)
    y = run(act, np.ones((400, 1)) * 0.2)[:, 0]
    t_eff = np.maximum(k - n_dead, 0) * DT
    np.testing.assert_allclose(y, 0.2 * (1 - np.exp(-t_eff / tau)), rtol=0, atol=1e-9)
    assert np.all(y[:n_dead] == 0.0) and y[n_dead] > 0.0


def test_dead_time_in_samples_is_exact():
    act = SteeringActuator(SteeringParams(dead_time=0.0126, max_rate=1e6), DT, 3)
    assert act.delay_samples == 13  # round(12.6)
    cmds = np.random.default_rng(0).uniform(-0.5, 0.5, size=(200, 3))
    y = run(act, cmds)
    np.testing.assert_array_equal(y[13:], cmds[:-13])
    np.testing.assert_array_equal(y[:13], 0.0)


def test_rate_limit_slope_is_exact():
    rate = 1.0
    act = SteeringActuator(SteeringParams(max_rate=rate, max_angle=0.6), DT, 2)
    y = run(act, np.tile([0.3, -0.3], (400, 1)))
    k = np.arange(1, 401)
    np.testing.assert_allclose(y[:, 0], np.minimum(k * rate * DT, 0.3), rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[:, 1], -np.minimum(k * rate * DT, 0.3), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.diff(y[:250, 0]), rate * DT, rtol=0, atol=1e-12)


def test_rate_limit_caps_the_low_pass():
    # a fast lag would move faster than the limit at first, then the lag governs
    act = SteeringActuator(SteeringParams(time_constant=0.1, max_rate=0.5), DT, 1)
    y = run(act, np.full((3000, 1), 0.5))[:, 0]
    assert np.max(np.diff(np.r_[0.0, y])) <= 0.5 * DT + 1e-15
    assert np.diff(y)[0] == pytest.approx(0.5 * DT, abs=1e-15)
    assert y[-1] == pytest.approx(0.5, abs=1e-6)


def test_angle_limit_saturates():
    act = SteeringActuator(SteeringParams(max_angle=0.4, max_rate=1e6, time_constant=0.01), DT, 2)
    y = run(act, np.tile([2.0, -2.0], (500, 1)))
    np.testing.assert_allclose(y[-1], [0.4, -0.4], atol=1e-12)
    assert np.all(np.abs(y) <= 0.4 + 1e-15)


def test_batch_equals_single_runs_and_reset():
    p = SteeringParams(dead_time=0.005, time_constant=0.02, max_rate=2.0, max_angle=0.5)
    cmds = np.random.default_rng(1).uniform(-0.7, 0.7, size=(300, 3))
    batch = run(SteeringActuator(p, DT, 3), cmds)
    for i in range(3):
        single = run(SteeringActuator(p, DT, 1), cmds[:, i : i + 1])[:, 0]
        np.testing.assert_array_equal(batch[:, i], single)
    act = SteeringActuator(p, DT, 3)
    act.reset([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(act.angle, [0.1, 0.2, 0.3])
    # the buffer holds the reset value: during the dead time the angle stays put
    np.testing.assert_array_equal(act.step([0.0, 0.0, 0.0]), [0.1, 0.2, 0.3])


def test_tau_zero_is_pass_through():
    act = SteeringActuator(SteeringParams(max_rate=1e6), DT, 1)
    assert act.alpha == 0.0
    assert act.step([0.25])[0] == 0.25


def test_bad_dt():
    with pytest.raises(ConfigError, match="dt"):
        SteeringActuator(SteeringParams(), 0.0, 1)
