"""Nonlinear plant vs the linear 3-DOF model, limit behaviour, signs, batching; RK4 integrator."""
import numpy as np
import pytest
from scipy.optimize import fsolve
from scipy.signal import butter, sosfiltfilt

from diagbench.core.errors import ConfigError
from vehicle_models.integrate import rk4_step, simulate
from vehicle_models.linear import linear_matrices, steady_state_yaw_gain
from vehicle_models.params import G, load_vehicle
from vehicle_models.plant import STATES, LinearPlant, NonlinearPlant

SEDAN = load_vehicle("sedan")
SUV = load_vehicle("suv")


def straight(vx, n=1):
    return np.zeros((n, 7)), np.tile([0.0, vx], (n, 1))


def jacobian(f, x, u, h=1e-6):
    """Central differences of the body rows of f w.r.t. the 4 body states and the steer."""
    cols = []
    for j in range(5):
        e = np.zeros(7 + 2)
        e[j if j < 4 else 7] = h
        xp, up = x + e[:7], u + e[7:]
        xm, um = x - e[:7], u - e[7:]
        cols.append((f(xp, up) - f(xm, um)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("vehicle", [SEDAN, SUV], ids=["sedan", "suv"])
@pytest.mark.parametrize("vx", [20.0, 30.0])
def test_jacobian_at_straight_running_is_linear_model(vehicle, vx):
    plant = NonlinearPlant(vehicle)
    A, B, C, D = linear_matrices(vehicle, vx)
    x, u = straight(vx)
    J = jacobian(lambda xx, uu: plant.derivatives(0.0, xx, uu)[0, :4], x, u)
    np.testing.assert_allclose(J[:, :4], A, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(J[:, 4], B[:, 0], rtol=1e-6)
    Jy = jacobian(lambda xx, uu: np.array([plant.outputs(0.0, xx, uu)[k][0] for k in ("ay", "yaw_rate", "roll_rate")]),
                  x, u)
    np.testing.assert_allclose(Jy[:, :4], C, rtol=0, atol=1e-6 * np.abs(C).max())
    np.testing.assert_allclose(Jy[:, 4], D[:, 0], rtol=0, atol=1e-6 * np.abs(D).max())


def test_linear_plant_uses_linear_matrices_at_current_speed():
    lin = LinearPlant([SEDAN, SUV])
    rng = np.random.default_rng(3)
    x = rng.normal(size=(2, 7)) * 0.1
    for vx in (3.0, 17.3, 44.0):
        u = np.array([[0.01, vx], [-0.02, vx + 1]])
        xdot = lin.derivatives(0.0, x, u)
        for i, v in enumerate([SEDAN, SUV]):
            A, B, _, _ = linear_matrices(v, u[i, 1])
            np.testing.assert_allclose(xdot[i, :4], A @ x[i, :4] + B[:, 0] * u[i, 0], rtol=1e-10, atol=1e-12)


def band_limited_steer(n_samples, dt, seed, cutoff=1.5):
    rng = np.random.default_rng(seed)
    sos = butter(4, cutoff, fs=1.0 / dt, output="sos")
    s = sosfiltfilt(sos, rng.normal(size=n_samples))
    return s / np.abs(s).max()


def test_small_signal_plant_matches_linear_model():
    dt, vx = 1e-3, 25.0
    t = np.arange(0.0, 10.0, dt)
    u = np.zeros((1, t.size, 2))
    u[0, :, 0] = 0.003 * band_limited_steer(t.size, dt, seed=7)
    u[0, :, 1] = vx
    plant, lin = NonlinearPlant(SEDAN), LinearPlant(SEDAN)
    y = plant.outputs(t, simulate(plant.derivatives, plant.x0(), t, u), u)
    y_lin = lin.outputs(t, simulate(lin.derivatives, lin.x0(), t, u), u)
    assert 0.2 < np.abs(y_lin["ay"]).max() < 0.5  # the premise: small signal
    for k in ("ay", "yaw_rate", "roll_rate"):
        a, b = y[k][0], y_lin[k][0]
        nrmse = np.linalg.norm(a - b) / np.linalg.norm(b - b.mean())
        assert nrmse < 0.01, (k, nrmse)


def test_lateral_acceleration_saturates_at_friction_limit():
    dt, vx = 1e-3, 20.0
    t = np.arange(0.0, 6.0, dt)
    wet = SEDAN.replace(friction=0.5)
    vehicles = [SEDAN, SEDAN, wet, wet]
    steer = np.array([0.15, 0.25, 0.15, 0.25])
    u = np.zeros((4, t.size, 2))
    u[..., 0] = steer[:, None] * np.minimum(t / 1.0, 1.0)  # 1 s ramp, then held
    u[..., 1] = vx
    plant = NonlinearPlant(vehicles)
    ay = plant.outputs(t, simulate(plant.derivatives, plant.x0(), t, u), u)["ay"]
    mu_g = np.array([v.friction for v in vehicles]) * G
    np.testing.assert_allclose(np.abs(ay[:, -1]), mu_g, rtol=0.10)
    assert np.all(np.abs(ay).max(axis=1) <= 1.05 * mu_g)
    # the linear model would predict far more
    gain = steady_state_yaw_gain(SEDAN, vx) * vx
    assert np.all(gain * steer > 1.3 * np.abs(ay[:, -1]))


def test_iso_signs_left_steer():
    dt, vx = 1e-3, 20.0
    t = np.arange(0.0, 3.0, dt)
    u = np.zeros((1, t.size, 2))
    u[..., 0], u[..., 1] = 0.02, vx
    for plant in (NonlinearPlant(SEDAN), LinearPlant(SEDAN)):
        X = simulate(plant.derivatives, plant.x0(), t, u)
        y = plant.outputs(t[-1], X[:, -1], u[:, -1])
        assert y["yaw_rate"][0] > 0 and y["ay"][0] > 0 and y["roll"][0] > 0
        assert X[0, -1, STATES.index("yaw")] > 0 and X[0, -1, STATES.index("Y")] > 0
        assert X[0, -1, STATES.index("X")] == pytest.approx(vx * t[-1], rel=0.02)
        if isinstance(plant, NonlinearPlant):  # outer (right) wheels loaded
            assert y["fz_front_right"][0] > y["fz_front_left"][0]
            assert y["force_front"][0] > 0 and y["force_rear"][0] > 0


def test_batch_equals_single_runs():
    dt = 1e-3
    t = np.arange(0.0, 2.0, dt)
    vehicles = [SEDAN, SUV, SEDAN.replace(friction=0.6)]
    u = np.zeros((3, t.size, 2))
    for i in range(3):
        u[i, :, 0] = (0.03 + 0.04 * i) * band_limited_steer(t.size, dt, seed=i, cutoff=2.0)
        u[i, :, 1] = 15.0 + 5 * i + 2.0 * t  # accelerating
    batch = NonlinearPlant(vehicles)
    Xb = simulate(batch.derivatives, batch.x0(), t, u)
    yb = batch.outputs(t, Xb, u)
    shared = NonlinearPlant(SEDAN)
    Xs = simulate(shared.derivatives, shared.x0(3), t, u)
    for i, v in enumerate(vehicles):
        single = NonlinearPlant(v)
        Xi = simulate(single.derivatives, single.x0(), t, u[i : i + 1])
        np.testing.assert_allclose(Xb[i], Xi[0], rtol=1e-12, atol=1e-12)
        yi = single.outputs(t, Xi, u[i : i + 1])
        for k in yi:
            np.testing.assert_allclose(yb[k][i], yi[k][0], rtol=1e-12, atol=1e-12)
        if v is SEDAN:
            np.testing.assert_allclose(Xs[i], Xi[0], rtol=1e-12, atol=1e-12)
    # outputs on a trajectory equal outputs step by step
    k = 1234
    step = batch.outputs(t[k], Xb[:, k], u[:, k])
    for name, val in step.items():
        np.testing.assert_allclose(yb[name][:, k], val, rtol=1e-12, atol=1e-12)
    with pytest.raises(ConfigError, match="3 runs"):
        batch.derivatives(0.0, np.zeros((2, 7)), np.zeros((2, 2)) + 10)


@pytest.mark.parametrize("vx", [15.0, 25.0, 35.0])
def test_steady_state_yaw_gain(vx):
    delta = 1e-3
    v = SEDAN.replace(roll_steer_rear=0.0, camber_thrust_front=0.0)

    def body_rates(plant, vehicle):
        def res(xb):
            x = np.r_[xb, 0.0, 0.0, 0.0][None]
            return plant.derivatives(0.0, x, np.array([[delta, vx]]))[0, :4]
        return fsolve(res, np.zeros(4), xtol=1e-12)

    xb = body_rates(NonlinearPlant(v), v)
    assert xb[1] / delta == pytest.approx(steady_state_yaw_gain(v, vx), rel=1e-4)
    # roll understeer at the rear (and camber) lowers the gain of the shipped sedan
    xb_full = body_rates(NonlinearPlant(SEDAN), SEDAN)
    assert xb_full[1] < xb[1]


def test_rk4_order_and_zero_order_hold():
    lam = np.array([[-1.0], [-3.0]])

    def f(t, x, u):
        return lam * x + u

    t = np.linspace(0.0, 1.0, 101)
    x = simulate(f, np.ones((2, 1)), t, np.zeros((2, t.size, 1)))
    np.testing.assert_allclose(x[:, :, 0], np.exp(lam * t), rtol=1e-7)
    x_coarse = simulate(f, np.ones((2, 1)), t[::2], np.zeros((2, 51, 1)))
    err_fine = np.abs(x[:, -1, 0] - np.exp(lam[:, 0]))
    err_coarse = np.abs(x_coarse[:, -1, 0] - np.exp(lam[:, 0]))
    np.testing.assert_allclose(err_coarse / err_fine, 16.0, rtol=0.05)  # fourth order
    # x' = u with u held: exact cumulative sum, array and callable inputs agree
    u = np.random.default_rng(0).normal(size=(3, 50, 1))
    tg = np.arange(50) * 0.1
    xi = simulate(lambda t_, x_, u_: u_, np.zeros((3, 1)), tg, u)
    np.testing.assert_allclose(xi[:, 1:, 0], np.cumsum(u[:, :-1, 0], axis=1) * 0.1, atol=1e-12)
    xc = simulate(lambda t_, x_, u_: u_, np.zeros((3, 1)), tg, lambda tt: u[:, int(round(tt / 0.1))])
    np.testing.assert_array_equal(xc, xi)
    assert rk4_step(f, 0.0, np.ones((2, 1)), np.zeros((2, 1)), 0.0).tolist() == [[1.0], [1.0]]


def test_interface():
    for cls in (NonlinearPlant, LinearPlant):
        p = cls(SEDAN)
        assert p.state_names == STATES and p.n_states == 7
        assert p.x0(5).shape == (5, 7) and not p.x0(5).any()
        assert cls([SEDAN, SUV]).x0().shape == (2, 7)
    with pytest.raises(ConfigError):
        NonlinearPlant([])
    with pytest.raises(ConfigError):
        simulate(lambda t, x, u: x, np.zeros((2, 7)), [0.0, 0.1], np.zeros((3, 2, 2)))
