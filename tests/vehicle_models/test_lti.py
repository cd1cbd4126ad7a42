"""The one dead time, lag, Padé, ZOH and state-matrix builder, against analytic results and scipy."""
import numpy as np
import pytest
from scipy.signal import cont2discrete

from diagbench.core.errors import ConfigError
from vehicle_models.effects import EffectChain, effects_of
from vehicle_models.linear import body_matrices, linear_matrices, mass_matrix, stability_derivatives
from vehicle_models.lti import DeadTime, FirstOrderLag, append_input_filter, discretise, pade_filter
from vehicle_models.params import load_vehicle

RNG = np.random.default_rng(7)



@pytest.mark.parametrize("n", [0, 1, 150])
def test_dead_time_delays_by_exactly_n_samples(n):
    u = RNG.normal(size=(500, 3))
    d = DeadTime(n * 1e-3, 1e-3, 3, fill=0.0)
    y = np.array([d.step(uk) for uk in u])
    assert np.array_equal(y[n:], u[: len(u) - n]) and np.all(y[:n] == 0)
    d.reset(0.0)
    assert np.all(d.step(u[0]) == (u[0] if n == 0 else 0))


@pytest.mark.parametrize("delay", [0.0, 0.03, 0.0375, 0.2])
def test_streamed_dead_time_equals_the_series_shift(delay):
    dt = 0.01
    x = np.cumsum(RNG.normal(size=300))
    d = DeadTime(delay, dt)
    stream = np.array([d.step(v)[0] for v in x])
    np.testing.assert_allclose(stream, DeadTime.shift(x, delay, dt), rtol=0, atol=1e-12)
    t = np.arange(x.size) * dt  # and both are x(t - delay) by linear interpolation, first value held
    np.testing.assert_allclose(stream, np.interp(t - delay, t, x), atol=1e-12)


def test_dead_time_errors_and_negative_shift():
    with pytest.raises(ConfigError, match="negative delay"):
        DeadTime(-0.01, 0.01)
    with pytest.raises(ConfigError, match="dt must be > 0"):
        DeadTime(0.01, 0.0)
    x = np.arange(10.0)
    np.testing.assert_allclose(DeadTime.shift(x, -0.02, 0.01), np.minimum(x + 2, 9))


def test_lag_step_response_is_exact():
    tau, dt = 0.08, 1e-3
    lag = FirstOrderLag(tau, dt)
    y = np.array([lag.step(1.0)[0] for _ in range(400)])
    k = np.arange(1, 401)
    np.testing.assert_allclose(y, 1 - np.exp(-k * dt / tau), rtol=0, atol=1e-12)


@pytest.mark.parametrize("tau", [0.0, 0.02, 0.3])
def test_series_lag_equals_the_stream_read_before_each_step(tau):
    dt = 0.01
    x = RNG.normal(size=200)
    lag = FirstOrderLag(tau, dt)
    lag.reset(x[0])
    stream = []
    for v in x:
        stream.append(lag.value[0])
        lag.step(v)
    np.testing.assert_allclose(FirstOrderLag.series(x, tau, dt), stream, atol=1e-12)


def test_pade_is_all_pass_with_the_delay_phase_at_low_frequency():
    T = 0.1
    a, b, c, d = pade_filter(T)
    for w in (0.1, 1.0, 3.0):
        h = c * b / (1j * w - a) + d
        assert abs(h) == pytest.approx(1.0, rel=1e-12)
        assert np.angle(h) == pytest.approx(-w * T, rel=0.02 if w * T < 0.35 else 0.2)
    with pytest.raises(ConfigError):
        pade_filter(0.0)


def test_discretise_matches_scipy(sedan):
    A, B, C, D = linear_matrices(sedan, 25.0)
    Ad, Bd = discretise(A, B, 0.01)
    ref = cont2discrete((A, B, C, D), 0.01, method="zoh")
    np.testing.assert_allclose(Ad, ref[0], atol=1e-12)
    np.testing.assert_allclose(Bd, ref[1], atol=1e-12)


def test_input_filter_keeps_dc_gain_and_adds_the_filter_pole(sedan):
    A, B, C, D = linear_matrices(sedan, 25.0)
    A2, B2, C2, D2 = append_input_filter(A, B, C, D, (-1 / 0.05, 1 / 0.05, 1.0, 0.0))
    dc = C @ -np.linalg.solve(A, B[:, 0]) + D[:, 0]
    np.testing.assert_allclose(C2 @ -np.linalg.solve(A2, B2[:, 0]) + D2[:, 0], dc, rtol=1e-10, atol=1e-12)
    assert np.min(np.abs(np.linalg.eigvals(A2) + 20.0)) < 1e-9


def test_body_matrices_equal_the_paper_stability_derivatives(sedan):
    """The slip-and-force builder gives exactly the Y_*, N_*, L_* form of paper eq. 1-4."""
    vx = np.array([8.0, 23.6, 40.0])
    A, B, _ = body_matrices(sedan, vx)
    d = stability_derivatives(sedan, vx)
    M, mh = sedan.mass, sedan.sprung_mass * sedan.roll_arm
    for i, v in enumerate(vx):
        F = np.array([[d["Y_v"][i], d["Y_r"][i] - M * v, 0, d["Y_phi"][i]],
                      [d["N_v"][i], d["N_r"][i], 0, d["N_phi"][i]],
                      [0, mh * v, d["L_p"][i], d["L_phi"][i]], [0, 0, 1, 0]])
        E = np.array([d["Y_delta"][i], d["N_delta"][i], 0, 0])
        P = mass_matrix(sedan)
        np.testing.assert_allclose(P @ A[i], F, rtol=1e-10, atol=1e-8 * np.abs(F).max())
        np.testing.assert_allclose(P @ B[i, :, 0], E, rtol=1e-10, atol=1e-9)


def test_relaxed_body_tends_to_the_plain_one(sedan):
    A, B, _ = body_matrices(sedan, 25.0)
    Ar, Br, states = body_matrices(sedan, 25.0, relaxation_length=1e-4)
    assert states[-2:] == ("slip_front_lag", "slip_rear_lag")
    g = -np.linalg.solve(A, B)
    gr = -np.linalg.solve(Ar, Br)
    np.testing.assert_allclose(gr[:4], g, rtol=1e-9, atol=1e-12)


def test_effect_chain_answers_per_stage(sedan):
    chain = EffectChain(effects_of({"steering_dead_time": {"dead_time": 0.04}, "steering_lag": {"time_constant": 0.05},
                                    "tire_relaxation": {"relaxation_length": 0.4}, "roll_gravity": {},
                                    "tire_saturation": {"friction": 0.8}}))
    assert chain.steer_delay == pytest.approx(0.04) and chain.steer_lags == (0.05,)
    assert chain.relaxation_length == pytest.approx(0.4) and chain.nonlinear
    assert chain.vehicle(sedan).friction == 0.8
    assert [e.name for e in chain.vehicle_part()] == ["steering_dead_time", "steering_lag", "tire_saturation",
                                                       "tire_relaxation"]
    assert not chain.linear_part().nonlinear
    # the stream and the series of the steer path agree sample for sample
    dt = 0.001
    steer = np.sin(np.arange(2000) * dt * 6.0)
    path = chain.steer_stream(dt, 1)
    stream = np.array([path.step(s)[0] for s in steer])
    np.testing.assert_allclose(stream, chain.steer_series(steer, dt), atol=1e-12)
    sig = chain.sensor_signals({"ay": np.zeros(2), "roll": np.full(2, 0.01), "yaw_rate": np.zeros(2),
                                "roll_rate": np.zeros(2), "yaw_acc": np.zeros(2)})
    np.testing.assert_allclose(sig["ay"], 9.80665 * np.sin(0.01))
    with pytest.raises(ConfigError, match="negative dead time"):
        EffectChain(effects_of({"steering_dead_time": {"dead_time": -0.02}})).steer_stream(dt, 1)
