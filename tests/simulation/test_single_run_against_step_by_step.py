"""The single-run fast paths give the numbers of the step-by-step code they replace.

Each reference below is a frozen copy of the code as it was before it was
vectorised (one interpolation and one ``_step`` per ECU step, etc.); the
tests compare bit for bit where the arithmetic is the same.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import diagbench.simulation.pipeline as B
from diagbench.core.errors import ConfigError
from diagbench.simulation.scenario import load_scenario
from observers.bank import ObserverBank
from observers.grid import interpolate
from vehicle_models.params import load_vehicle
from tests.paths import SCENARIOS as SCENARIOS_DIR

SCENARIOS = sorted(p for p in SCENARIOS_DIR.glob("*.yaml")
                   if not p.name.startswith("study_"))  # the scenarios (studies are other files)


# ------------------------------------------------------------------ frozen references
def _ref_interpolate(grid, table, speed, what="observer"):
    """schedule.interpolate as it was (per call: check, search, weights, blend)."""
    speed = np.asarray(speed, dtype=float)
    if speed.ndim == 0:
        speed = speed[None]
    lo, hi = grid[0], grid[-1]
    tol = 1e-9 * max(1.0, hi)
    if np.any(~np.isfinite(speed)) or np.any(speed < lo - tol) or np.any(speed > hi + tol):
        bad = speed[~np.isfinite(speed) | (speed < lo - tol) | (speed > hi + tol)][0]
        raise ConfigError(f"{what}: speed {bad:.4g} m/s is outside the scheduling grid [{lo:g}, {hi:g}] m/s; "
                          "widen the observer's speed_range")
    s = np.clip(speed, lo, hi)
    i = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, grid.size - 2)
    w = (s - grid[i]) / (grid[i + 1] - grid[i])
    w = w.reshape(w.shape + (1,) * (table.ndim - 1))
    return (1.0 - w) * table[i] + w * table[i + 1]


def _ref_bank_run(bank, y, steer, speed, x0=None):
    """ObserverBank.run as it was: interpolate every table and update every observer, one ECU step at a time."""
    y, steer, speed = (np.asarray(a, dtype=float) for a in (y, steer, speed))
    n, T = steer.shape
    bank.reset(n, x0)
    xhat = bank.steady_state(steer[:, 0], speed[:, 0]) if x0 is None else bank.state
    has_offset = bool(np.any(bank.offset != 0.0))
    prev = None
    out = np.empty((n, T, 3, 3))
    for k in range(T):
        m = {name: _ref_interpolate(bank.grid, t, speed[:, k], "observer bank") for name, t in bank._tables.items()}
        yk, u = y[:, k], steer[:, k]
        if has_offset:
            yk = yk - bank.offset
        if prev is None:
            xbar = xhat
        else:
            Ad, Bd, up = prev
            xbar = np.einsum("nokl,nol->nok", Ad, xhat) + Bd[..., 0] * up[:, None, None]
        innov = yk - np.einsum("nol,nol->no", m["Ci"][:, :, 0, :], xbar) - m["Di"][:, :, 0, 0] * u[:, None]
        xhat = xbar + m["M"][..., 0] * innov[..., None]
        yhat = np.einsum("nojl,nol->noj", m["C"], xhat) + m["D"][..., 0] * u[:, None, None]
        if has_offset:
            yhat = yhat + bank.offset
        out[:, k] = yhat
        prev = (m["Ad"], m["Bd"], u)
    return out, xhat


# ------------------------------------------------------------------ observer bank
def test_interpolate_unchanged():
    rng = np.random.default_rng(3)
    grid = np.cumsum(rng.uniform(0.2, 1.0, 12)) + 3.0
    table = rng.standard_normal((12, 3, 5, 2))
    speed = rng.uniform(grid[0], grid[-1], 50)
    speed[:3] = grid[[0, 5, -1]]  # on the grid points, both ends
    assert np.array_equal(interpolate(grid, table, speed), _ref_interpolate(grid, table, speed))
    assert np.array_equal(interpolate(grid, table, 7.3), _ref_interpolate(grid, table, 7.3))
    for bad in (np.nan, grid[-1] + 1.0, grid[0] - 1.0):
        with pytest.raises(ConfigError, match="outside the scheduling grid"):
            interpolate(grid, table, [grid[1], bad])


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_bank_run_bit_identical_on_shipped_scenarios(path):
    sc = load_scenario(path).replace(duration=4.0)
    if sc.diagnosis.method != "paper":
        sc = sc.replace(method="paper")
    bank = B.preflight(sc)
    res = B.simulate(sc, 2)
    y = res.measured_array()
    got = bank.run(y, res.steer, res.speed)
    state, prev = bank.state.copy(), bank._prev
    want, want_state = _ref_bank_run(bank, y, res.steer, res.speed)
    assert np.array_equal(got, want)
    assert np.array_equal(res.estimates, want)  # what simulate returned
    assert np.array_equal(state, want_state)
    assert np.array_equal(prev[2], res.steer[:, -1])


def test_bank_run_bit_identical_with_different_speeds_offset_and_blocks(monkeypatch):
    """Runs at different, varying speeds, a known sensor offset, a prior, and blocks of a few steps."""
    import observers.bank as ob

    v = load_vehicle("sedan")
    bank = ObserverBank(v, None, 0.01, speed_range=(8.0, 35.0),
                        effects={"sensor_bias": {"yaw_rate": 0.01}, "steering_lag": {"time_constant": 0.04}})
    assert bank._has_offset
    rng = np.random.default_rng(7)
    n, T = 5, 230
    t = np.arange(T) * 0.01
    speed = np.clip(10.0 + 20.0 * rng.uniform(size=(n, 1)) * (0.5 + 0.5 * np.sin(t)), 8.0, 35.0)
    steer = 0.03 * np.sin(2.0 * t + rng.uniform(0, 6, (n, 1)))
    y = rng.normal(0.0, 0.2, (n, T, 3))
    x0 = rng.normal(0.0, 0.01, (n, 4))
    want, _ = _ref_bank_run(bank, y, steer, speed)
    want0, _ = _ref_bank_run(bank, y, steer, speed, x0=x0)
    for rows in (4096, 7, 1):  # one block, blocks that cut runs apart (7 < 2 n), one step per block
        monkeypatch.setattr(ob, "_RUN_ROWS", rows)
        assert np.array_equal(bank.run(y, steer, speed), want)
        assert np.array_equal(bank.run(y, steer, speed, x0=x0), want0)
    # after run, step() continues as the step-by-step code would
    monkeypatch.setattr(ob, "_RUN_ROWS", 4096)
    bank.run(y[:, :-1], steer[:, :-1], speed[:, :-1])
    last = bank.step({s: y[:, -1, i] for i, s in enumerate(("ay", "yaw_rate", "roll_rate"))}, steer[:, -1],
                     speed[:, -1])
    assert np.array_equal(last, want[:, -1])


def test_bank_run_speed_outside_grid_names_the_first_bad_speed():
    bank = ObserverBank(load_vehicle("sedan"), None, 0.01, speed_range=(10.0, 20.0))
    n, T = 2, 50
    speed = np.full((n, T), 15.0)
    speed[1, 20], speed[0, 30] = 31.0, 2.0  # step 20 comes first
    y, steer = np.zeros((n, T, 3)), np.zeros((n, T))
    with pytest.raises(ConfigError, match="speed 31 m/s is outside"):
        bank.run(y, steer, speed)
    with pytest.raises(ConfigError, match="speed 31 m/s is outside"):
        _ref_bank_run(bank, y, steer, speed)
    assert bank.run(np.zeros((n, 0, 3)), np.zeros((n, 0)), np.zeros((n, 0))).shape == (n, 0, 3, 3)


# ------------------------------------------------------------------ observer bank design
def _ref_spectral_radius(bank):
    """check_interpolated_stability as it was: the model between the grid speeds discretised on its own."""
    from observers.design import discretise
    from vehicle_models.effects import augmented_matrices

    mids = 0.5 * (bank.grid[:-1] + bank.grid[1:])
    m = augmented_matrices(bank.vehicle, mids, bank.effects, pade=True)
    Ad = discretise(m.A, m.B, bank.dt)[0]
    out = {}
    for i, s in enumerate(("ay", "yaw_rate", "roll_rate")):
        F = (np.eye(bank.n_states) - bank.observers[s].at(mids)["M"] @ m.C[:, [i]]) @ Ad
        out[s] = float(np.abs(np.linalg.eigvals(F)).max(axis=1).max())
    return out


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")  # the low-speed Kalman design near 4 m/s
@pytest.mark.parametrize("effects", [None, {"steering_lag": {"time_constant": 0.04}, "sensor_bias": {"ay": 0.1},
                                            "sensor_delay": {"ay": 0.02, "yaw_rate": 0.0, "roll_rate": 0.01}}])
def test_bank_design_in_one_pass_unchanged(effects):
    from observers.model import tabulate_model

    v = load_vehicle("sedan")
    bank = ObserverBank(v, None, 0.01, speed_range=(4.0, 30.0), effects=effects)
    alone = tabulate_model(v, bank.grid, 0.01, bank.effects)
    together = tabulate_model(v, bank.grid, 0.01, bank.effects, extra=0.5 * (bank.grid[:-1] + bank.grid[1:]))
    for k in ("A", "B", "C", "D", "Ad", "Bd", "offset"):
        assert np.array_equal(alone[k], together[k]), k
    assert alone["states"] == together["states"] and alone["output_states"] == together["output_states"]
    for k in ("Ad", "M", "C"):
        assert np.array_equal(bank._tables[k], np.stack([getattr(bank.observers[s], k)
                                                         for s in ("ay", "yaw_rate", "roll_rate")], axis=1))
    assert bank.spectral_radius == _ref_spectral_radius(bank)
    bank._between = None  # recomputed on its own when not tabulated with the grid
    assert bank.check_interpolated_stability() == _ref_spectral_radius(bank)


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_low_speed_structure_memo_gives_the_computed_speeds():
    """unhealthy_speed is remembered by its inputs: the same value as computing it, a new one for new inputs."""
    import observers.lowspeed as S
    from observers.poles import DEFAULT_POLES, observer_poles

    v = load_vehicle("sedan")
    noisy = v.replace(sensors={**v.sensors, "ay": replace(v.sensors["ay"], noise_std=4.0 * v.sensors["ay"].noise_std)})
    p = observer_poles(DEFAULT_POLES["yaw_rate"], ("vy", "yaw_rate", "roll_rate", "roll"), dt=0.01)
    got = []
    for veh in (v, noisy, v):
        for sensor in ("ay", "yaw_rate"):
            got.append(S.unhealthy_speed(veh, sensor, p, 0.01))
    fresh = []
    for veh in (v, noisy, v):
        for sensor in ("ay", "yaw_rate"):
            S._MEMO.clear()
            fresh.append(S.unhealthy_speed(veh, sensor, p, 0.01))
    assert got == fresh
    assert len({repr(veh) for veh in (v, noisy)}) == 2
    S._MEMO.clear()
    a = ObserverBank(v, None, 0.01, speed_range=(3.0, 15.0))
    b = ObserverBank(v, None, 0.01, speed_range=(3.0, 15.0))  # from the memo
    assert [a.observers[s].switch_speed for s in a.observers] == [b.observers[s].switch_speed for s in b.observers]
    for k in a._tables:
        assert np.array_equal(a._tables[k], b._tables[k])


def test_single_run_of_the_benchmark_scenario_unchanged():
    """``simulate(sc, 1)`` of the ten-second yaw-rate fault: estimates and decisions as the frozen bank gives."""
    from diagbench.diagnosis.methods import evaluate

    sc = load_scenario(SCENARIOS[0].parent / "paper_yaw_rate_fault.yaml").replace(duration=10.0)
    res = B.simulate(sc, 1)
    bank = B.preflight(sc)
    want, _ = _ref_bank_run(bank, res.measured_array(), res.steer, res.speed)
    assert np.array_equal(res.estimates, want)
    ref = evaluate(sc.diagnosis, res.measured_array(), want)
    assert np.array_equal(res.residuals.decision, ref.decision)
    assert res.metrics[0]["isolated_sensor"] == "yaw_rate"


# ------------------------------------------------------------------ plant outputs at the recorded samples
def _ref_recorded_outputs(plant, t_rec, x_rec, u_rec, signals, chunk=16384):
    """integrate._recorded_outputs as it was: chunks along time for every plant."""
    n, R = x_rec.shape[:2]
    names = list(plant.state_names)
    step = max(1, chunk // max(n, 1))
    rec = {}
    for a in range(0, max(R, 1), step):
        b = min(a + step, R)
        out = plant.outputs(t_rec[a:b], x_rec[:, a:b], u_rec[:, a:b])
        if not rec:
            keys = list(out) + names if signals is None else list(signals)
            rec = {key: np.empty((n, R)) for key in keys}
        for key, arr in rec.items():
            arr[:, a:b] = out[key] if key in out else x_rec[:, a:b, names.index(key)]
    return rec


@pytest.mark.parametrize("case", ["one vehicle", "a vehicle per run", "relaxation", "linear", "long"])
def test_recorded_outputs_unchanged(case, monkeypatch):
    import vehicle_models.integrate as I
    from vehicle_models.plant import LinearPlant, NonlinearPlant

    v = load_vehicle("sedan")
    n, R = 40, 300
    if case == "one vehicle":
        plant = NonlinearPlant(v)
    elif case == "a vehicle per run":
        plant = NonlinearPlant([v.replace(mass=v.mass + 10.0 * i) for i in range(n)])
    elif case == "relaxation":
        plant = NonlinearPlant(v, relaxation_length=np.linspace(0.0, 0.5, n))
    elif case == "linear":
        plant = LinearPlant(v)
    else:
        plant, n, R = NonlinearPlant(v), 3, 700
        monkeypatch.setattr(I, "_CHUNK", 512)  # records longer than a chunk: cut along time
    rng = np.random.default_rng(5)
    x = rng.normal(0.0, 0.05, (n, R, plant.n_states))
    u = np.stack([rng.normal(0.0, 0.03, (n, R)), rng.uniform(15.0, 30.0, (n, R))], axis=-1)
    t = np.arange(R) * 0.01
    for signals in (None, B.TRUE_SIGNALS + ("X", "Y", "yaw", "yaw_acc", "roll_acc")):
        got = I._recorded_outputs(plant, t, x, u, signals)
        want = _ref_recorded_outputs(plant, t, x, u, signals, I._CHUNK)
        assert list(got) == list(want)
        for k in want:
            assert np.array_equal(got[k], want[k]), k
    monkeypatch.setattr(I, "_CHUNK", 2 * R)  # several blocks of (two) runs, or of time
    got = I._recorded_outputs(plant, t, x, u, None)
    for k, w in _ref_recorded_outputs(plant, t, x, u, None).items():
        assert np.array_equal(got[k], w), k
