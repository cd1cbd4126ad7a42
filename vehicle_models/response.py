"""The model's response to given inputs: vehicle + effects driven by a steer and a speed series.

This is what a measurement is compared with (``compare``, ``fit``,
``explain``) and what the observers' linear model does on a scenario's inputs
(the ``linear_*`` signals of a run).  What each effect does comes from
:class:`~vehicle_models.effects.EffectChain`, in two stages:

1. the *vehicle* (steer path, body, tyres) gives the CG signals
   :data:`~vehicle_models.cg_response.CG_SIGNALS`;
2. the *measurement chain* (:meth:`EffectChain.sensor_signals`: lever arm,
   roll gravity, accelerometer height, offsets, latencies) turns them into
   what the sensors read.

Stage 1, linear (no ``tire_saturation``): the chain's linear model with an
exact input shift for the dead time is discretised exactly
(:func:`~vehicle_models.lti.discretise`) on a speed grid and interpolated in
speed at every sample, so speed may vary; negative dead times are allowed
(the logged steer lags the vehicle).  Nonlinear: the plant of
:mod:`vehicle_models.plant` stepped by :func:`~vehicle_models.integrate.run_plant`
with RK4 sub-steps of at most :data:`~vehicle_models.cg_response.MAX_SUBSTEP`.

Stage 1 depends only on the vehicle part, so variants that differ only in
their measurement chain (a candidate sensor offset or latency in ``fit`` and
``explain``) share one simulation (a small cache keyed by the vehicle part and
the inputs).

Segments and initial state: a log cut at gaps is simulated segment by
segment, each from its own initial state.  With the measured outputs ``y``
given, each variant's initial state is estimated for every segment by least
squares over its first :data:`~vehicle_models.initial_estimate.INITIAL_WINDOW` seconds through the model's
free and forced response and its measurement chain
(:func:`~vehicle_models.initial_estimate.estimate_initial_state`, ``initial="estimate"``, the default; MATLAB's
``findstates``), so a log that starts in a turn, mid-manoeuvre or with a steer
step at t = 0 shows no start-up transient, and every candidate model and every
fitted variant gets its own start (no effect wins by repairing the start).
``initial="steady"`` matches only the first samples nearest to steady state
(:func:`~vehicle_models.initial_estimate.initial_state`); ``initial="zero"``, and no ``y``, start from rest.

Linear path: the output is the forced response from rest plus the free
responses from each unit state weighted by the initial state (exact
superposition); both are cached per vehicle part and inputs, so variants that
differ only in their measurement chain still share one simulation.  The free
responses are kept for :data:`FREE_HORIZON` seconds past the window (a stable
model's free response has long decayed by then).

Both paths are batched: :func:`simulate_models` runs several parameter
variants in one call, which is how ``fit`` and ``explain`` get their
finite-difference Jacobians cheaply.

Stage 1 lives in :mod:`vehicle_models.cg_response`, the initial state in
:mod:`vehicle_models.initial_estimate`; this module runs the pieces.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ArgumentError, ConfigError
from diagbench.core.signals import SENSORS

from vehicle_models.cg_response import (
    cache_key, cached, forced_response, free_responses, nonlinear_cg, sample_step, sensor_readings, speed_grid,
)
from vehicle_models.effects.chain import input_signals
from vehicle_models.effects import EffectChain, effects_of
from vehicle_models.initial_estimate import linear_estimates, nonlinear_estimates, steady_prior, window_samples

__all__ = ["simulate_models", "simulate_model", "OUT", "INITIAL_MODES", "INTERSAMPLE"]

OUT = SENSORS
#: how a piece's initial state is chosen when measured outputs are given
INITIAL_MODES = ("estimate", "steady", "zero")
#: how the inputs vary between samples: "foh" linearly (a sampled continuous signal: logs), "zoh" held
INTERSAMPLE = ("foh", "zoh")
#: seconds past the window for which free responses are kept (later: decayed, taken as zero)
FREE_HORIZON = 30.0


def _piece(cases, chains, t, steer, speed, y, initial, intersample="foh"):
    """Outputs (n, T, 3) of every variant on one piece from its initial state."""
    dt = sample_step(t)
    nonlinear = [c.nonlinear for _, c in cases]
    if any(nonlinear) and not all(nonlinear):
        raise ConfigError("variants of one batch must all be linear or all nonlinear")
    estimate = y is not None and initial == "estimate"
    x0s = None
    if y is not None and initial == "steady":
        x0s = [steady_prior(v, vpart, steer, speed, y)[0] for v, vpart in cases]
    if all(nonlinear):
        if estimate:
            x0s = nonlinear_estimates(cases, chains, t, steer, speed, y, intersample)
        keys = [cache_key(v, c, "nonlinear", intersample, t, steer, speed, [] if x0s is None else x0s[i])
                for i, (v, c) in enumerate(cases)]
        cg = np.stack(cached(keys, lambda idx: nonlinear_cg(
            [cases[i] for i in idx], t, steer, speed, None if x0s is None else [x0s[i] for i in idx],
            intersample)))
    else:
        grid = speed_grid(speed)
        cg = forced_response(cases, t, steer, speed, grid, intersample)
        if x0s is not None or estimate:
            H = min(t.size, window_samples(t) + int(round(FREE_HORIZON / dt)))
            free = free_responses(cases, t, speed, grid, H, intersample)
            if estimate:
                x0s = linear_estimates(cases, chains, cg, free, t, steer, speed, y)
            cg = cg.copy()
            for i, x in enumerate(x0s):
                cg[i, :H] += np.einsum("k,kts->ts", x, free[i])
    extra = input_signals(steer, speed, dt)
    out = np.empty((len(cases), t.size, len(OUT)))
    for i, chain in enumerate(chains):
        out[i] = sensor_readings(chain, cg[i], dt, extra)
    return out


def _segments(T: int, segments):
    if segments is None:
        return [(0, T)]
    out = [(int(a), int(b)) for a, b in segments]
    if any(not 0 <= a < b <= T for a, b in out):
        raise ConfigError(f"segments must be (start, stop) index pairs within 0..{T}, got {segments!r}")
    return out


def simulate_models(variants, t, steer, speed, segments=None, y=None, initial: str = "estimate",
                    intersample: str = "foh") -> np.ndarray:
    """Simulate model variants on given inputs.

    Parameters
    ----------
    variants : list of (VehicleParams, sequence of Effect or EffectChain)
        The variants of one batch must be all linear or all nonlinear.
    t : (T,) array
        Time [s], uniform within each segment.
    steer : (T,) array
        Road-wheel angle [rad].
    speed : (T,) array
        Forward speed [m/s] (>= 1 m/s).
    segments : list of (start, stop), optional
        Index ranges simulated separately, each from its own initial state
        (a log cut at gaps); default one segment.
    y : (T, 3) array, optional
        Measured ``ay, yaw_rate, roll_rate``: each segment then starts from
        an initial state matched to the data (``initial``); without it, from rest.
    initial : {"estimate", "steady", "zero"}
        With ``y``: ``estimate`` (default) fits each variant's initial state
        to the first :data:`~vehicle_models.initial_estimate.INITIAL_WINDOW` seconds of every piece
        (:func:`~vehicle_models.initial_estimate.estimate_initial_state`), ``steady`` matches the first
        samples nearest to steady state (:func:`~vehicle_models.initial_estimate.initial_state`), ``zero``
        starts from rest.
    intersample : {"foh", "zoh"}
        How the steer and speed vary between samples (MATLAB's
        ``InterSample``): ``foh`` (default) linearly, as a sampled
        continuous signal does (a logged steering angle): the linear path is
        discretised with a first-order hold, the nonlinear path holds each RK4
        sub-step's midpoint input; ``zoh`` holds each sample until the next
        (what a plant loop driven step by step does, e.g. a scenario's
        plant).  Holding a sampled continuous input lags the model's states
        by half a sample against the data (2-5 % NRMSE at 100 Hz on a
        reference log, and a spurious sensor latency of a few ms).

    Returns
    -------
    (n, T, 3) array
        ``ay, yaw_rate, roll_rate`` of each variant (what the sensors would read).

    Raises
    ------
    ConfigError
        For mixed linear and nonlinear variants, bad segments or a speed below 1 m/s.
    ArgumentError
        For an unknown ``initial`` or ``intersample``.
    """
    if initial not in INITIAL_MODES:
        raise ArgumentError("initial", f"expected one of {', '.join(INITIAL_MODES)}, got {initial!r}")
    if intersample not in INTERSAMPLE:
        raise ArgumentError("intersample", f"expected one of {', '.join(INTERSAMPLE)}, got {intersample!r}")
    t = np.asarray(t, float)
    steer = np.asarray(steer, float)
    speed = np.asarray(speed, float)
    chains = [effs if isinstance(effs, EffectChain) else EffectChain(effs) for _, effs in variants]
    cases = [(v, c.vehicle_part()) for (v, _), c in zip(variants, chains)]
    out = np.full((len(variants), t.size, len(OUT)), np.nan)
    for a, b in _segments(t.size, segments):
        yy = None if y is None else np.asarray(y, float)[a:b]
        out[:, a:b] = _piece(cases, chains, t[a:b], steer[a:b], speed[a:b], yy, initial, intersample)
    return out


def simulate_model(vehicle, t, steer, speed, effects=None, segments=None, y=None, initial: str = "estimate",
                   intersample: str = "foh") -> dict:
    """One model (the vehicle's own ``effects`` unless given) -> dict of output arrays.

    Parameters
    ----------
    vehicle : VehicleParams
    t, steer, speed : (T,) arrays
        As in :func:`simulate_models`.
    effects : sequence of Effect, optional
        Default: the vehicle's own effects.
    segments, y, initial, intersample : optional
        As in :func:`simulate_models`.

    Returns
    -------
    dict
        ``ay, yaw_rate, roll_rate`` -> (T,) arrays.
    """
    effs = effects_of(vehicle.effects) if effects is None else list(effects)
    out = simulate_models([(vehicle, effs)], t, steer, speed, segments=segments, y=y, initial=initial,
                          intersample=intersample)[0]
    return {k: out[:, i] for i, k in enumerate(OUT)}
