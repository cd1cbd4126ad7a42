"""Tyre relaxation in the nonlinear plant: linearisation, limits, step response, per-run batching."""
import numpy as np
import pytest
from scipy.signal import StateSpace, step

from diagbench.core.errors import ConfigError
from vehicle_models.effects import augmented_matrices, effects_of
from vehicle_models.integrate import simulate
from vehicle_models.params import load_vehicle
from vehicle_models.plant import RELAXATION_STATES, STATES, NonlinearPlant

SEDAN = load_vehicle("sedan")
SUV = load_vehicle("suv")
NAMES = STATES + RELAXATION_STATES
# the augmented linear model orders its states vy, yaw_rate, roll_rate, roll, slip_front_lag, slip_rear_lag
LIN = [NAMES.index(k) for k in ("vy", "yaw_rate", "roll_rate", "roll", "slip_front_lag", "slip_rear_lag")]
OUT = ("ay", "yaw_rate", "roll_rate")


def relaxed_linear(v, vx, sigma):
    return augmented_matrices(v, vx, effects_of({"tire_relaxation": {"relaxation_length": sigma}}))


def jacobian(f, x, u, h=1e-6):
    """Central differences of f w.r.t. the states LIN and the steer."""
    cols = []
    for j in LIN + [None]:
        dx, du = np.zeros_like(x), np.zeros_like(u)
        if j is None:
            du[..., 0] = h
        else:
            dx[..., j] = h
        cols.append((f(x + dx, u + du) - f(x - dx, u - du)) / (2 * h))
    return np.stack(cols, axis=-1)


def step_input(t, steer, vx, n=1):
    u = np.zeros((n, t.size, 2))
    u[..., 0], u[..., 1] = steer, vx
    return u


@pytest.mark.parametrize("vehicle", [SEDAN, SUV], ids=["sedan", "suv"])
@pytest.mark.parametrize("vx", [12.0, 30.0])
def test_jacobian_at_straight_running_is_relaxed_linear_model(vehicle, vx):
    sigma = 0.6
    plant = NonlinearPlant(vehicle, relaxation_length=sigma)
    assert plant.state_names == NAMES and plant.n_states == 9
    m = relaxed_linear(vehicle, vx, sigma)
    assert m.states[4:] == RELAXATION_STATES
    x, u = plant.x0(1), np.array([[0.0, vx]])
    J = jacobian(lambda xx, uu: plant.derivatives(0.0, xx, uu)[0, LIN], x, u)
    np.testing.assert_allclose(J[:, :6], m.A, rtol=0, atol=1e-6 * np.abs(m.A).max())
    np.testing.assert_allclose(J[:, 6], m.B[:, 0], rtol=0, atol=1e-6 * np.abs(m.B).max())
    Jy = jacobian(lambda xx, uu: np.array([plant.outputs(0.0, xx, uu)[k][0] for k in OUT]), x, u)
    np.testing.assert_allclose(Jy[:, :6], m.C, rtol=0, atol=1e-6 * np.abs(m.C).max())
    np.testing.assert_allclose(Jy[:, 6], m.D[:, 0], rtol=0, atol=1e-6 * max(np.abs(m.D).max(), 1.0))
    # the steer reaches the forces only through the lag: no direct feed-through to ay
    assert abs(Jy[0, 6]) < 1e-6 * np.abs(m.C).max()


def test_tiny_relaxation_length_is_no_relaxation():
    dt, vx = 2e-4, 10.0  # v_x/sigma = 1e4 1/s: RK4 stable at this step (|lambda dt| = 2 < 2.78)
    t = np.arange(0.0, 1.5, dt)
    steer = 0.12 * np.sin(np.pi * np.minimum(t / 1.2, 1.0)) ** 2  # smooth bump, 0 -> 0.12 -> 0 rad
    u = step_input(t, steer, vx)
    relaxed, plain = NonlinearPlant(SEDAN, relaxation_length=1e-3), NonlinearPlant(SEDAN)
    Xr = simulate(relaxed.derivatives, relaxed.x0(), t, u)
    Xp = simulate(plain.derivatives, plain.x0(), t, u)
    yr, yp = relaxed.outputs(t, Xr, u), plain.outputs(t, Xp, u)
    assert np.abs(yp["ay"]).max() > 3.0  # the premise: well into the nonlinear tyre range
    # states to 1e-3 of their peak; ay, slips and forces to 2.5e-3: without relaxation they follow a steer
    # step at once, with it only through a state, i.e. a step (0.2 ms) later under zero-order hold
    # (measured: yaw rate 8e-5, roll rate 3e-4, ay 1.7e-3, slip_front 1.5e-3)
    for k, tol in (("vy", 1e-3), ("yaw_rate", 1e-3), ("roll_rate", 1e-3), ("roll", 1e-3), ("ay", 2.5e-3),
                   ("slip_front", 2.5e-3), ("slip_rear", 2.5e-3), ("force_front", 2.5e-3), ("force_rear", 2.5e-3)):
        err = np.abs(yr[k] - yp[k]).max() / np.abs(yp[k]).max()
        assert err < tol, (k, err)
    # the lagged slip tracks the kinematic slip; the kinematic slip equals the unrelaxed plant's slip
    peak = np.abs(yp["slip_front"]).max()
    np.testing.assert_allclose(yr["slip_front_kinematic"], yp["slip_front"], rtol=0, atol=1e-3 * peak)
    lag_err = np.abs(yr["slip_front"] - yr["slip_front_kinematic"]).max()
    assert 0 < lag_err < 2.5e-3 * peak


def t63(t, y):
    return t[np.argmax(y >= (1 - np.exp(-1)) * y[-1])]


def test_step_steer_lags_and_keeps_steady_state():
    dt, vx, sigma, steer = 1e-3, 20.0, 0.6, 0.01
    t = np.arange(0.0, 4.0, dt)
    u = step_input(t, steer, vx)
    relaxed, plain = NonlinearPlant(SEDAN, relaxation_length=sigma), NonlinearPlant(SEDAN)
    yr = relaxed.outputs(t, simulate(relaxed.derivatives, relaxed.x0(), t, u), u)
    yp = plain.outputs(t, simulate(plain.derivatives, plain.x0(), t, u), u)
    r_rel, r_pl = yr["yaw_rate"][0], yp["yaw_rate"][0]
    assert t63(t, r_rel) > t63(t, r_pl) + 0.01  # sigma / v_x = 30 ms of lag
    # steady state unchanged (relaxation only delays the slip); both settled at 4 s
    np.testing.assert_allclose(r_rel[-1], r_pl[-1], rtol=1e-6)
    np.testing.assert_allclose(yr["ay"][0, -1], yp["ay"][0, -1], rtol=1e-6)
    np.testing.assert_allclose(yr["slip_front"][0, -1], yr["slip_front_kinematic"][0, -1], rtol=1e-6)
    # independent check: the 63 % times of the linear models' step responses (scipy), small steer
    for y, sig in ((r_rel, sigma), (r_pl, 0.0)):
        m = relaxed_linear(SEDAN, vx, sig)
        tl, yl = step(StateSpace(m.A, m.B, m.C[1:2], m.D[1:2]), T=t)
        assert t63(t, y) == pytest.approx(t63(tl, yl), abs=2.5 * dt)
        assert y[-1] / steer == pytest.approx(yl[-1], rel=2e-3)


def test_per_run_relaxation_batch_equals_single_runs():
    dt = 1e-3
    t = np.arange(0.0, 1.0, dt)
    vehicles, sigmas = [SEDAN, SUV, SEDAN.replace(friction=0.6)], [0.3, 0.0, 0.8]
    u = np.zeros((3, t.size, 2))
    for i in range(3):
        u[i, :, 0] = (0.03 + 0.03 * i) * np.sin(2 * np.pi * 1.3 * t + i)
        u[i, :, 1] = 15.0 + 5 * i + 2.0 * t  # accelerating
    batch = NonlinearPlant(vehicles, relaxation_length=np.asarray(sigmas))
    Xb = simulate(batch.derivatives, batch.x0(), t, u)
    yb = batch.outputs(t, Xb, u)
    assert Xb.shape == (3, t.size, 9)
    for i, (v, s) in enumerate(zip(vehicles, sigmas)):
        single = NonlinearPlant(v, relaxation_length=s)
        Xi = simulate(single.derivatives, single.x0(), t, u[i : i + 1])
        np.testing.assert_allclose(Xb[i], Xi[0], rtol=1e-12, atol=1e-12)
        yi = single.outputs(t, Xi, u[i : i + 1])
        assert set(yi) == set(yb)
        for k in yi:
            np.testing.assert_allclose(yb[k][i], yi[k][0], rtol=1e-12, atol=1e-12)
    # sigma = 0: exactly the plant without relaxation; its lag states stay at zero
    plain = NonlinearPlant(SUV)
    Xp = simulate(plain.derivatives, plain.x0(), t, u[1:2])
    yp = plain.outputs(t, Xp, u[1:2])
    np.testing.assert_allclose(Xb[1, :, :7], Xp[0], rtol=1e-12, atol=1e-12)
    assert not Xb[1, :, 7:].any()
    for k in yp:
        np.testing.assert_allclose(yb[k][1], yp[k][0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(yb["slip_front"][1], yb["slip_front_kinematic"][1])
    # the relaxed runs do lag: tyre slip differs from the kinematic slip
    assert np.abs(yb["slip_front"][0] - yb["slip_front_kinematic"][0]).max() > 1e-3
    # trajectory outputs equal step-by-step outputs
    k = 567
    for name, val in batch.outputs(t[k], Xb[:, k], u[:, k]).items():
        np.testing.assert_allclose(yb[name][:, k], val, rtol=1e-12, atol=1e-12)


def test_relaxation_interface_and_bad_inputs():
    p = NonlinearPlant(SEDAN, relaxation_length=0.5)
    assert p.x0(4).shape == (4, 9) and p.n is None
    assert NonlinearPlant(SEDAN).state_names == STATES and NonlinearPlant.state_names == STATES
    both = NonlinearPlant([SEDAN, SUV], relaxation_length=0.5)  # one number for all runs
    np.testing.assert_array_equal(both.relaxation_length, [0.5, 0.5])
    rep = NonlinearPlant(SEDAN, relaxation_length=[0.2, 0.0, 0.4])  # one vehicle repeated per value
    assert rep.n == 3 and rep.x0().shape == (3, 9)
    for bad in (-0.1, np.nan, [[0.1]], [], "soft"):
        with pytest.raises(ConfigError, match="relaxation_length"):
            NonlinearPlant(SEDAN, relaxation_length=bad)
    with pytest.raises(ConfigError, match="2 vehicles"):
        NonlinearPlant([SEDAN, SUV], relaxation_length=[0.1, 0.2, 0.3])
    with pytest.raises(ConfigError, match="9 entries"):
        p.derivatives(0.0, np.zeros((1, 7)), np.array([[0.0, 20.0]]))
