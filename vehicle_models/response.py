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
given, each variant's initial state is estimated for every segment by least
squares over its first :data:`INITIAL_WINDOW` seconds through the model's
free and forced response and its measurement chain
(:func:`estimate_initial_state`, ``initial="estimate"``, the default; MATLAB's
``findstates``), so a log that starts in a turn, mid-manoeuvre or with a steer
step at t = 0 shows no start-up transient, and every candidate model and every
fitted variant gets its own start (no effect wins by repairing the start).
``initial="steady"`` matches only the first samples nearest to steady state
(:func:`initial_state`); ``initial="zero"``, and no ``y``, start from rest.

Linear path: the output is the forced response from rest plus the free
responses from each unit state weighted by the initial state (exact
superposition); both are cached per vehicle part and inputs, so variants that
differ only in their measurement chain still share one simulation.  The free
responses are kept for :data:`FREE_HORIZON` seconds past the window (a stable
model's free response has long decayed by then).

Both paths are batched: :func:`simulate_models` runs several parameter
variants in one call, which is how ``fit`` and ``explain`` get their
finite-difference Jacobians cheaply.
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

from diagbench.core.errors import ArgumentError, ConfigError
from diagbench.core.signals import SENSORS

from vehicle_models.effects.chain import input_signals, longitudinal_acceleration
from vehicle_models.effects import EffectChain, effects_of
from vehicle_models.integrate import run_plant
from vehicle_models.lti import DeadTime, discretise, discretise_foh

__all__ = ["simulate_models", "simulate_model", "initial_state", "estimate_initial_state", "OUT", "CG_SIGNALS",
           "MAX_SUBSTEP", "INITIAL_WINDOW", "INITIAL_MODES", "INTERSAMPLE"]

OUT = SENSORS
#: signals of the vehicle part the measurement chain works on
CG_SIGNALS = ("ay", "yaw_rate", "roll_rate", "roll", "yaw_acc", "roll_acc")
#: RK4 sub-step of the nonlinear path [s] (the plant's fastest mode is ~10 rad/s; 5 ms is ample)
MAX_SUBSTEP = 0.005
#: speed grid step of the linear path [m/s]
SPEED_STEP = 0.25
#: a_x grid step of the linear path for models scheduled on a_x (longitudinal_load_transfer) [m/s^2]
AX_STEP = 0.5
#: samples averaged for the steady-state start (and the prior of the windowed estimate)
INITIAL_SAMPLES = 5
#: seconds at the start of each piece over which the initial state is estimated
INITIAL_WINDOW = 2.0
#: how a piece's initial state is chosen when measured outputs are given
INITIAL_MODES = ("estimate", "steady", "zero")
#: how the inputs vary between samples: "foh" linearly (a sampled continuous signal: logs), "zoh" held
INTERSAMPLE = ("foh", "zoh")
#: weight of the pull toward the steady-state match, per typical state size (one data sample weighs ~1)
PRIOR_WEIGHT = 1e-3
#: most Gauss-Newton steps refining a nonlinear model's initial state on the plant
GN_ITERATIONS = 6
#: a step that changes the window's weighted output by less than this share of its residual ends them
_GN_TOL = 0.01
#: finite-difference step of those steps [SI state units]
_GN_STEP = 1e-6
#: seconds past the window for which free responses are kept (later: decayed, taken as zero)
FREE_HORIZON = 30.0
#: typical output noise [SI] weighting the initial-state match (a_y, yaw rate, roll rate)
_Y_SCALE = np.array([0.1, 0.005, 0.005])
#: typical state magnitudes [SI] for the steady-state weight (vy, r, p, phi; others 0.02)
_X_SCALE = {"vy": 0.5, "yaw_rate": 0.1, "roll_rate": 0.05, "roll": 0.02}
_CACHE: "OrderedDict[bytes, np.ndarray]" = OrderedDict()
#: discretised linear models by vehicle part, speed grid and step (shared by forced and free responses)
_MODELS: OrderedDict = OrderedDict()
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


def _dt(t) -> float:
    return float(np.median(np.diff(t))) if t.size > 1 else 0.01


def _step_speed(speed, intersample):
    """Speed at which the state matrices of each step are taken: the step's start (zoh) or its middle (foh)."""
    if intersample == "zoh" or speed.size < 2:
        return speed
    return np.concatenate([0.5 * (speed[:-1] + speed[1:]), speed[-1:]])


def _input_terms(B0, B1, u, c0, c1):
    """``B0 u[k] + B1 u[k+1]`` of the steps ``c0 .. c1-1`` (``B1`` None: zero-order hold); last input held."""
    bu = B0 * u[:, c0:c1, None]
    if B1 is not None:
        nxt = u[:, np.minimum(np.arange(c0, c1) + 1, u.shape[1] - 1)]
        bu = bu + B1 * nxt[..., None]
    return bu


def _linear_cg(cases, t, steer, speed, x0s, grid=None, free=False, intersample="foh"):
    """CG signals (n, T, 6) of linear vehicle parts from states ``x0s`` (None: rest) on a speed ``grid``.

    ``free``: the free response (no input at all: the steer offset of a
    ``steer_offset`` effect is not applied either).  ``intersample``: the
    steer varies linearly between samples ("foh", exact first-order-hold
    discretisation, the state matrices at each step's middle speed) or is
    held ("zoh").
    """
    dt = _dt(t)
    grid = _speed_grid(speed) if grid is None else grid
    if any(chain.ax_scheduled for _, chain in cases):
        return _linear_cg_ax(cases, t, steer, speed, x0s, grid, free, intersample)
    foh = intersample == "foh"
    disc = [_discrete(v, chain, grid, dt, intersample) for v, chain in cases]  # each model discretised once
    models = [d[0] for d in disc]
    k = models[0].A.shape[-1]
    if any(m.A.shape[-1] != k for m in models):
        raise ConfigError("variants of one batch must have the same effect structure")
    Ad = np.stack([d[1] for d in disc])  # (n, G, k, k)
    Bd = np.stack([d[2] for d in disc])  # (n, G, k): B0 (foh) or Bd (zoh)
    B1 = np.stack([d[5] for d in disc]) if foh else None
    C = np.stack([d[3] for d in disc])  # (n, G, 6, k)
    D = np.stack([d[4] for d in disc])  # (n, G, 6)
    u = np.stack([DeadTime.shift(steer - (0.0 if free else float(getattr(m, "input_offset", 0.0))), m.delay, dt)
                  for m in models])  # (n, T): what the vehicle is driven with

    def position(sp):
        p = np.clip(np.interp(sp, grid, np.arange(grid.size)), 0, grid.size - 1 - 1e-12)
        lo = np.floor(p).astype(int)
        return lo, p - lo

    i0, w = position(speed)  # output rows: at each sample's speed
    s0, sw = position(_step_speed(speed, intersample))  # state matrices: at each step's speed
    T, n = t.size, len(models)
    x = np.zeros((n, k)) if x0s is None else np.array(x0s, dtype=float)
    X = np.empty((n, T, k))
    for c0 in range(0, T, _CHUNK):  # the speed-interpolated matrices of a chunk of steps at once
        c1 = min(T, c0 + _CHUNK)
        a, ww = s0[c0:c1], sw[c0:c1, None, None]
        b = np.minimum(a + 1, grid.size - 1)
        Adt = Ad[:, a] * (1 - ww) + Ad[:, b] * ww  # (n, c, k, k)
        w2 = ww[..., 0]
        Bu = _input_terms(Bd[:, a] * (1 - w2) + Bd[:, b] * w2,
                          None if B1 is None else B1[:, a] * (1 - w2) + B1[:, b] * w2, u, c0, c1)
        for j in range(c1 - c0):
            X[:, c0 + j] = x
            x = np.einsum("nij,nj->ni", Adt[:, j], x) + Bu[:, j]
    a1 = np.minimum(i0 + 1, grid.size - 1)
    Ct = C[:, i0] * (1 - w[:, None, None]) + C[:, a1] * w[:, None, None]  # (n, T, 6, k)
    Dt = D[:, i0] * (1 - w[:, None]) + D[:, a1] * w[:, None]
    return np.einsum("ntij,ntj->nti", Ct, X) + Dt * u[..., None]


def _linear_cg_ax(cases, t, steer, speed, x0s, grid, free, intersample="foh"):
    """:func:`_linear_cg` of models scheduled on speed and a_x (``EffectChain.ax_scheduled``): bilinear in both."""
    dt = _dt(t)
    ax = longitudinal_acceleration(speed, dt)
    lo, hi = float(np.min(ax)), float(np.max(ax))
    ax_grid = np.linspace(lo, hi + 1e-9, max(2, int(np.ceil((hi - lo) / AX_STEP)) + 1))
    G, Ga = grid.size, ax_grid.size
    per = [[chain.observer_model(v, grid, pade=False, ax=a) for a in ax_grid] for v, chain in cases]
    k = per[0][0].A.shape[-1]
    if any(m.A.shape[-1] != k for ms in per for m in ms):
        raise ConfigError("variants of one batch must have the same effect structure")
    A = np.stack([np.concatenate([m.A for m in ms]) for ms in per])  # (n, Ga*G, k, k), index ia*G + is
    B = np.stack([np.concatenate([m.B for m in ms]) for ms in per])
    rows = [[_cg_rows(m) for m in ms] for ms in per]
    C = np.stack([np.concatenate([r[0] for r in rs]) for rs in rows])  # (n, Ga*G, 6, k)
    D = np.stack([np.concatenate([r[1] for r in rs]) for rs in rows])
    if intersample == "foh":
        Ad, Bd, B1 = discretise_foh(A, B, dt)
        B1 = B1[..., 0]
    else:
        (Ad, Bd), B1 = discretise(A, B, dt), None
    Bd = Bd[..., 0]
    models = [ms[0] for ms in per]
    u = np.stack([DeadTime.shift(steer - (0.0 if free else float(m.input_offset)), m.delay, dt)
                  for m in models])

    def corners_of(sp, acc):
        ps = np.clip(np.interp(sp, grid, np.arange(G)), 0, G - 1 - 1e-12)
        pa = np.clip(np.interp(acc, ax_grid, np.arange(Ga)), 0, Ga - 1 - 1e-12)
        s0, a0 = np.floor(ps).astype(int), np.floor(pa).astype(int)
        ws, wa = ps - s0, pa - a0
        s1, a1 = np.minimum(s0 + 1, G - 1), np.minimum(a0 + 1, Ga - 1)
        return [(a0 * G + s0, (1 - wa) * (1 - ws)), (a0 * G + s1, (1 - wa) * ws),
                (a1 * G + s0, wa * (1 - ws)), (a1 * G + s1, wa * ws)]

    corners = corners_of(speed, ax)  # output rows: at each sample
    steps = corners_of(_step_speed(speed, intersample), _step_speed(ax, intersample))  # state matrices: each step
    T, n = t.size, len(models)
    x = np.zeros((n, k)) if x0s is None else np.array(x0s, dtype=float)
    X = np.empty((n, T, k))
    for c0 in range(0, T, _CHUNK):
        c1 = min(T, c0 + _CHUNK)
        Adt = sum(Ad[:, q[c0:c1]] * w[c0:c1, None, None] for q, w in steps)
        Bu = _input_terms(sum(Bd[:, q[c0:c1]] * w[c0:c1, None] for q, w in steps),
                          None if B1 is None else sum(B1[:, q[c0:c1]] * w[c0:c1, None] for q, w in steps),
                          u, c0, c1)
        for j in range(c1 - c0):
            X[:, c0 + j] = x
            x = np.einsum("nij,nj->ni", Adt[:, j], x) + Bu[:, j]
    Ct = sum(C[:, q] * w[:, None, None] for q, w in corners)
    Dt = sum(D[:, q] * w[:, None] for q, w in corners)
    return np.einsum("ntij,ntj->nti", Ct, X) + Dt * u[..., None]


def _discrete(v, chain, grid, dt, intersample="foh"):
    """``(model, Ad, B0, C, D, B1)`` of a linear vehicle part on a speed grid, exactly discretised; cached.

    ``B1`` is None for a zero-order hold (``B0`` is then ``Bd``).
    """
    key = _key(v, chain, "discrete", intersample, grid, np.array([dt]))
    got = _MODELS.get(key)
    if got is None:
        m = chain.observer_model(v, grid, pade=False)
        C, D = _cg_rows(m)
        if intersample == "foh":
            Ad, B0, B1 = discretise_foh(m.A, m.B, dt)
            got = (m, Ad, B0[..., 0], C, D, B1[..., 0])
        else:
            Ad, Bd = discretise(m.A, m.B, dt)
            got = (m, Ad, Bd[..., 0], C, D, None)
        _MODELS[key] = got
        while len(_MODELS) > _CACHE_SIZE:
            _MODELS.popitem(last=False)
    _MODELS.move_to_end(key)
    return got


def _nonlinear_cg(cases, t, steer, speed, x0s, intersample="foh"):
    from vehicle_models.plant import NonlinearPlant

    dt_data = _dt(t)
    vehicles = [chain.model_vehicle(v) for v, chain in cases]  # linear tyres unless tire_saturation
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
    ax = longitudinal_acceleration(speed, dt_data)  # a_x of the data
    record = np.arange(0, t_fine.size, sub)
    if intersample == "zoh":
        hold = np.minimum(np.arange(t_fine.size) // sub, T - 1)  # each data sample held over its interval
        _, sig = run_plant(plant, t_fine, speed[hold], U[:, hold], x0=x, record=record, signals=CG_SIGNALS,
                           accel=ax[hold])
    else:  # inputs linear between samples: each sub-step holds its midpoint value (second order, no lag) ...
        mid = np.concatenate([0.5 * (t_fine[:-1] + t_fine[1:]), t_fine[-1:]])
        Um = np.stack([np.interp(mid, t, u) for u in U])
        # ... and the outputs at the samples take the samples' own inputs (no half-step shift of a_y)
        at = np.zeros((len(cases), t_fine.size, 3))
        at[:, record] = np.stack([U, np.broadcast_to(speed, U.shape), np.broadcast_to(ax, U.shape)], axis=-1)
        _, sig = run_plant(plant, t_fine, np.interp(mid, t, speed), Um, x0=x, record=record, signals=CG_SIGNALS,
                           accel=np.interp(mid, t, ax), output_inputs=at)
    return np.stack([sig[k] for k in CG_SIGNALS], axis=-1)


def _key(vehicle, chain: EffectChain, *arrays) -> bytes:
    """Fingerprint of a vehicle part and its inputs (the cache key of stage 1)."""
    h = hashlib.blake2b(digest_size=20)
    h.update(repr(vehicle).encode())
    h.update(repr([(e.name, sorted(e.values.items())) for e in chain]).encode())  # exact float reprs
    for a in arrays:
        if isinstance(a, str):
            h.update(a.encode())
            continue
        a = np.ascontiguousarray(np.asarray(a, dtype=float))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.digest()


def _cached(keys, compute):
    """``compute(indices)`` -> list of arrays for the keys not cached; all arrays in key order."""
    got = {k: _CACHE[k] for k in keys if k in _CACHE}
    todo = [i for i, k in enumerate(keys) if k not in got]
    todo_keys = list(dict.fromkeys(keys[i] for i in todo))  # one computation per distinct key
    if todo_keys:
        first = [keys.index(k) for k in todo_keys]
        # a variant far from the data may diverge (a search tries such values): it gives inf/NaN, judged so
        with np.errstate(over="ignore", invalid="ignore"):
            out = compute(first)
        for k, o in zip(todo_keys, out):
            got[k] = o
            _CACHE[k] = o
            _CACHE.move_to_end(k)
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return [got[k] for k in keys]


def _forced(cases, t, steer, speed, grid, intersample="foh"):
    """Stage 1 from rest (linear: the forced response), (n, T, 6), cached."""
    keys = [_key(v, chain, "forced", intersample, t, steer, speed) for v, chain in cases]
    return np.stack(_cached(keys, lambda idx: _linear_cg([cases[i] for i in idx], t, steer, speed, None, grid,
                                                         intersample=intersample)))


def _free(cases, t, speed, grid, horizon: int, intersample="foh"):
    """Free responses of the linear vehicle parts from each unit state, (n, k, H, 6), cached.

    ``H = horizon`` samples: the free response of a stable model has decayed
    long before the end of a long piece; later samples are taken as zero.
    """
    t, speed = t[:horizon], speed[:horizon]

    def compute(idx):
        sub = [cases[i] for i in idx]
        k = sub[0][1].observer_model(sub[0][0], float(speed[0]), pade=False).A.shape[-1]
        rep = [c for c in sub for _ in range(k)]
        eye = np.tile(np.eye(k), (len(sub), 1))
        cg = _linear_cg(rep, t, np.zeros(t.size), speed, eye, grid, free=True, intersample=intersample)
        return list(cg.reshape(len(sub), k, *cg.shape[1:]))

    keys = [_key(v, chain, "free", intersample, t, speed, np.array([horizon, grid[0], grid[-1], grid.size]))
            for v, chain in cases]
    return _cached(keys, compute)


def _sensors(chain: EffectChain, cg: np.ndarray, dt: float, extra: dict) -> np.ndarray:
    """``(..., T, 6)`` CG signals -> ``(..., T, 3)`` sensor readings through the measurement chain."""
    sig = {k: cg[..., j] for j, k in enumerate(CG_SIGNALS)}
    sig.update(extra)
    out = chain.sensor_signals(sig, dt)
    return np.stack([out[k] for k in OUT], axis=-1)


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


def _window(t) -> int:
    return int(min(t.size, max(2, round(INITIAL_WINDOW / _dt(t)) + 1)))


def _prior(vehicle, chain, steer, speed, y):
    head = np.asarray(y, float)[:INITIAL_SAMPLES]
    ok = np.isfinite(head)
    y0 = np.where(ok.any(axis=0), np.where(ok, head, 0.0).sum(axis=0) / np.maximum(ok.sum(axis=0), 1), np.nan)
    m = chain.linear_part().observer_model(vehicle, float(speed[0]), pade=False)
    return initial_state(vehicle, chain, steer[0], speed[0], y0), PRIOR_WEIGHT / _state_scale(m)


def _linear_estimate(chain, forced_w, free_w, dt, extra_w, y_w, scale, prior):
    """Windowed least-squares initial state of one variant (linear superposition through its sensors)."""
    k = free_w.shape[0]
    stack = np.concatenate([forced_w[None], forced_w[None] + free_w])  # (k+1, W, 6)
    ys = _sensors(chain, stack, dt, {n: np.broadcast_to(a, stack.shape[:2]) for n, a in extra_w.items()})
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
        As in :func:`simulate_models`.

    Returns
    -------
    (n,) array
        In the state order of ``chain.linear_part().observer_model(vehicle, speed[0], pade=False)``.
    """
    chain = effects if isinstance(effects, EffectChain) else EffectChain(effects)
    t, steer, speed, y = (np.asarray(a, float) for a in (t, steer, speed, y))
    cases = [(vehicle, chain.vehicle_part())]
    if chain.nonlinear:
        return _nonlinear_estimates(cases, [chain], t, steer, speed, y, intersample)[0]
    grid = _speed_grid(speed)
    W = _window(t)
    forced = _forced(cases, t, steer, speed, grid, intersample)
    free = _free(cases, t, speed, grid, W, intersample)
    return _linear_estimates(cases, [chain], forced, free, t, steer, speed, y)[0]


def _linear_estimates(cases, chains, forced, free, t, steer, speed, y):
    """Windowed initial states of linear variants from their forced and free responses (list of (k,))."""
    dt, W = _dt(t), _window(t)
    scale = _scale(y)
    extra = input_signals(steer[:W], speed[:W], dt)
    return [_linear_estimate(chain, forced[i][:W], free[i][:, :W], dt, extra, y[:W], scale,
                             _prior(v, vpart, steer, speed, y))
            for i, ((v, vpart), chain) in enumerate(zip(cases, chains))]


def _nonlinear_estimates(cases, chains, t, steer, speed, y, intersample="foh"):
    """Initial states of nonlinear variants: the linear parts' estimate, then Gauss-Newton on the plant."""
    W = _window(t)
    tw, sw, vw, yw = t[:W], steer[:W], speed[:W], y[:W]
    lin = [(v, c.linear_part()) for v, c in cases]
    grid = _speed_grid(vw)
    x0s = _linear_estimates(lin, chains, _forced(lin, tw, sw, vw, grid, intersample),
                            _free(lin, tw, vw, grid, W, intersample), tw, sw, vw, yw)
    return _refine_nonlinear(cases, chains, tw, sw, vw, yw, _scale(y), x0s, input_signals(sw, vw, _dt(t)),
                             intersample)


def _refine_nonlinear(cases, chains, t, steer, speed, y, scale, x0s, extra, intersample="foh"):
    """Gauss-Newton steps of the initial states on the nonlinear plant over the window.

    All variants step together (one batched plant run per iteration); a
    variant stops when its step no longer lowers the window's cost (the step
    is then undone) or changes its output by less than :data:`_GN_TOL`.
    """
    dt = _dt(t)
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
            cg = _nonlinear_cg(rep, t, steer, speed, starts, intersample)
        pos, still = 0, []
        for i in active:
            x, k = x0s[i], x0s[i].size
            ys = _sensors(chains[i], cg[pos:pos + k + 1], dt,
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


def _piece(cases, chains, t, steer, speed, y, initial, intersample="foh"):
    """Outputs (n, T, 3) of every variant on one piece from its initial state."""
    dt = _dt(t)
    nonlinear = [c.nonlinear for _, c in cases]
    if any(nonlinear) and not all(nonlinear):
        raise ConfigError("variants of one batch must all be linear or all nonlinear")
    estimate = y is not None and initial == "estimate"
    x0s = None
    if y is not None and initial == "steady":
        x0s = [_prior(v, vpart, steer, speed, y)[0] for v, vpart in cases]
    if all(nonlinear):
        if estimate:
            x0s = _nonlinear_estimates(cases, chains, t, steer, speed, y, intersample)
        keys = [_key(v, c, "nonlinear", intersample, t, steer, speed, [] if x0s is None else x0s[i])
                for i, (v, c) in enumerate(cases)]
        cg = np.stack(_cached(keys, lambda idx: _nonlinear_cg(
            [cases[i] for i in idx], t, steer, speed, None if x0s is None else [x0s[i] for i in idx],
            intersample)))
    else:
        grid = _speed_grid(speed)
        cg = _forced(cases, t, steer, speed, grid, intersample)
        if x0s is not None or estimate:
            H = min(t.size, _window(t) + int(round(FREE_HORIZON / dt)))
            free = _free(cases, t, speed, grid, H, intersample)
            if estimate:
                x0s = _linear_estimates(cases, chains, cg, free, t, steer, speed, y)
            cg = cg.copy()
            for i, x in enumerate(x0s):
                cg[i, :H] += np.einsum("k,kts->ts", x, free[i])
    extra = input_signals(steer, speed, dt)
    out = np.empty((len(cases), t.size, len(OUT)))
    for i, chain in enumerate(chains):
        out[i] = _sensors(chain, cg[i], dt, extra)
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
        to the first :data:`INITIAL_WINDOW` seconds of every piece
        (:func:`estimate_initial_state`), ``steady`` matches the first
        samples nearest to steady state (:func:`initial_state`), ``zero``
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
