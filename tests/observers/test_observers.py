"""Observer design, speed scheduling and the observer bank (observers/)."""
from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from diagbench.core.errors import ConfigError, DataError, ObservabilityError
from observers.bank import SENSORS, ObserverBank
from observers.config import bank_from_config
from observers.design import (check_observable, discrete_observer_gain, discretise, observability_report,
                              place_observer_gain)
from observers.grid import interpolate, speed_grid
from observers.lowspeed import BLEND, HEALTHY_NOISE_RATIO, LOW_SPEED_LIMIT
from observers.poles import DEFAULT_POLES, check_poles
from observers.schedule import build_scheduled_observer
from vehicle_models.linear import OUTPUTS, linear_matrices, linear_model
from vehicle_models.params import load_vehicle

DT = 0.01
#: poles of the mechanism tests (distinct, real, faster than the vehicle)
POLES = np.array([-15.0, -18.0, -21.0, -24.0], dtype=complex)



@pytest.fixture(scope="module")
def bank(sedan):
    return ObserverBank(sedan, poles={s: list(POLES) for s in SENSORS}, dt_ecu=DT)


@pytest.fixture(scope="module")
def decoupled(sedan):
    # no roll arm, no roll-yaw inertia, no roll-induced tyre forces: roll decouples from yaw/lateral motion
    return sedan.replace(roll_arm=0.0, ixz=0.0, camber_thrust_front=0.0, roll_steer_rear=0.0)


def simulate_plant(v, x0, steer, speed, dt=DT):
    """Exact discrete linear plant with ZOH steer and piecewise-constant speed -> y (n, T, 3), x (n, T, 4)."""
    n, T = steer.shape
    x = np.zeros((n, T, 4))
    y = np.zeros((n, T, 3))
    xk = np.array(x0, dtype=float).reshape(n, 4)
    for k in range(T):
        A, B, C, D = linear_matrices(v, speed[:, k])
        x[:, k] = xk
        y[:, k] = np.einsum("nij,nj->ni", C, xk) + D[..., 0] * steer[:, k, None]
        Ad, Bd = discretise(A, B, dt)
        xk = np.einsum("nij,nj->ni", Ad, xk) + Bd[..., 0] * steer[:, k, None]
    return y, x


def steer_signal(T, amp=0.02, seed=0):
    t = np.arange(T) * DT
    rng = np.random.default_rng(seed)
    return amp * (np.sin(2 * np.pi * 0.7 * t) + 0.5 * np.sign(np.sin(2 * np.pi * 0.3 * t + rng.uniform(0, 6))))


# ------------------------------------------------------------------ design
def test_discretise_matches_scipy_zoh(sedan):
    speeds = np.array([5.0, 23.6, 60.0])
    A, B, C, D = linear_matrices(sedan, speeds)
    Ad, Bd = discretise(A, B, DT)
    for g in range(speeds.size):
        ref = cont2discrete((A[g], B[g], C[g], D[g]), DT, method="zoh")
        np.testing.assert_allclose(Ad[g], ref[0], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(Bd[g], ref[1], rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("sensor", SENSORS)
def test_duality_gain_equals_control_place(sedan, sensor):
    m = linear_model(sedan, 23.6)
    Ci, _ = m.output_matrix(sensor)
    L = place_observer_gain(m.A, Ci, POLES, sensor)
    np.testing.assert_allclose(L, control.place(m.A.T, Ci.T, POLES).T, rtol=1e-8)
    np.testing.assert_allclose(L, np.reshape(control.acker(m.A.T, Ci.T, POLES), (4, 1)), rtol=1e-5)  # Ackermann: independent
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(m.A - L @ Ci).real), np.sort(POLES.real), rtol=1e-8)


@pytest.mark.parametrize("sensor", SENSORS)
def test_discrete_poles_are_exp_p_dt(bank, sensor):
    obs = bank.observers[sensor]
    g = int(np.argmin(abs(bank.grid - 25.0)))
    want = np.sort_complex(np.exp(POLES * DT))
    got_pred = np.sort_complex(np.linalg.eigvals(obs.Ad[g] - obs.L[g] @ obs.Ci[g]))
    got_curr = np.sort_complex(np.linalg.eigvals((np.eye(4) - obs.M[g] @ obs.Ci[g]) @ obs.Ad[g]))
    np.testing.assert_allclose(got_pred, want, atol=1e-9)
    np.testing.assert_allclose(got_curr, want, atol=1e-9)


def test_complex_poles_are_placed(sedan):
    m = linear_model(sedan, 30.0)
    Ci, _ = m.output_matrix("yaw_rate")
    p = np.array([-16 + 4j, -16 - 4j, -20, -22])
    L = discrete_observer_gain(discretise(m.A, m.B, DT)[0], Ci, p, DT)
    Ad = discretise(m.A, m.B, DT)[0]
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Ad - L @ Ci)), np.sort_complex(np.exp(p * DT)),
                               atol=1e-9)


@pytest.mark.parametrize("poles, match", [
    ([-15, -15, -20, -25], "distinct"),
    ([-15 + 3j, -15 + 3j, -20, -25], "distinct"),
    ([-15 + 3j, -16 - 3j, -20, -25], "conjugate"),
    ([-15, 2, -20, -25], "negative real part"),
    ([-15, -20, -25], "expected 4 poles"),
    ([-15 + 400j, -15 - 400j, -20, -25], "alias"),
    (["a", -20, -25, -30], "list of 4 numbers"),
])
def test_bad_poles_raise(poles, match):
    with pytest.raises(ConfigError, match=match):
        check_poles(poles, 4, "observer 'ay' poles", dt=DT)


# ------------------------------------------------------------------ observability
@pytest.mark.parametrize("name", ["sedan", "suv"])
def test_shipped_vehicles_all_pairs_observable(name):
    v = load_vehicle(name)
    grid = speed_grid()
    A, B, C, D = linear_matrices(v, grid)
    for i, s in enumerate(OUTPUTS):
        assert all(observability_report(A[g], C[g, i : i + 1], s).ok for g in range(grid.size)), s
        for vx in (3.0, 23.6, 70.0):  # independent: rank of the observability matrix
            m = linear_model(v, vx)
            assert np.linalg.matrix_rank(control.obsv(m.A, m.C[i : i + 1])) == 4


def test_unobservable_pair_decoupled_roll(decoupled):
    m = linear_model(decoupled, 23.6)
    # analytic roll mode of the decoupled body: ixx s^2 + c s + k = 0
    ixx, c, k = decoupled.ixx, decoupled.roll_damping, decoupled.roll_stiffness
    roll_modes = np.sort_complex(np.roots([ixx, c, k]))
    for sensor in ("ay", "yaw_rate"):
        Ci, _ = m.output_matrix(sensor)
        ok, rank, unobs, dirs, msg = observability_report(m.A, Ci, sensor)
        assert not ok and rank == 2 == np.linalg.matrix_rank(control.obsv(m.A, Ci))
        np.testing.assert_allclose(np.sort_complex(unobs), roll_modes, rtol=1e-9)
        assert np.allclose(dirs[:, :2], 0.0, atol=1e-9)  # directions in roll/roll_rate only
        with pytest.raises(ObservabilityError) as err:
            check_observable(m.A, Ci, sensor, 23.6)
        text = str(err.value)
        assert f"observer '{sensor}': pair (A, C_{sensor}) is not observable at v_x = 23.6 m/s" in text
        assert "rank 2 of 4" in text and "roll" in text and "\n" not in text
    # the roll-rate observer cannot see the lateral/yaw modes
    Ci, _ = m.output_matrix("roll_rate")
    rep = observability_report(m.A, Ci, "roll_rate")
    np.testing.assert_allclose(np.sort_complex(rep.unobservable), np.sort_complex(np.linalg.eigvals(m.A[:2, :2])),
                               rtol=1e-9)
    assert "vy" in rep.message


def test_bank_reports_first_failing_speed(decoupled):
    with pytest.raises(ObservabilityError, match=r"observer 'ay': pair \(A, C_ay\) .* at v_x = 20 m/s"):
        ObserverBank(decoupled, speed_range=(20.0, 30.0))


# ------------------------------------------------------------------ scheduling
def test_speed_grid_and_out_of_range(bank):
    g = speed_grid()
    assert g[0] == 3.0 and g[-1] >= 70.0 and np.all(np.diff(g) <= 0.5 + 1e-12) and np.all(np.diff(g) > 0)
    assert np.any(np.isclose(g, 25.0)) and np.any(np.isclose(g, 10.0))
    with pytest.raises(ConfigError, match="outside the scheduling grid"):
        bank.matrices(np.array([20.0, 80.0]))


def test_interpolation_is_linear_and_vectorised(bank):
    obs = bank.observers["ay"]
    v = np.array([25.0, 25.25, 25.5, 40.1])
    m = obs.at(v)
    assert m["Ad"].shape == (4, 4, 4) and m["M"].shape == (4, 4, 1) and m["C"].shape == (4, 3, 4)
    i = int(np.argmin(abs(obs.grid - 25.0)))
    np.testing.assert_allclose(m["M"][0], obs.M[i], rtol=1e-12)
    np.testing.assert_allclose(m["M"][1], 0.5 * (obs.M[i] + obs.M[i + 1]), rtol=1e-12)


@pytest.mark.parametrize("sensor", SENSORS)
def test_interpolated_gains_keep_poles_near_targets(sedan, bank, sensor):
    obs = bank.observers[sensor]
    placed = (obs.weight[:-1] == 1.0) & (obs.weight[1:] == 1.0)  # above the low-speed structure
    mids = (0.5 * (obs.grid[:-1] + obs.grid[1:]))[placed]
    A, B, C, D = linear_matrices(sedan, mids)
    Ad = discretise(A, B, DT)[0]  # exact plant at the mid-grid speed
    F = (np.eye(4) - obs.at(mids)["M"] @ C[:, [OUTPUTS.index(sensor)]]) @ Ad
    ev = np.linalg.eigvals(F)
    target = np.sort_complex(np.exp(POLES * DT))
    assert np.max(np.abs(ev), axis=1).max() < np.exp(POLES.real.max() * DT) + 0.015
    err = np.abs(np.sort_complex(ev) - target).max(axis=1)
    assert err.max() < 0.05
    # a finer grid gets closer (interpolation error shrinks with the step)
    fine = build_scheduled_observer(sedan, sensor, POLES, DT, speed_grid((20.0, 30.0), step=0.1))
    fm = np.linspace(20.05, 29.95, 20)
    A, B, C, D = linear_matrices(sedan, fm)
    Ff = (np.eye(4) - fine.at(fm)["M"] @ C[:, [OUTPUTS.index(sensor)]]) @ discretise(A, B, DT)[0]
    sel = (mids > 20) & (mids < 30)
    assert np.abs(np.sort_complex(np.linalg.eigvals(Ff)) - target).max() < err[sel].max()


# ------------------------------------------------------------------ bank behaviour
@pytest.mark.parametrize("sensor", SENSORS)
def test_error_decays_as_placed_poles(sedan, bank, sensor):
    T, vx = 60, 25.0
    x0 = np.array([[0.8, 0.15, 0.1, 0.03]])
    steer = steer_signal(T)[None]
    speed = np.full((1, T), vx)
    y, x = simulate_plant(sedan, x0, steer, speed)
    bank.reset(1)
    xs = []
    for k in range(T):
        bank.step({s: y[:, k, j] for j, s in enumerate(SENSORS)}, steer[:, k], speed[:, k])
        xs.append(bank.state[0, SENSORS.index(sensor)].copy())
    e = x[0] - np.array(xs)  # (T, 4)
    obs = bank.observers[sensor]
    g = int(np.argmin(abs(obs.grid - vx)))
    F = (np.eye(4) - obs.M[g] @ obs.Ci[g]) @ obs.Ad[g]
    lam, W = np.linalg.eig(F.T)  # left eigenvectors: w^T e[k] = lam^k w^T e[0]
    for j in range(4):
        z = np.exp(POLES[np.argmin(abs(np.exp(POLES * DT) - lam[j]))] * DT)
        assert abs(lam[j] - z) < 1e-9
        proj = W[:, j] @ e.T
        k = np.arange(0, 40)
        np.testing.assert_allclose(proj[k], proj[0] * z ** k, rtol=1e-6, atol=1e-12 * abs(proj[0]))


def test_noise_free_estimates_all_outputs(sedan, bank):
    T = 300
    steer = steer_signal(T, seed=3)[None]
    speed = np.full((1, T), 25.0)
    y, _ = simulate_plant(sedan, [[1.0, 0.2, 0.1, 0.05]], steer, speed)
    est = bank.run(y, steer, speed)  # (1, T, 3 observers, 3 outputs)
    after = est[0, 200:] - y[0, 200:, None, :]
    assert np.abs(after).max() < 1e-9
    assert np.abs(est[0, 0] - y[0, 0]).max() > 1e-2  # there was a transient to decay


def test_speed_scheduled_tracking_during_ramp(sedan, bank):
    T = 500
    t = np.arange(T) * DT
    speed = (12.0 + 4.0 * t)[None]  # 12 -> 32 m/s, mostly between grid points
    steer = steer_signal(T, seed=5)[None]
    y, _ = simulate_plant(sedan, [[1.0, 0.2, 0.1, 0.05]], steer, speed)
    err = np.abs(bank.run(y, steer, speed)[0] - y[0, :, None, :])  # (T, 3, 3)
    amp = np.abs(y[0, 150:]).max(axis=0)  # per output, after the transient (1.5 s)
    late = err[150:].max(axis=0) / amp
    assert late.max() < 1e-3
    assert (err[150:].max(axis=0) < 1e-2 * err[:10].max(axis=0) + 1e-12).all()


def test_batch_equals_individual_runs(sedan, bank):
    T, n = 120, 3
    speed = np.stack([np.full(T, 15.0), np.linspace(20, 30, T), np.linspace(60, 40, T)])
    steer = np.stack([steer_signal(T, amp=a, seed=s) for a, s in ((0.01, 1), (0.02, 2), (0.005, 3))])
    y, _ = simulate_plant(sedan, np.zeros((n, 4)), steer, speed)
    y = y + np.random.default_rng(7).normal(0, 0.01, y.shape)
    batch = bank.run(y, steer, speed)
    assert batch.shape == (n, T, 3, 3)
    for r in range(n):
        np.testing.assert_allclose(bank.run(y[r : r + 1], steer[r : r + 1], speed[r : r + 1])[0], batch[r],
                                   rtol=1e-12, atol=1e-14)


def test_fault_shows_at_same_step_and_only_in_its_observer(sedan, bank):
    T, k0 = 80, 40
    steer = steer_signal(T)[None]
    speed = np.full((1, T), 25.0)
    y, _ = simulate_plant(sedan, np.zeros((1, 4)), steer, speed)
    faulty = y.copy()
    faulty[0, k0:, 1] += np.deg2rad(12.0)  # yaw-rate sensor offset from step k0
    clean, bad = bank.run(y, steer, speed), bank.run(faulty, steer, speed)
    diff = np.abs(bad - clean)[0]
    assert diff[:k0].max() == 0.0
    assert diff[k0, 1, 0] > 1e-3 and diff[k0, 1, 2] > 1e-4  # yaw observer's ay and roll-rate estimates, at once
    assert diff[:, [0, 2]].max() == 0.0  # ay and roll-rate observers never see the yaw-rate sensor


@pytest.mark.parametrize("name", ["sedan", "suv"])
def test_default_poles_are_placed_and_stay_stable_between_grid_speeds(name):
    v = load_vehicle(name)
    bank = ObserverBank(v, dt_ecu=DT, speed_range=(10.0, 45.0))
    for s in SENSORS:
        p = np.asarray(DEFAULT_POLES[s], dtype=complex)
        assert len(set(p)) == 4 and np.all(p.real < 0)
        obs = bank.observers[s]
        i = OUTPUTS.index(s)
        # at the grid speeds above the low-speed structure the placement is exact
        placed = obs.weight == 1.0
        assert placed[obs.grid >= LOW_SPEED_LIMIT * (1 + BLEND)].all()
        F = (np.eye(4) - obs.M[placed] @ obs.Ci[placed]) @ obs.Ad[placed]
        ev = np.sort_complex(np.linalg.eigvals(F))
        assert np.abs(ev - np.sort_complex(np.exp(p * DT))).max() < 1e-6
        # between grid speeds the interpolated observer stays stable against the exact plant
        mids = 0.5 * (obs.grid[:-1] + obs.grid[1:])
        A, B, C, D = linear_matrices(v, mids)
        Fm = (np.eye(4) - obs.at(mids)["M"] @ C[:, [i]]) @ discretise(A, B, DT)[0]
        assert np.abs(np.linalg.eigvals(Fm)).max() < 1.0


def test_bad_inputs_and_config_round_trip(sedan, bank):
    with pytest.raises(ConfigError, match="did you mean 'yaw_rate'"):
        ObserverBank(sedan, poles={"yaw_rte": [-15, -18, -21, -24]})
    with pytest.raises(DataError, match="missing"):
        bank.reset(2).step({"ay": np.zeros(2)}, np.zeros(2), np.full(2, 20.0))
    with pytest.raises(DataError, match="expected 2"):
        bank.reset(2).step({s: np.zeros(3) for s in SENSORS}, np.zeros(2), np.full(2, 20.0))
    cfg = {"poles": {"yaw_rate": ["-16+4j", "-16-4j", -20, -22]}, "dt": "10 ms", "speed_range": ["36 km/h", "108 km/h"]}
    b = bank_from_config(sedan, cfg)
    assert b.grid[0] == pytest.approx(10.0) and b.grid[-1] >= 30.0 and b.dt == pytest.approx(0.01)
    b2 = bank_from_config(sedan, b.to_dict())
    assert b2.poles == b.poles and b2.to_dict() == b.to_dict()
    with pytest.raises(ConfigError, match="did you mean 'luenberger'"):
        bank_from_config(sedan, {"kind": "luenberg"})
    assert interpolate(bank.grid, bank.grid, np.array([25.25]))[0] == pytest.approx(25.25)


def test_below_the_healthy_speed_the_observers_switch_to_a_kalman_gain():
    """The SUV's a_y pair is nearly unobservable near 5 m/s: placement there is singular (the bank used to refuse)."""
    suv = load_vehicle("suv")
    ay = OUTPUTS.index("ay")
    # independent: the placed gain of the default a_y poles blows up near the singular speed
    gains = []
    for v in (4.0, 5.0, 5.5, 6.0, 20.0):
        A, B, C, D = linear_matrices(suv, v)
        Ad = discretise(A, B, DT)[0]
        gains.append(np.abs(discrete_observer_gain(Ad, C[[ay]], DEFAULT_POLES["ay"], DT)).max())
    assert max(gains[:4]) > 20 * gains[4]
    bank = ObserverBank(suv, dt_ecu=DT, speed_range=(4.0, 12.0))
    obs = bank.observers["ay"]
    assert obs.switch_speed is not None and 5.0 < obs.switch_speed < LOW_SPEED_LIMIT
    assert bank.spectral_radius["ay"] < 1.0
    below = obs.grid <= obs.switch_speed
    assert np.all(obs.weight[below] == 0.0) and np.all(np.diff(obs.weight) >= 0)
    # there the gain is the steady-state Kalman gain of the sensor's own noise (scipy's Riccati solution)
    import scipy.linalg as sl
    from observers.lowspeed import STEER_UNCERTAINTY, design_noise

    g = int(np.flatnonzero(below)[-1])
    r = design_noise(suv.sensors, OUTPUTS)[ay]
    Ad, Bd, Ci = obs.Ad[g], obs.Bd[g], obs.Ci[g]
    P = sl.solve_discrete_are(Ad.T, Ci.T, STEER_UNCERTAINTY ** 2 * Bd @ Bd.T + 1e-12 * np.eye(4), [[r * r]])
    np.testing.assert_allclose(obs.M[g], P @ Ci.T / (Ci @ P @ Ci.T + r * r), rtol=1e-8)
    # and the noise it feeds into the other estimates is that of a sensor, not of a singular gain
    F = (np.eye(4) - obs.M[g] @ Ci) @ Ad
    Pn = sl.solve_discrete_lyapunov(F, obs.M[g] @ obs.M[g].T * r * r)
    sig = design_noise(suv.sensors, OUTPUTS)
    for j in (OUTPUTS.index("yaw_rate"), OUTPUTS.index("roll_rate")):
        assert np.sqrt(obs.C[g, j] @ Pn @ obs.C[g, j]) < HEALTHY_NOISE_RATIO * sig[j]


def test_the_low_speed_structure_is_a_property_of_the_vehicle_not_of_the_scenario(sedan):
    a = ObserverBank(sedan, dt_ecu=DT, speed_range=(2.0, 30.0))
    b = ObserverBank(sedan, dt_ecu=DT, speed_range=(8.0, 14.0))
    wider = np.union1d(b.grid, [2.5, 4.0, 6.0, 20.0])  # the same speeds inside a wider grid
    for s in SENSORS:
        assert a.observers[s].switch_speed == b.observers[s].switch_speed
        w = build_scheduled_observer(sedan, s, DEFAULT_POLES[s], DT, wider)
        np.testing.assert_allclose(w.M[np.isin(wider, b.grid)], b.observers[s].M, rtol=1e-10, atol=1e-14)
    # a bank that never comes near low speed is the paper's placement, untouched
    c = ObserverBank(sedan, dt_ecu=DT, speed_range=(20.0, 30.0))
    assert all(c.observers[s].switch_speed is None and np.all(c.observers[s].weight == 1.0) for s in SENSORS)


def test_a_record_that_starts_in_a_turn_starts_without_an_observer_transient(sedan):
    """Observers start from the steady state of the first steer (independently: -A^-1 B of the linear model)."""
    bank = ObserverBank(sedan, dt_ecu=DT, speed_range=(15.0, 25.0))
    T, v, delta = 200, 20.0, np.deg2rad(1.5)
    A, B, C, D = linear_matrices(sedan, v)
    x_ss = -np.linalg.solve(A, B[:, 0]) * delta
    y_ss = C @ x_ss + D[:, 0] * delta  # noise-free sensors of a car already in the turn
    y = np.broadcast_to(y_ss, (1, T, 3))
    est = bank.run(y, np.full((1, T), delta), np.full((1, T), v))
    scale = np.abs(y_ss[:2])  # a_y and yaw rate; the steady roll rate is zero
    assert np.max(np.abs(est - y_ss[None, None, None, :])[..., :2] / scale) < 1e-6
    assert np.max(np.abs(est[..., 2])) < 1e-9
    # from a zero prior the same record shows a start-up transient of the order of the signals
    cold = bank.run(y, np.full((1, T), delta), np.full((1, T), v), x0=np.zeros(4))
    assert np.max(np.abs(cold[0, :5] - y_ss)[..., :2] / scale) > 0.1
