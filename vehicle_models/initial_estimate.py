"""The initial state of a model on one piece of a log: the steady-state match (:func:`initial_state`) and
the windowed least-squares estimate (:func:`estimate_initial_state`, MATLAB's ``findstates``).

Used by :mod:`vehicle_models.response` (``initial="steady"`` and ``"estimate"``).
"""
from __future__ import annotations

import numpy as np

from vehicle_models.cg_response import (
    forced_response, free_responses, nonlinear_cg, sample_step, sensor_readings, speed_grid,
)
from vehicle_models.effects.chain import input_signals
from vehicle_models.effects import EffectChain

__all__ = ["initial_state", "estimate_initial_state", "INITIAL_WINDOW"]

#: samples averaged for the steady-state start (and the prior of the windowed estimate)
INITIAL_SAMPLES = 5
#: seconds at the start of each piece over which the initial state is estimated
INITIAL_WINDOW = 2.0
#: weight of the pull toward the steady-state match, per typical state size (one data sample weighs ~1)
PRIOR_WEIGHT = 1e-3
#: most Gauss-Newton steps refining a nonlinear model's initial state on the plant
GN_ITERATIONS = 6
#: a step that changes the window's weighted output by less than this share of its residual ends them
_GN_TOL = 0.01
#: finite-difference step of those steps [SI state units]
_GN_STEP = 1e-6
#: typical output noise [SI] weighting the initial-state match (a_y, yaw rate, roll rate)
_Y_SCALE = np.array([0.1, 0.005, 0.005])
#: typical state magnitudes [SI] for the steady-state weight (vy, r, p, phi; others 0.02)
_X_SCALE = {"vy": 0.5, "yaw_rate": 0.1, "roll_rate": 0.05, "roll": 0.02}


def initial_state(vehicle, chain: EffectChain, steer0: float, speed0: float, y0) -> np.ndarray:
    """The state of the linear model that matches measured outputs and is nearest to steady state.

    Minimises ``|W_y (C x + D delta0 - y0)|^2 + |W_d (A x + B delta0)|^2``: the
    outputs ``ay, yaw_rate, roll_rate`` weighted by their typical noise, the
    state derivatives by their typical size, so a log that starts in a steady
    turn starts the model in that turn (exact for data from the model itself).
    This is the ``steady`` start (``initial="steady"``) and the prior of the
    windowed estimate (:func:`estimate_initial_state`).

    Parameters
    ----------
    vehicle : VehicleParams
    chain : EffectChain
        The vehicle part of the model (its linear form is used).
    steer0 : float
        Road-wheel angle at the start [rad].
    speed0 : float
        Speed at the start [m/s].
    y0 : (3,) array
        Measured ``ay, yaw_rate, roll_rate`` at the start (NaN: not used).

    Returns
    -------
    (n,) array
        In the state order of ``chain.linear_part().observer_model(vehicle, speed0, pade=False)``.
    """
    m = chain.linear_part().observer_model(vehicle, float(speed0), pade=False)
    A, B, C, D = m.A, m.B[:, 0], m.C, m.D[:, 0]
    steer0 = float(steer0) - float(getattr(m, "input_offset", 0.0))  # what the vehicle is driven with
    xs = _state_scale(m)
    d_scale = np.abs(A) @ xs + np.abs(B) * 0.02
    ok = np.isfinite(np.asarray(y0, float))
    wy = 1.0 / _Y_SCALE[ok]
    wd = 1.0 / np.maximum(d_scale, 1e-9)
    M = np.vstack([wy[:, None] * C[ok], wd[:, None] * A])
    rhs = np.concatenate([wy * (np.asarray(y0, float)[ok] - D[ok] * steer0), -wd * B * steer0])
    return np.linalg.lstsq(M, rhs, rcond=None)[0]


def _state_scale(m) -> np.ndarray:
    return np.array([_X_SCALE.get(s, 0.02) for s in m.states])


def _ls_rows(y_w, base_w, basis_w, scale):
    """Weighted least-squares rows of ``y = base + basis x`` over finite samples: (M, k), (M,)."""
    r = (y_w - base_w) / scale  # (W, 3)
    F = np.moveaxis(basis_w, 0, -1) / scale[:, None]  # (W, 3, k)
    ok = np.isfinite(r) & np.all(np.isfinite(F), axis=-1)
    return F[ok], r[ok]


def _solve(M, rhs, prior, prior_w):
    """Least squares with a weak pull toward ``prior`` (directions the window does not see)."""
    Mx = np.vstack([M, np.diag(prior_w)])
    bx = np.concatenate([rhs, prior_w * prior])
    if not (np.all(np.isfinite(Mx)) and np.all(np.isfinite(bx))):
        return prior.copy()
    return np.linalg.lstsq(Mx, bx, rcond=None)[0]


def _scale(y) -> np.ndarray:
    """Per-signal weight of the initial-state fit: the signal's spread (at least its typical noise)."""
    with np.errstate(invalid="ignore"):
        sd = np.array([np.nanstd(y[:, i]) if np.isfinite(y[:, i]).any() else np.nan for i in range(3)])
    return np.where(np.isfinite(sd) & (sd > _Y_SCALE), sd, _Y_SCALE)


def window_samples(t) -> int:
    """Samples of the initial-state window (:data:`INITIAL_WINDOW`) of a piece, at least 2."""
    return int(min(t.size, max(2, round(INITIAL_WINDOW / sample_step(t)) + 1)))


def steady_prior(vehicle, chain, steer, speed, y):
    """The steady-state match of the first samples (:func:`initial_state`) and its weight per state."""
    head = np.asarray(y, float)[:INITIAL_SAMPLES]
    ok = np.isfinite(head)
    y0 = np.where(ok.any(axis=0), np.where(ok, head, 0.0).sum(axis=0) / np.maximum(ok.sum(axis=0), 1), np.nan)
    m = chain.linear_part().observer_model(vehicle, float(speed[0]), pade=False)
    return initial_state(vehicle, chain, steer[0], speed[0], y0), PRIOR_WEIGHT / _state_scale(m)


def _linear_estimate(chain, forced_w, free_w, dt, extra_w, y_w, scale, prior):
    """Windowed least-squares initial state of one variant (linear superposition through its sensors)."""
    k = free_w.shape[0]
    stack = np.concatenate([forced_w[None], forced_w[None] + free_w])  # (k+1, W, 6)
    ys = sensor_readings(chain, stack, dt, {n: np.broadcast_to(a, stack.shape[:2]) for n, a in extra_w.items()})
    M, rhs = _ls_rows(y_w, ys[0], ys[1:] - ys[0], scale)
    if M.shape[0] < k:
        return prior[0]
    return _solve(M, rhs, *prior)


def estimate_initial_state(vehicle, effects, t, steer, speed, y, intersample: str = "foh") -> np.ndarray:
    """Initial state of one piece by least squares over its first :data:`INITIAL_WINDOW` seconds.

    The model's output over the window is its forced response (from rest,
    driven by the measured steer and speed) plus its free response from the
    initial state ``x0``; both go through the measurement chain (lever arm,
    offsets, latencies), so ``x0`` solves the linear least-squares problem
    ``min |W (y - y_forced - F x0)|^2`` with each signal weighted by its
    spread, as MATLAB's ``findstates`` does.  A weak pull toward the
    steady-state match of the first samples (:func:`initial_state`) fixes
    directions the window does not excite.  For a nonlinear model (tyre
    saturation) the linear estimate is refined by :data:`GN_ITERATIONS`
    Gauss-Newton steps on the nonlinear plant over the same window.

    Parameters
    ----------
    vehicle : VehicleParams
    effects : EffectChain or sequence of Effect
        The whole model (vehicle part and measurement chain).
    t, steer, speed : (T,) arrays
        One piece: time [s] (uniform), road-wheel angle [rad], speed [m/s].
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (NaN: not used).
    intersample : {"foh", "zoh"}
        As in :func:`~vehicle_models.response.simulate_models`.

    Returns
    -------
    (n,) array
        In the state order of ``chain.linear_part().observer_model(vehicle, speed[0], pade=False)``.
    """
    chain = effects if isinstance(effects, EffectChain) else EffectChain(effects)
    t, steer, speed, y = (np.asarray(a, float) for a in (t, steer, speed, y))
    cases = [(vehicle, chain.vehicle_part())]
    if chain.nonlinear:
        return nonlinear_estimates(cases, [chain], t, steer, speed, y, intersample)[0]
    grid = speed_grid(speed)
    W = window_samples(t)
    forced = forced_response(cases, t, steer, speed, grid, intersample)
    free = free_responses(cases, t, speed, grid, W, intersample)
    return linear_estimates(cases, [chain], forced, free, t, steer, speed, y)[0]


def linear_estimates(cases, chains, forced, free, t, steer, speed, y):
    """Windowed initial states of linear variants from their forced and free responses (list of (k,))."""
    dt, W = sample_step(t), window_samples(t)
    scale = _scale(y)
    extra = input_signals(steer[:W], speed[:W], dt)
    return [_linear_estimate(chain, forced[i][:W], free[i][:, :W], dt, extra, y[:W], scale,
                             steady_prior(v, vpart, steer, speed, y))
            for i, ((v, vpart), chain) in enumerate(zip(cases, chains))]


def nonlinear_estimates(cases, chains, t, steer, speed, y, intersample="foh"):
    """Initial states of nonlinear variants: the linear parts' estimate, then Gauss-Newton on the plant."""
    W = window_samples(t)
    tw, sw, vw, yw = t[:W], steer[:W], speed[:W], y[:W]
    lin = [(v, c.linear_part()) for v, c in cases]
    grid = speed_grid(vw)
    x0s = linear_estimates(lin, chains, forced_response(lin, tw, sw, vw, grid, intersample),
                            free_responses(lin, tw, vw, grid, W, intersample), tw, sw, vw, yw)
    return _refine_nonlinear(cases, chains, tw, sw, vw, yw, _scale(y), x0s, input_signals(sw, vw, sample_step(t)),
                             intersample)


def _refine_nonlinear(cases, chains, t, steer, speed, y, scale, x0s, extra, intersample="foh"):
    """Gauss-Newton steps of the initial states on the nonlinear plant over the window.

    All variants step together (one batched plant run per iteration); a
    variant stops when its step no longer lowers the window's cost (the step
    is then undone) or changes its output by less than :data:`_GN_TOL`.
    """
    dt = sample_step(t)
    x0s = [np.asarray(x, float) for x in x0s]
    cost = [np.inf] * len(x0s)
    prev = list(x0s)
    active = list(range(len(x0s)))
    for _ in range(GN_ITERATIONS + 1):
        if not active:
            break
        rep, starts = [], []
        for i in active:
            x = x0s[i]
            rep += [cases[i]] * (x.size + 1)
            starts += [x] + [x + _GN_STEP * np.eye(x.size)[j] for j in range(x.size)]
        with np.errstate(over="ignore", invalid="ignore"):
            cg = nonlinear_cg(rep, t, steer, speed, starts, intersample)
        pos, still = 0, []
        for i in active:
            x, k = x0s[i], x0s[i].size
            ys = sensor_readings(chains[i], cg[pos:pos + k + 1], dt,
                          {n: np.broadcast_to(a, (k + 1, t.size)) for n, a in extra.items()})
            pos += k + 1
            M, rhs = _ls_rows(y, ys[0], (ys[1:] - ys[0]) / _GN_STEP, scale)
            c = float(rhs @ rhs) if np.all(np.isfinite(rhs)) else np.inf
            if not c < cost[i]:  # no better than the last step: keep the last state
                x0s[i] = prev[i]
                continue
            cost[i], prev[i] = c, x
            if M.shape[0] < k or not (np.all(np.isfinite(M)) and np.isfinite(c)):
                continue
            dx = np.linalg.lstsq(M, rhs, rcond=None)[0]
            x0s[i] = x + dx
            if np.linalg.norm(M @ dx) > _GN_TOL * np.sqrt(max(c, 1e-300)):
                still.append(i)
        active = still
    return x0s
