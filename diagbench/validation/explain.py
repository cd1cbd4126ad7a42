"""Rank candidate missing effects (``diagbench explain``).

For each catalogue effect the model does not have yet, its parameters are
fitted (one-parameter effects: a batched coarse and fine grid plus a parabola,
robust against local minima; several parameters or re-fits: trust-region
least squares) on the first part of the record (``fit_fraction``, default 70 %) and
the extended model is scored on the rest (held-out data; the simulation runs
over the whole record, only the score window differs).  The ranking is by
held-out ``overall_nrmse`` (mean over ``ay, yaw_rate, roll_rate``).

Significance: an effect explains something only if the baseline is clearly
above the *noise floor* and the effect removes a real part of the excess::

    excess      = nrmse_baseline - noise_floor        (overall, held-out)
    gain        = nrmse_baseline - nrmse_with
    significant = excess > min_excess  and  gain > min_share * excess  and  p_sign <= max_p

where ``p_sign`` is a one-sided sign test over ten consecutive blocks of the
held-out window: a systematic improvement helps in (nearly) every block, a fit
to noise helps in about half of them.  ``max_p = 0.06`` means at least 8 of 10
blocks.  A sign test, not a t test, because real effects are often local
(tyre saturation only helps where |a_y| is high): their gains are positive
everywhere but very unequal.

The noise floor of each signal is estimated from the data themselves: the
white-noise level from the second differences (``std(diff(y, 2)) / sqrt(6)``)
divided by the signal's spread.  ``verdict`` is the best significant effect or
null.  Evidence per effect: the per-signal error reduction, the |a_y| bin
where it helps most and the change of the model's lag.
"""
from __future__ import annotations

import numpy as np

from diagbench.errors import DataError
from vehicle_models.effects import EFFECTS, effects_of

from .fit import fit_parameters, nrmse_per_signal
from .metrics import estimate_lag
from vehicle_models.response import OUT, simulate_models

__all__ = ["noise_floor", "explain", "explain_steps", "DEFAULT_CANDIDATES"]

DEFAULT_CANDIDATES = tuple(EFFECTS)
#: the held-out window is cut into this many blocks to judge whether a gain is systematic
N_BLOCKS = 10


def _sign_test_p(k: int, n: int) -> float:
    """One-sided sign test: P(at least k of n blocks improve) if improving were a coin flip."""
    from math import comb

    return sum(comb(n, j) for j in range(k, n + 1)) / 2.0**n


def noise_floor(y: np.ndarray) -> dict:
    """Estimated NRMSE that white measurement noise alone gives, per output column of ``y`` (T, 3)."""
    out = {}
    for i, k in enumerate(OUT):
        a = y[:, i][np.isfinite(y[:, i])]
        sd = np.std(a)
        sigma = np.std(np.diff(a, 2)) / np.sqrt(6.0) if a.size > 3 else 0.0
        out[k] = float(sigma / sd) if sd > 0 else float("nan")
    return out


def _overall(d: dict) -> float:
    return float(np.mean([d[k] for k in OUT]))


def _evidence(t, y, base, with_, hold, speed_dt) -> dict:
    ev = {}
    red = {}
    for i, k in enumerate(OUT):
        eb = np.linalg.norm((y[hold, i] - base[hold, i]))
        ew = np.linalg.norm((y[hold, i] - with_[hold, i]))
        red[k] = float(1.0 - ew / eb) if eb > 0 else 0.0
    best = max(red, key=red.get)
    ev["error_reduction_by_signal"] = {k: round(v, 4) for k, v in red.items()}
    ev["signal"] = best
    # operating region: |a_y| tercile where the signal's error fell most
    i = OUT.index(best)
    ay = np.abs(y[:, 0])
    edges = np.quantile(ay[hold], [0, 1 / 3, 2 / 3, 1])
    gains = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = hold & (ay >= lo) & (ay <= hi)
        if m.sum() < 5:
            continue
        eb = np.sqrt(np.mean((y[m, i] - base[m, i]) ** 2))
        ew = np.sqrt(np.mean((y[m, i] - with_[m, i]) ** 2))
        gains.append((eb - ew, lo, hi))
    if gains:
        g = max(gains)
        ev["region"] = {"abs_ay_from": round(float(g[1]), 3), "abs_ay_to": round(float(g[2]), 3),
                        "rmse_drop": round(float(g[0]), 6)}
    lag_b, _ = estimate_lag(y[hold, i], base[hold, i], speed_dt)
    lag_w, _ = estimate_lag(y[hold, i], with_[hold, i], speed_dt)
    ev["lag_before"] = round(float(lag_b), 4)
    ev["lag_after"] = round(float(lag_w), 4)
    return ev


def _grid_cost(vehicle, effs, name, p, values, t, steer, speed, y, fit_mask):
    variants = [(vehicle, effects_of({**effs, name: {p: float(g)}})) for g in values]
    Y = simulate_models(variants, t, steer, speed)
    return np.array([np.mean(list(nrmse_per_signal(y, Yi, fit_mask).values())) for Yi in Y])


def _fit_one_parameter(vehicle, effs, name, t, steer, speed, y, fit_mask):
    """Batched coarse grid, batched fine grid, parabola: three simulations in all, robust to local minima."""
    p, spec = next(iter(EFFECTS[name].params.items()))
    coarse = np.linspace(spec.lower, spec.upper, 13)
    c = _grid_cost(vehicle, effs, name, p, coarse, t, steer, speed, y, fit_mask)
    k = int(np.nanargmin(c))
    step = coarse[1] - coarse[0]
    fine = np.clip(np.linspace(coarse[k] - step, coarse[k] + step, 9), spec.lower, spec.upper)
    f = _grid_cost(vehicle, effs, name, p, fine, t, steer, speed, y, fit_mask)
    j = int(np.nanargmin(f))
    best = fine[j]
    if 0 < j < fine.size - 1:  # vertex of the parabola through the best three
        x3, y3 = fine[j - 1:j + 2], f[j - 1:j + 2]
        den = (x3[0] - x3[1]) * (x3[0] - x3[2]) * (x3[1] - x3[2])
        a = b = 0.0
        if den != 0:
            a = (x3[2] * (y3[1] - y3[0]) + x3[1] * (y3[0] - y3[2]) + x3[0] * (y3[2] - y3[1])) / den
            b = (x3[2] ** 2 * (y3[0] - y3[1]) + x3[1] ** 2 * (y3[2] - y3[0]) + x3[0] ** 2 * (y3[1] - y3[2])) / den
        if a > 0:
            best = float(np.clip(-b / (2 * a), x3[0], x3[2]))
    return {**effs, name: {p: float(best)}}


def _fit_candidate(vehicle, effects, name, t, steer, speed, y, fit_mask, refit):
    """Fit the candidate's parameters (and those listed in ``refit``) on the fit window."""
    cls = EFFECTS[name]
    effs = {**{k: dict(v) for k, v in effects.items()}, name: {p: s.initial for p, s in cls.params.items()}}
    names = [f"{name}.{p}" for p in cls.params] + [n for n in refit if not n.startswith(name + ".")]
    if not names:
        return effs, None
    if len(cls.params) == 1:
        effs = _fit_one_parameter(vehicle, effs, name, t, steer, speed, y, fit_mask)
        if not refit or cls.nonlinear:
            # the grid is the fit (resolution 1/48 of the search range, refined by a parabola); a nonlinear
            # candidate keeps the re-fitted parameters at their current values (the slow path)
            return effs, None
    x0 = [effs[n.split(".")[0]][n.split(".")[1]] for n in names]
    fr = fit_parameters(vehicle, effs, names, t, steer, speed, y, mask=fit_mask, max_nfev=30, x0=x0)
    return fr.effects_, fr


def explain(vehicle, t, steer, speed, y, candidates=None, fit_fraction: float = 0.7, min_excess: float = 0.01,
            min_share: float = 0.2, max_p: float = 0.06, refit=()) -> dict:
    """Rank the candidate effects for one measurement.

    Parameters
    ----------
    vehicle : VehicleParams (its ``effects`` are the baseline model)
    t, steer, speed : (T,) measured inputs, SI
    y : (T, 3) measured ``ay, yaw_rate, roll_rate``
    candidates : effect names (default: every catalogue effect the vehicle does not have)
    refit : parameter names (``effect.param``) re-fitted together with each candidate

    Returns
    -------
    dict with ``baseline``, ``noise_floor``, ``ranking``, ``verdict``, ``verdict_category``, ``advice``.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    T = t.size
    split = int(round(fit_fraction * T))
    fit_mask = np.zeros(T, bool)
    fit_mask[:split] = True
    hold = ~fit_mask
    dt = float(np.median(np.diff(t)))
    base_effs = {k: dict(v) for k, v in vehicle.effects.items()}
    cands = [c for c in (candidates or DEFAULT_CANDIDATES) if c not in base_effs]
    base = simulate_models([(vehicle, effects_of(base_effs))], t, steer, speed)[0]
    base_n = nrmse_per_signal(y, base, hold)
    floor = noise_floor(y[hold])
    for k in OUT:
        if not (np.isfinite(floor[k]) and np.isfinite(base_n[k])):
            raise DataError(f"signal '{k}' has no spread in the held-out part of the record (the last "
                            f"{1 - fit_fraction:.0%}): there is nothing to score the model on; use a record with "
                            "excitation throughout")
    blocks = np.array_split(np.flatnonzero(hold), N_BLOCKS)
    base_blocks = [_overall(nrmse_per_signal(y[b], base[b])) for b in blocks]
    base_o, floor_o = _overall(base_n), _overall(floor)
    excess = base_o - floor_o
    ranking = []
    for name in cands:
        effs, fr = _fit_candidate(vehicle, base_effs, name, t, steer, speed, y, fit_mask, refit)
        yw = simulate_models([(vehicle, effects_of(effs))], t, steer, speed)[0]
        wn = nrmse_per_signal(y, yw, hold)
        wo = _overall(wn)
        gain = base_o - wo
        g_blocks = np.array(base_blocks) - [_overall(nrmse_per_signal(y[b], yw[b])) for b in blocks]
        improved = int(np.sum(g_blocks > 0))
        p_sign = _sign_test_p(improved, g_blocks.size)
        sig = bool(excess > min_excess and gain > min_share * excess and p_sign <= max_p)
        ranking.append({
            "effect": name,
            "category": EFFECTS[name].category,
            "params": {k: round(float(v), 6) for k, v in effs[name].items()},
            "all_params": {k: {p: round(float(x), 6) for p, x in v.items()} for k, v in effs.items()},
            "overall_nrmse": round(wo, 6),
            "nrmse": {k: round(v, 6) for k, v in wn.items()},
            "error_reduction": round(1.0 - wo / base_o, 6) if base_o > 0 else 0.0,
            "share_of_excess_removed": round(gain / excess, 4) if excess > 0 else None,
            "significant": sig,
            "blocks_improved": f"{improved}/{g_blocks.size}",
            "sign_test_p": round(p_sign, 5),
            "std_errors": ({n: (None if not np.isfinite(s) else float(s)) for n, s in zip(fr.names, fr.std_errors_)}
                           if fr is not None else {}),
            "evidence": _evidence(t, y, base, yw, hold, dt),
        })
    ranking.sort(key=lambda r: r["overall_nrmse"])
    top = ranking[0] if ranking else None
    verdict = top["effect"] if top is not None and top["significant"] else None
    advice = _advice(top, verdict, excess, min_excess)
    return {
        "baseline": {"signals": {k: {"nrmse": round(v, 6), "fit_percent": round(100 * (1 - v), 3)}
                                 for k, v in base_n.items()},
                     "overall_nrmse": round(base_o, 6), "effects": base_effs},
        "noise_floor": {"signals": {k: round(v, 6) for k, v in floor.items()}, "overall_nrmse": round(floor_o, 6)},
        "excess_over_noise": round(excess, 6),
        "fit_fraction": fit_fraction,
        "ranking": ranking,
        "verdict": verdict,
        "verdict_category": EFFECTS[verdict].category if verdict else None,
        "verdict_params": top["params"] if verdict else None,
        "verdict_all_params": top["all_params"] if verdict else None,
        "advice": advice,
    }


def _advice(top, verdict, excess, min_excess) -> str:
    if top is None:
        return "no candidate effects left to try"
    if verdict is None:
        if excess <= min_excess:
            return (f"the model is within {excess:.3f} NRMSE of the noise floor: nothing left to explain "
                    "beyond measurement noise")
        return (f"no single catalogue effect explains a real part of the {excess:.3f} NRMSE above noise; the best, "
                f"{top['effect']}, removes {top['share_of_excess_removed']:.0%} of it. Check parameters with "
                "`diagbench fit` or consider a missing effect outside the catalogue")
    cat = EFFECTS[verdict].category
    p = ", ".join(f"{k} = {v:g}" for k, v in top["params"].items()) or "no parameters"
    if cat == "parameter":
        return (f"{verdict} ({p}) explains the error best: this is a wrong parameter, not missing physics. Fit the "
                "cornering stiffnesses instead: `diagbench fit --params cornering_stiffness_front,"
                "cornering_stiffness_rear`")
    msg = f"add {verdict} ({p}): it removes {top['share_of_excess_removed']:.0%} of the error above noise"
    if verdict == "steering_dead_time" and top["params"].get("dead_time", 0) < 0:
        msg += ("; the dead time is negative: the logged steer lags the vehicle (logger or bus latency), which "
                "is a property of the measurement, not of the car")
    return msg


def explain_steps(vehicle, t, steer, speed, y, steps: int = 1, **kw) -> list:
    """Repeat :func:`explain`, adding each verdict (with its fitted parameters) to the model.

    Parameters already added are re-fitted together with each new candidate.
    Returns the list of explain results, one per step (it stops early on a null verdict).
    """
    import dataclasses

    results, v = [], vehicle
    for _ in range(int(steps)):
        added = [f"{e}.{p}" for e in v.effects if e not in vehicle.effects for p in EFFECTS[e].params]
        r = explain(v, t, steer, speed, y, refit=added, **kw)
        results.append(r)
        if r["verdict"] is None:
            break
        v = dataclasses.replace(v, effects={k: dict(p) for k, p in r["verdict_all_params"].items()})
    return results
