"""Stage 1 of :mod:`vehicle_models.response`: the CG signals (:data:`CG_SIGNALS`) of a model's vehicle part.

Linear: the exact discretisation of the chain's linear model on a speed grid
(and an a_x grid for models scheduled on it), interpolated at every sample;
nonlinear: the plant stepped by :func:`~vehicle_models.integrate.run_plant`.
The forced and free responses are cached by vehicle part and inputs
(:func:`cache_key`, :func:`cached`), so variants that differ only in their
measurement chain share one simulation; :func:`sensor_readings` applies that
chain (stage 2).
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS

from vehicle_models.effects.chain import longitudinal_acceleration
from vehicle_models.effects import EffectChain
from vehicle_models.integrate import run_plant
from vehicle_models.lti import DeadTime, discretise, discretise_foh

__all__ = ["CG_SIGNALS", "MAX_SUBSTEP"]

#: signals of the vehicle part the measurement chain works on
CG_SIGNALS = ("ay", "yaw_rate", "roll_rate", "roll", "yaw_acc", "roll_acc")
#: RK4 sub-step of the nonlinear path [s] (the plant's fastest mode is ~10 rad/s; 5 ms is ample)
MAX_SUBSTEP = 0.005
#: speed grid step of the linear path [m/s]
SPEED_STEP = 0.25
#: a_x grid step of the linear path for models scheduled on a_x (longitudinal_load_transfer) [m/s^2]
AX_STEP = 0.5
_CACHE: "OrderedDict[bytes, np.ndarray]" = OrderedDict()
#: discretised linear models by vehicle part, speed grid and step (shared by forced and free responses)
_MODELS: OrderedDict = OrderedDict()
_CACHE_SIZE = 64
#: steps whose interpolated matrices are built at once in the linear path (bounds the memory)
_CHUNK = 1024


def speed_grid(speed):
    """The speed grid [m/s] of the linear path over a speed series, steps of at most :data:`SPEED_STEP`."""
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


def sample_step(t) -> float:
    """The sample step [s] of a time series (its median step; 0.01 s for a single sample)."""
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
    dt = sample_step(t)
    grid = speed_grid(speed) if grid is None else grid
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
    dt = sample_step(t)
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
    key = cache_key(v, chain, "discrete", intersample, grid, np.array([dt]))
    got = _MODELS.get(key)
    if got is None:
        m = chain.observer_model(v, grid, pade=False)
        C, D = _cg_rows(m)
        if intersample == "foh":
            Ad, B0, B1 = m.discretise_foh(dt)
            got = (m, Ad, B0[..., 0], C, D, B1[..., 0])
        else:
            Ad, Bd = m.discretise(dt)
            got = (m, Ad, Bd[..., 0], C, D, None)
        _MODELS[key] = got
        while len(_MODELS) > _CACHE_SIZE:
            _MODELS.popitem(last=False)
    _MODELS.move_to_end(key)
    return got


def nonlinear_cg(cases, t, steer, speed, x0s, intersample="foh"):
    """CG signals (n, T, 6) of nonlinear vehicle parts from states ``x0s`` (None: rest), on the plant."""
    from vehicle_models.plant import NonlinearPlant

    dt_data = sample_step(t)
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


def cache_key(vehicle, chain: EffectChain, *arrays) -> bytes:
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


def cached(keys, compute):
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


def forced_response(cases, t, steer, speed, grid, intersample="foh"):
    """Stage 1 from rest (linear: the forced response), (n, T, 6), cached."""
    keys = [cache_key(v, chain, "forced", intersample, t, steer, speed) for v, chain in cases]
    return np.stack(cached(keys, lambda idx: _linear_cg([cases[i] for i in idx], t, steer, speed, None, grid,
                                                         intersample=intersample)))


def free_responses(cases, t, speed, grid, horizon: int, intersample="foh"):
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

    keys = [cache_key(v, chain, "free", intersample, t, speed, np.array([horizon, grid[0], grid[-1], grid.size]))
            for v, chain in cases]
    return cached(keys, compute)


def sensor_readings(chain: EffectChain, cg: np.ndarray, dt: float, extra: dict) -> np.ndarray:
    """``(..., T, 6)`` CG signals -> ``(..., T, 3)`` sensor readings through the measurement chain."""
    sig = {k: cg[..., j] for j, k in enumerate(CG_SIGNALS)}
    sig.update(extra)
    out = chain.sensor_signals(sig, dt)
    return np.stack([out[k] for k in SENSORS], axis=-1)
