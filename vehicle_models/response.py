"""The model's response to given inputs: vehicle + effects driven by a steer and a speed series.

This is what a measurement is compared with (``compare``, ``fit``,
``explain``) and what the observers' linear model does on a scenario's inputs
(the ``linear_*`` signals of a run).  What each effect does comes from
:class:`~vehicle_models.effects.EffectChain`, in two stages:

1. the *vehicle* (steer path, body, tyres) gives the CG signals
   :data:`CG_SIGNALS`;
2. the *measurement chain* (:meth:`EffectChain.sensor_signals`: lever arm,
   roll gravity, accelerometer height, offsets, latencies) turns them into
   what the sensors read.

Stage 1, linear (no ``tire_saturation``): the chain's linear model with an
exact input shift for the dead time is discretised exactly
(:func:`~vehicle_models.lti.discretise`) on a speed grid and interpolated in
speed at every sample, so speed may vary; negative dead times are allowed
(the logged steer lags the vehicle).  Nonlinear: the plant of
:mod:`vehicle_models.plant` stepped by :func:`~vehicle_models.integrate.run_plant`
with RK4 sub-steps of at most :data:`MAX_SUBSTEP`.

Stage 1 depends only on the vehicle part, so variants that differ only in
their measurement chain (a candidate sensor offset or latency in ``fit`` and
``explain``) share one simulation (a small cache keyed by the vehicle part and
the inputs).

Segments and initial state: a log cut at gaps is simulated segment by
segment, each from its own initial state.  With the measured outputs ``y``
given, each segment starts from the state that matches its first samples and
is as close to steady state as the model allows (:func:`initial_state`), so a
log that starts in a turn shows no start-up transient; otherwise from rest.

Both paths are batched: :func:`simulate_models` runs several parameter
variants in one call, which is how ``fit`` and ``explain`` get their
finite-difference Jacobians cheaply.
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

from diagbench.errors import ConfigError
from diagbench.signals import SENSORS

from .effects import EffectChain, effects_of
from .integrate import run_plant
from .lti import DeadTime, discretise

__all__ = ["simulate_models", "simulate_model", "initial_state", "OUT", "CG_SIGNALS", "MAX_SUBSTEP"]

OUT = SENSORS
#: signals of the vehicle part the measurement chain works on
CG_SIGNALS = ("ay", "yaw_rate", "roll_rate", "roll", "yaw_acc", "roll_acc")
#: RK4 sub-step of the nonlinear path [s] (the plant's fastest mode is ~10 rad/s; 5 ms is ample)
MAX_SUBSTEP = 0.005
#: speed grid step of the linear path [m/s]
SPEED_STEP = 0.25
#: samples averaged for the initial state
INITIAL_SAMPLES = 5
#: typical output noise [SI] weighting the initial-state match (a_y, yaw rate, roll rate)
_Y_SCALE = np.array([0.1, 0.005, 0.005])
#: typical state magnitudes [SI] for the steady-state weight (vy, r, p, phi; others 0.02)
_X_SCALE = {"vy": 0.5, "yaw_rate": 0.1, "roll_rate": 0.05, "roll": 0.02}
_CACHE: "OrderedDict[bytes, np.ndarray]" = OrderedDict()
_CACHE_SIZE = 64
#: steps whose interpolated matrices are built at once in the linear path (bounds the memory)
_CHUNK = 1024


def _speed_grid(speed):
    lo, hi = float(np.min(speed)), float(np.max(speed))
    if lo < 1.0:
        raise ConfigError(f"speed drops to {lo:.2f} m/s: the model is not defined below 1 m/s; "
                          "trim the measurement to the driving part")
    n = max(2, int(np.ceil((hi - lo) / SPEED_STEP)) + 1)
    return np.linspace(lo, hi + 1e-9, n)


def _cg_rows(m):
    """Rows of the CG signals (:data:`CG_SIGNALS`) of a vehicle-part model ``m``: (G, 6, n), (G, 6)."""
    G, n = m.A.shape[0], m.A.shape[-1]
    C = np.zeros((G, 6, n))
    D = np.zeros((G, 6))
    C[:, :3] = m.C
    D[:, :3] = m.D[..., 0]
    C[:, 3, 3] = 1.0
    C[:, 4], D[:, 4] = m.A[:, 1], m.B[:, 1, 0]
    C[:, 5], D[:, 5] = m.A[:, 2], m.B[:, 2, 0]
    return C, D


def initial_state(vehicle, chain: EffectChain, steer0: float, speed0: float, y0) -> np.ndarray:
    """The state of the linear model that matches measured outputs and is nearest to steady state.

    Minimises ``|W_y (C x + D delta0 - y0)|^2 + |W_d (A x + B delta0)|^2``: the
    outputs ``ay, yaw_rate, roll_rate`` weighted by their typical noise, the
    state derivatives by their typical size, so a log that starts in a steady
    turn starts the model in that turn (exact for data from the model itself).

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
    xs = np.array([_X_SCALE.get(s, 0.02) for s in m.states])
    d_scale = np.abs(A) @ xs + np.abs(B) * 0.02
    ok = np.isfinite(np.asarray(y0, float))
    wy = 1.0 / _Y_SCALE[ok]
    wd = 1.0 / np.maximum(d_scale, 1e-9)
    M = np.vstack([wy[:, None] * C[ok], wd[:, None] * A])
    rhs = np.concatenate([wy * (np.asarray(y0, float)[ok] - D[ok] * steer0), -wd * B * steer0])
    return np.linalg.lstsq(M, rhs, rcond=None)[0]


def _linear_cg(cases, t, steer, speed, x0s):
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.01
    grid = _speed_grid(speed)
    models = [chain.observer_model(v, grid, pade=False) for v, chain in cases]
    k = models[0].A.shape[-1]
    if any(m.A.shape[-1] != k for m in models):
        raise ConfigError("variants of one batch must have the same effect structure")
    A = np.stack([m.A for m in models])  # (n, G, k, k)
    B = np.stack([m.B for m in models])  # (n, G, k, 1)
    rows = [_cg_rows(m) for m in models]
    C = np.stack([r[0] for r in rows])  # (n, G, 6, k)
    D = np.stack([r[1] for r in rows])  # (n, G, 6)
    Ad, Bd = discretise(A, B, dt)
    Bd = Bd[..., 0]
    u = np.stack([DeadTime.shift(steer, m.delay, dt) for m in models])  # (n, T)
    pos = np.clip(np.interp(speed, grid, np.arange(grid.size)), 0, grid.size - 1 - 1e-12)
    i0 = np.floor(pos).astype(int)
    w = pos - i0
    T, n = t.size, len(models)
    x = np.zeros((n, k)) if x0s is None else np.array(x0s, dtype=float)
    X = np.empty((n, T, k))
    for c0 in range(0, T, _CHUNK):  # the speed-interpolated matrices of a chunk of steps at once
        c1 = min(T, c0 + _CHUNK)
        a, ww = i0[c0:c1], w[c0:c1, None, None]
        Adt = Ad[:, a] * (1 - ww) + Ad[:, np.minimum(a + 1, grid.size - 1)] * ww  # (n, c, k, k)
        Bu = (Bd[:, a] * (1 - ww[..., 0]) + Bd[:, np.minimum(a + 1, grid.size - 1)] * ww[..., 0]) * u[:, c0:c1, None]
        for j in range(c1 - c0):
            X[:, c0 + j] = x
            x = np.einsum("nij,nj->ni", Adt[:, j], x) + Bu[:, j]
    a1 = np.minimum(i0 + 1, grid.size - 1)
    Ct = C[:, i0] * (1 - w[:, None, None]) + C[:, a1] * w[:, None, None]  # (n, T, 6, k)
    Dt = D[:, i0] * (1 - w[:, None]) + D[:, a1] * w[:, None]
    return np.einsum("ntij,ntj->nti", Ct, X) + Dt * u[..., None]


def _nonlinear_cg(cases, t, steer, speed, x0s):
    from .plant import NonlinearPlant

    dt_data = float(np.median(np.diff(t))) if t.size > 1 else 0.01
    vehicles = [chain.vehicle(v) for v, chain in cases]
    relax = [chain.relaxation_length for _, chain in cases]
    U = np.stack([chain.steer_series(steer, dt_data) for _, chain in cases])  # (n, T) at the tyres
    plant = NonlinearPlant(vehicles, relaxation_length=np.asarray(relax) if any(r > 0 for r in relax) else None)
    x = plant.x0(len(cases))
    if x0s is not None:  # body (and lagged-slip) states from the linear initial state
        for i, (v, chain) in enumerate(cases):
            states = chain.linear_part().observer_model(v, float(speed[0]), pade=False).states
            for j, name in enumerate(states):
                if name in plant.state_names:
                    x[i, plant.state_names.index(name)] = x0s[i][j]
    sub = max(1, int(np.ceil(dt_data / MAX_SUBSTEP - 1e-9)))
    T = t.size
    fine = (t[:-1, None] + np.diff(t)[:, None] * (np.arange(sub) / sub)).ravel()
    t_fine = np.concatenate([fine, t[-1:]])
    hold = np.minimum(np.arange(t_fine.size) // sub, T - 1)  # each data sample held over its interval
    _, sig = run_plant(plant, t_fine, speed[hold], U[:, hold], x0=x, record=np.arange(0, t_fine.size, sub),
                       signals=CG_SIGNALS)
    return np.stack([sig[k] for k in CG_SIGNALS], axis=-1)


def _key(vehicle, chain: EffectChain, *arrays) -> bytes:
    """Fingerprint of a vehicle part and its inputs (the cache key of stage 1)."""
    h = hashlib.blake2b(digest_size=20)
    h.update(repr(vehicle).encode())
    h.update(repr([(e.name, sorted(e.values.items())) for e in chain]).encode())  # exact float reprs
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, dtype=float))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.digest()


def _vehicle_signals(cases, t, steer, speed, y):
    """Stage 1 for each ``(vehicle, vehicle-part chain)``: (n, T, 6) CG signals, cached."""
    y0 = None
    if y is not None:
        head = np.asarray(y, float)[:INITIAL_SAMPLES]
        ok = np.isfinite(head)
        if ok.any():
            y0 = np.where(ok.any(axis=0), np.where(ok, head, 0.0).sum(axis=0) / np.maximum(ok.sum(axis=0), 1), np.nan)
    keys = [_key(v, chain, t, steer, speed, [] if y0 is None else y0) for v, chain in cases]
    got = {k: _CACHE[k] for k in keys if k in _CACHE}
    todo = [i for i, k in enumerate(keys) if k not in got]
    if todo:
        sub = [cases[i] for i in todo]
        x0s = None if y0 is None else [initial_state(v, chain, steer[0], speed[0], y0) for v, chain in sub]
        nonlinear = [chain.nonlinear for _, chain in sub]
        if any(nonlinear) and not all(nonlinear):
            raise ConfigError("variants of one batch must all be linear or all nonlinear")
        # a variant far from the data may diverge (a search tries such values): it gives inf/NaN, judged so
        with np.errstate(over="ignore", invalid="ignore"):
            out = (_nonlinear_cg if all(nonlinear) else _linear_cg)(sub, t, steer, speed, x0s)
        for i, o in zip(todo, out):
            got[keys[i]] = o
            _CACHE[keys[i]] = o
            _CACHE.move_to_end(keys[i])
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return np.stack([got[k] for k in keys])


def _segments(T: int, segments):
    if segments is None:
        return [(0, T)]
    out = [(int(a), int(b)) for a, b in segments]
    if any(not 0 <= a < b <= T for a, b in out):
        raise ConfigError(f"segments must be (start, stop) index pairs within 0..{T}, got {segments!r}")
    return out


def simulate_models(variants, t, steer, speed, segments=None, y=None) -> np.ndarray:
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
        :func:`initial_state` matched to its first samples; without it, from rest.

    Returns
    -------
    (n, T, 3) array
        ``ay, yaw_rate, roll_rate`` of each variant (what the sensors would read).

    Raises
    ------
    ConfigError
        For mixed linear and nonlinear variants, bad segments or a speed below 1 m/s.
    """
    t = np.asarray(t, float)
    steer = np.asarray(steer, float)
    speed = np.asarray(speed, float)
    chains = [effs if isinstance(effs, EffectChain) else EffectChain(effs) for _, effs in variants]
    cases = [(v, c.vehicle_part()) for (v, _), c in zip(variants, chains)]
    out = np.full((len(variants), t.size, len(OUT)), np.nan)
    for a, b in _segments(t.size, segments):
        dt = float(np.median(np.diff(t[a:b]))) if b - a > 1 else 0.01
        cg = _vehicle_signals(cases, t[a:b], steer[a:b], speed[a:b], None if y is None else y[a:b])
        for i, chain in enumerate(chains):
            sig = chain.sensor_signals({k: cg[i, :, j] for j, k in enumerate(CG_SIGNALS)}, dt)
            out[i, a:b] = np.stack([sig[k] for k in OUT], axis=-1)
    return out


def simulate_model(vehicle, t, steer, speed, effects=None, segments=None, y=None) -> dict:
    """One model (the vehicle's own ``effects`` unless given) -> dict of output arrays.

    Parameters
    ----------
    vehicle : VehicleParams
    t, steer, speed : (T,) arrays
        As in :func:`simulate_models`.
    effects : sequence of Effect, optional
        Default: the vehicle's own effects.
    segments, y : optional
        As in :func:`simulate_models`.

    Returns
    -------
    dict
        ``ay, yaw_rate, roll_rate`` -> (T,) arrays.
    """
    effs = effects_of(vehicle.effects) if effects is None else list(effects)
    out = simulate_models([(vehicle, effs)], t, steer, speed, segments=segments, y=y)[0]
    return {k: out[:, i] for i, k in enumerate(OUT)}
