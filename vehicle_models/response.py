"""The model's response to given inputs: vehicle + effects driven by a steer and a speed series.

This is what a measurement is compared with (``compare``, ``fit``,
``explain``) and what the observers' linear model does on a scenario's inputs
(the ``linear_*`` signals of a run).  What each effect does comes from
:class:`~vehicle_models.effects.EffectChain`.

Linear path (no ``tire_saturation``): the chain's observer model with an exact
input shift for the dead time (``pade=False``) is discretised exactly
(:func:`~vehicle_models.lti.discretise`) on a speed grid and interpolated in
speed at every sample, so speed may vary; negative dead times are allowed
(the logged steer lags the vehicle).

Nonlinear path (``tire_saturation`` listed): the nonlinear plant of
:mod:`vehicle_models.plant` stepped by :func:`~vehicle_models.integrate.run_plant`
with RK4 sub-steps of at most :data:`MAX_SUBSTEP`; the steer path acts on the
steer series, the measurement chain on the outputs.

Both paths are batched: :func:`simulate_models` runs several parameter
variants (same effect names, different values) in one call, which is how
``fit`` and ``explain`` get their finite-difference Jacobians cheaply.
"""
from __future__ import annotations

import numpy as np

from diagbench.errors import ConfigError
from diagbench.signals import SENSORS

from .effects import EffectChain, effects_of
from .integrate import run_plant
from .lti import DeadTime, discretise

__all__ = ["simulate_models", "simulate_model", "OUT", "MAX_SUBSTEP"]

OUT = SENSORS
#: RK4 sub-step of the nonlinear path [s] (the plant's fastest mode is ~10 rad/s; 5 ms is ample)
MAX_SUBSTEP = 0.005
#: speed grid step of the linear path [m/s]
SPEED_STEP = 0.25


def _speed_grid(speed):
    lo, hi = float(np.min(speed)), float(np.max(speed))
    if lo < 1.0:
        raise ConfigError(f"speed drops to {lo:.2f} m/s: the model is not defined below 1 m/s; "
                          "trim the measurement to the driving part")
    n = max(2, int(np.ceil((hi - lo) / SPEED_STEP)) + 1)
    return np.linspace(lo, hi + 1e-9, n)


def _lerp(table, a, w):
    return table[:, a] * (1 - w) + table[:, a + 1] * w if w > 0 else table[:, a]


def _linear_batch(chains, t, steer, speed):
    dt = float(np.median(np.diff(t)))
    grid = _speed_grid(speed)
    models = [chain.observer_model(v, grid, pade=False) for v, chain in chains]
    k = models[0].A.shape[-1]
    if any(m.A.shape[-1] != k for m in models):
        raise ConfigError("variants of one batch must have the same effect structure")
    A = np.stack([m.A for m in models])  # (n, G, k, k)
    B = np.stack([m.B for m in models])  # (n, G, k, 1)
    C = np.stack([m.C for m in models])
    D = np.stack([m.D[..., 0] for m in models])
    off = np.stack([m.offset for m in models])  # (n, 3)
    Ad, Bd = discretise(A, B, dt)
    Bd = Bd[..., 0]
    u = np.stack([DeadTime.shift(steer, m.delay, dt) for m in models])  # (n, T)
    pos = np.clip(np.interp(speed, grid, np.arange(grid.size)), 0, grid.size - 1 - 1e-12)
    i0 = np.floor(pos).astype(int)
    w = pos - i0
    T = t.size
    x = np.zeros((len(models), k))
    y = np.empty((len(models), T, 3))
    for j in range(T):
        a, ww = i0[j], w[j]
        y[:, j] = np.einsum("nij,nj->ni", _lerp(C, a, ww), x) + _lerp(D, a, ww) * u[:, j, None]
        if j < T - 1:
            x = np.einsum("nij,nj->ni", _lerp(Ad, a, ww), x) + _lerp(Bd, a, ww) * u[:, j, None]
    return y + off[:, None, :]


def _nonlinear_batch(chains, t, steer, speed):
    from .plant import NonlinearPlant

    dt_data = float(np.median(np.diff(t)))
    vehicles = [chain.vehicle(v) for v, chain in chains]
    relax = [chain.relaxation_length for _, chain in chains]
    U = np.stack([chain.steer_series(steer, dt_data) for _, chain in chains])  # (n, T) at the tyres
    plant = NonlinearPlant(vehicles, relaxation_length=np.asarray(relax) if any(r > 0 for r in relax) else None)
    sub = max(1, int(np.ceil(dt_data / MAX_SUBSTEP - 1e-9)))
    T = t.size
    fine = (t[:-1, None] + np.diff(t)[:, None] * (np.arange(sub) / sub)).ravel()
    t_fine = np.concatenate([fine, t[-1:]])
    hold = np.minimum(np.arange(t_fine.size) // sub, T - 1)  # each data sample held over its interval
    _, sig = run_plant(plant, t_fine, speed[hold], U[:, hold], record=np.arange(0, t_fine.size, sub),
                       signals=("ay", "yaw_rate", "roll_rate", "roll", "yaw_acc"))
    outs = []
    for i, (_, chain) in enumerate(chains):
        si = chain.sensor_signals({k: v[i] for k, v in sig.items()})
        outs.append(np.stack([si[k] for k in OUT], axis=-1))
    return np.stack(outs)


def simulate_models(variants, t, steer, speed) -> np.ndarray:
    """Simulate model variants on given inputs.

    Parameters
    ----------
    variants : list of (VehicleParams, sequence of Effect or EffectChain)
        The variants of one batch must be all linear or all nonlinear.
    t : (T,) array
        Uniformly sampled time [s].
    steer : (T,) array
        Road-wheel angle [rad].
    speed : (T,) array
        Forward speed [m/s] (>= 1 m/s).

    Returns
    -------
    (n, T, 3) array
        ``ay, yaw_rate, roll_rate`` of each variant (what the sensors would read).

    Raises
    ------
    ConfigError
        For mixed linear and nonlinear variants, or a speed below 1 m/s.
    """
    t = np.asarray(t, float)
    steer = np.asarray(steer, float)
    speed = np.asarray(speed, float)
    chains = [(v, effs if isinstance(effs, EffectChain) else EffectChain(effs)) for v, effs in variants]
    nonlinear = [chain.nonlinear for _, chain in chains]
    if all(nonlinear):
        return _nonlinear_batch(chains, t, steer, speed)
    if not any(nonlinear):
        return _linear_batch(chains, t, steer, speed)
    raise ConfigError("variants of one batch must all be linear or all nonlinear")


def simulate_model(vehicle, t, steer, speed, effects=None) -> dict:
    """One model (the vehicle's own ``effects`` unless given) -> dict of output arrays.

    Parameters
    ----------
    vehicle : VehicleParams
    t, steer, speed : (T,) arrays
        As in :func:`simulate_models`.
    effects : sequence of Effect, optional
        Default: the vehicle's own effects.

    Returns
    -------
    dict
        ``ay, yaw_rate, roll_rate`` -> (T,) arrays.
    """
    effs = effects_of(vehicle.effects) if effects is None else list(effects)
    y = simulate_models([(vehicle, effs)], t, steer, speed)[0]
    return {k: y[:, i] for i, k in enumerate(OUT)}
