"""The observer bank built on the vehicle's model effects (observers/ + vehicle_models.effects)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from diagbench.core.errors import ConfigError, ObservabilityError
from observers.bank import SENSORS, ObserverBank
from observers.config import bank_from_config
from observers.poles import default_extra_poles
from vehicle_models.effects import augmented_matrices, effects_of
from vehicle_models.linear import OUTPUTS, STATES
from vehicle_models.params import load_vehicle

DT = 0.01
VX = 25.0  # a grid speed of speed_range (24, 26): placement there is exact
RANGE = (24.0, 26.0)
BODY = [-15.0, -18.0, -21.0, -24.0]
POLES = {s: BODY for s in SENSORS}
#: effects whose linear form is exact (the augmented model is the plant itself)
EXACT = {
    "steering_lag": {"steering_lag": {"time_constant": 0.06}},
    "tire_relaxation": {"tire_relaxation": {"relaxation_length": 0.6}},
    "accel_lever_arm": {"accel_lever_arm": {"x": 0.8}},
    "roll_gravity": {"roll_gravity": {}},
    "sensor_bias": {"sensor_bias": {"ay": 0.3, "yaw_rate": 0.02, "roll_rate": -0.015}},
}
ALL_EXACT = {k: v for e in EXACT.values() for k, v in e.items()}



@pytest.fixture(scope="module")
def plain(sedan):
    """The bank without effects (the 4-state model of the paper)."""
    return ObserverBank(sedan, POLES, DT, RANGE, effects={})


def steer_signal(T, amp=0.02, seed=0):
    t = np.arange(T) * DT
    ph = np.random.default_rng(seed).uniform(0, 6, 2)
    return amp * (np.sin(2 * np.pi * 0.7 * t + ph[0]) + 0.5 * np.sin(2 * np.pi * 1.9 * t + ph[1]))


def simulate(v, effects, steer, vx=VX, x0=None, delay_steps=0):
    """Exact ZOH simulation of the augmented model (pade=False) with an exact integer-sample input delay."""
    m = augmented_matrices(v, vx, effects_of(effects), pade=False)
    Ad, Bd, *_ = cont2discrete((m.A, m.B, m.C, m.D), DT, method="zoh")
    T, n = steer.size, m.A.shape[0]
    u = np.concatenate([np.zeros(delay_steps), steer])[:T]
    x = np.zeros(n) if x0 is None else np.resize(np.asarray(x0, float), n)
    y = np.zeros((T, 3))
    for k in range(T):
        y[k] = m.C @ x + m.D[:, 0] * u[k] + m.offset
        x = Ad @ x + Bd[:, 0] * u[k]
    return y


def run(bank, y, steer, vx=VX):
    return bank.run(y[None], steer[None], np.full((1, steer.size), vx))[0]  # (T, 3 observers, 3 outputs)


# ------------------------------------------------------------------ better model, smaller fault-free residuals
@pytest.mark.parametrize("name", list(EXACT) + ["all"])
def test_bank_with_the_effects_estimates_exactly(sedan, plain, name):
    effects = ALL_EXACT if name == "all" else EXACT[name]
    T = 300
    steer = steer_signal(T, seed=len(name))
    y = simulate(sedan, effects, steer, x0=[0.6, 0.1, 0.08, 0.02])
    with_fx = ObserverBank(sedan, POLES, DT, RANGE, effects=effects)
    without = plain
    assert without.n_states == 4
    assert with_fx.n_states == 4 + {"steering_lag": 1, "tire_relaxation": 2, "all": 3}.get(name, 0)
    e_with = np.abs(run(with_fx, y, steer)[200:] - y[200:, None, :])  # residuals of every observer/output
    e_without = np.abs(run(without, y, steer)[200:] - y[200:, None, :])
    amp = np.abs(y[200:]).max(axis=0)
    assert e_with.max() < 1e-8
    # every observer: the missing effect shows as a fault-free residual in at least one of its outputs
    worst = (e_without / amp).max(axis=(0, 2))
    assert worst.min() > 0.05, worst  # measured 0.09 (roll_gravity) .. 0.6 (all) of the amplitude
    assert e_without.max() > 1e5 * e_with.max()


def test_sensor_bias_estimates_what_the_sensor_reads(sedan, plain):
    bias = np.array([0.3, 0.02, -0.015])
    eff = {"sensor_bias": dict(zip(OUTPUTS, bias))}
    T = 120
    steer = steer_signal(T, seed=4)
    y = simulate(sedan, {}, steer) + bias + np.random.default_rng(2).normal(0, 0.01, (T, 3))
    biased = ObserverBank(sedan, POLES, DT, RANGE, effects=eff)
    np.testing.assert_array_equal(biased.offset, bias)
    # bias-aware bank on biased data == plain bank on corrected data, plus the offset on every estimate
    np.testing.assert_allclose(run(biased, y, steer), run(plain, y - bias, steer) + bias, rtol=0, atol=1e-12)


# ------------------------------------------------------------------ poles
def test_augmented_poles_are_exp_p_dt(sedan):
    eff = {"steering_dead_time": {"dead_time": 0.06}, "steering_lag": {"time_constant": 0.05},
           "tire_relaxation": {"relaxation_length": 0.5}}
    bank = ObserverBank(sedan, POLES, DT, RANGE, effects=eff)
    assert bank.states == STATES + ("slip_front_lag", "slip_rear_lag", "steering_lag_state", "steer_pade_state")
    extra = np.array([-30.0, -33.0, -36.0, -39.0])
    for vx in (24.0, VX, 26.0):
        m = augmented_matrices(sedan, vx, effects_of(eff), pade=True)
        Ad = cont2discrete((m.A, m.B, m.C, m.D), DT, method="zoh")[0]  # independent discretisation
        for s in SENSORS:
            obs = bank.observers[s]
            np.testing.assert_allclose(obs.poles, np.r_[BODY, extra])
            g = int(np.argmin(abs(obs.grid - vx)))
            assert obs.grid[g] == vx
            i = OUTPUTS.index(s)
            want = np.sort_complex(np.exp(np.r_[BODY, extra] * DT))
            got = np.sort_complex(np.linalg.eigvals(Ad - obs.L[g] @ m.C[[i]]))
            np.testing.assert_allclose(got, want, atol=1e-8)
            got_curr = np.sort_complex(np.linalg.eigvals((np.eye(8) - obs.M[g] @ obs.Ci[g]) @ obs.Ad[g]))
            np.testing.assert_allclose(got_curr, want, atol=1e-8)
    # between grid speeds the interpolated observers stay stable against the exact augmented plant
    mids = 0.5 * (bank.grid[:-1] + bank.grid[1:])  # where the bank checks (the worst case of linear interpolation)
    for s in SENSORS:
        i = OUTPUTS.index(s)
        rho = []
        for vx, Mk in zip(mids, bank.observers[s].at(mids)["M"]):
            m = augmented_matrices(sedan, vx, effects_of(eff), pade=True)
            Ad = cont2discrete((m.A, m.B, m.C, m.D), DT, method="zoh")[0]
            rho.append(np.abs(np.linalg.eigvals((np.eye(8) - Mk @ m.C[[i]]) @ Ad)).max())
        assert max(rho) < 1.0 and max(rho) == pytest.approx(bank.spectral_radius[s], abs=1e-9)


def test_default_extra_poles_are_distinct_from_the_users():
    np.testing.assert_allclose(default_extra_poles(3), [-30, -33, -36])
    np.testing.assert_allclose(default_extra_poles(2, [-30.5, -15, -18, -21]), [-33, -36])


def test_full_pole_lists_and_wrong_counts(sedan):
    eff = {"tire_relaxation": {"relaxation_length": 0.5}}
    full = [-12 + 3j, -12 - 3j, -16.0, -20.0, -26.0, -45.0]
    bank = ObserverBank(sedan, {"yaw_rate": full}, DT, RANGE, effects=eff)
    obs = bank.observers["yaw_rate"]
    g = int(np.argmin(abs(obs.grid - VX)))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(obs.Ad[g] - obs.L[g] @ obs.Ci[g])),
                               np.sort_complex(np.exp(np.array(full) * DT)), atol=1e-8)
    assert bank_from_config(sedan, bank.to_dict()).to_dict() == bank.to_dict()  # n poles round trip
    with pytest.raises(ConfigError, match=r"observer 'ay' poles: expected 4 poles .* or 6 \(one per observer "
                                          r"state\), got 5"):
        ObserverBank(sedan, {"ay": full[:5]}, DT, RANGE, effects=eff)
    with pytest.raises(ConfigError, match="slip_front_lag, slip_rear_lag"):
        ObserverBank(sedan, {"ay": full[:3]}, DT, RANGE, effects=eff)
    with pytest.raises(ConfigError, match="distinct"):  # a user pole equal to a default extra one
        ObserverBank(sedan, {"ay": full[:4] + [-30.0, -30.0]}, DT, RANGE, effects=eff)


# ------------------------------------------------------------------ dead time
def test_pade_dead_time_reduces_error_against_a_true_delay(sedan, plain):
    T, delay = 600, 5  # 0.05 s, an exact shift of the plant's steer input
    steer = steer_signal(T, amp=0.015, seed=1)
    y = simulate(sedan, {}, steer, delay_steps=delay)
    pade = ObserverBank(sedan, POLES, DT, RANGE, effects={"steering_dead_time": {"dead_time": delay * DT}})
    none = plain
    assert pade.n_states == 5 and pade.states[-1] == "steer_pade_state"
    rms = [np.sqrt(((run(b, y, steer)[200:] - y[200:, None, :]) ** 2).mean(axis=0)) for b in (pade, none)]
    assert (rms[0] < rms[1]).all()  # every observer, every output
    assert rms[0].sum() < 0.4 * rms[1].sum()


def test_negative_dead_time_is_not_passed_to_the_observers(sedan, plain):
    T = 100
    steer = steer_signal(T, seed=2)
    y = simulate(sedan, {}, steer) + np.random.default_rng(3).normal(0, 0.02, (T, 3))
    lag = ObserverBank(sedan, POLES, DT, RANGE, effects={"steering_dead_time": {"dead_time": -0.08}})
    none = plain
    assert lag.n_states == 4 and lag.states == STATES
    np.testing.assert_array_equal(run(lag, y, steer), run(none, y, steer))
    assert "steering_dead_time" in lag.to_dict()["effects"]


# ------------------------------------------------------------------ defaults, checks, config
def test_vehicle_effects_are_the_default(sedan):
    eff = {"steering_lag": {"time_constant": 0.05}, "tire_saturation": {"friction": 0.9}, "roll_gravity": {}}
    v = sedan.replace(effects=eff)
    bank = ObserverBank(v, POLES, DT, RANGE)
    assert bank.n_states == 5 and [e.name for e in bank.effects] == ["steering_lag", "tire_saturation", "roll_gravity"]
    assert bank.to_dict()["effects"] == {k: {p: float(x) for p, x in d.items()} for k, d in eff.items()}
    text = bank.describe()
    assert "steering_lag(time_constant=0.05)" in text and "tire_saturation" in text and "not linear" in text
    m = augmented_matrices(v, VX, effects_of(eff), pade=True)
    g = int(np.argmin(abs(bank.grid - VX)))
    np.testing.assert_allclose(bank.observers["ay"].C[g], m.C, rtol=1e-12)  # C_ay[roll] carries +g
    assert bank.observers["ay"].C[g, 0, 3] == pytest.approx(augmented_matrices(v, VX).C[0, 3] + 9.80665)
    again = bank_from_config(v, bank.to_dict())
    assert again.to_dict() == bank.to_dict() and again.n_states == 5
    plain = bank_from_config(v, {"effects": {}}, speed_range=RANGE)  # an explicit empty mapping overrides the vehicle's
    assert plain.n_states == 4 and "effects: none" in plain.describe()
    with pytest.raises(ConfigError, match="did you mean 'steering_lag'"):
        bank_from_config(v, {"effects": {"steering_lagg": {}}})
    bank.reset(2, x0=[0.1, 0.0, 0.0, 0.0])  # a 4-state body prior is accepted, extras start at zero
    assert bank.state.shape == (2, 3, 5) and bank.state[0, 0, 0] == 0.1 and bank.state[0, 0, 4] == 0.0


def test_observability_check_names_the_augmented_states(sedan):
    decoupled = sedan.replace(roll_arm=0.0, ixz=0.0, camber_thrust_front=0.0, roll_steer_rear=0.0)
    with pytest.raises(ObservabilityError, match=r"observer 'ay': .* at v_x = 24 m/s: rank 3 of 5; .*roll"):
        ObserverBank(decoupled, POLES, DT, RANGE, effects={"steering_lag": {"time_constant": 0.05}})


def test_interpolated_stability_check_uses_the_augmented_model(sedan):
    # the check between grid speeds runs on the augmented model: recompute it independently
    from observers.design import discretise

    bank = ObserverBank(sedan, dt_ecu=DT, speed_range=(5.0, 10.0), effects={"steering_lag": {"time_constant": 0.05}})
    assert bank.n_states == 5
    mids = 0.5 * (bank.grid[:-1] + bank.grid[1:])
    m = augmented_matrices(sedan, mids, bank.effects, pade=True)
    Ad = discretise(m.A, m.B, DT)[0]
    for i, s in enumerate(SENSORS):
        F = (np.eye(5) - bank.observers[s].at(mids)["M"] @ m.C[:, [i]]) @ Ad
        assert bank.spectral_radius[s] == pytest.approx(np.abs(np.linalg.eigvals(F)).max(), rel=1e-12)
        assert bank.spectral_radius[s] < 1.0  # the a_y pair nearly unobservable near 7 m/s: low-speed structure
