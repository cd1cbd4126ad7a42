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

from dataclasses import dataclass, field

import numpy as np

from diagbench.errors import DataError
from vehicle_models.effects import EFFECTS, effects_of

from .fit import fit_parameters, nrmse_per_signal
from .metrics import estimate_lag
from vehicle_models.response import OUT, simulate_models

__all__ = ["noise_floor", "explain_signals", "explain_steps", "ExplainResult", "DEFAULT_CANDIDATES"]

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


@dataclass(frozen=True)
class _Problem:
    """One measurement to explain: the model's inputs, the measured outputs and the fit window."""

    vehicle: object
    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    y: np.ndarray
    fit_mask: np.ndarray

    def simulate(self, effect_maps) -> np.ndarray:
        """Outputs (n, T, 3) of the vehicle with each effect mapping of ``effect_maps``."""
        return simulate_models([(self.vehicle, effects_of(e)) for e in effect_maps], self.t, self.steer, self.speed)

    def fit_cost(self, effect_maps) -> np.ndarray:
        """Mean NRMSE on the fit window of each variant."""
        return np.array([np.mean(list(nrmse_per_signal(self.y, yi, self.fit_mask).values()))
                         for yi in self.simulate(effect_maps)])


def _fit_one_parameter(prob: _Problem, effs: dict, name: str) -> dict:
    """Batched coarse grid, batched fine grid, parabola: three simulations in all, robust to local minima."""
    p, spec = next(iter(EFFECTS[name].params.items()))

    def cost(values):
        return prob.fit_cost([{**effs, name: {p: float(g)}} for g in values])

    coarse = np.linspace(spec.lower, spec.upper, 13)
    c = cost(coarse)
    k = int(np.nanargmin(c))
    step = coarse[1] - coarse[0]
    fine = np.clip(np.linspace(coarse[k] - step, coarse[k] + step, 9), spec.lower, spec.upper)
    f = cost(fine)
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


def _fit_candidate(prob: _Problem, effects: dict, name: str, refit):
    """Fit the candidate's parameters (and those listed in ``refit``) on the fit window."""
    cls = EFFECTS[name]
    effs = {**{k: dict(v) for k, v in effects.items()}, name: {p: s.initial for p, s in cls.params.items()}}
    names = [f"{name}.{p}" for p in cls.params] + [n for n in refit if not n.startswith(name + ".")]
    if not names:
        return effs, None
    if len(cls.params) == 1:
        effs = _fit_one_parameter(prob, effs, name)
        if not refit or cls.nonlinear:
            # the grid is the fit (resolution 1/48 of the search range, refined by a parabola); a nonlinear
            # candidate keeps the re-fitted parameters at their current values (the slow path)
            return effs, None
    x0 = [effs[n.split(".")[0]][n.split(".")[1]] for n in names]
    fr = fit_parameters(prob.vehicle, effs, names, prob.t, prob.steer, prob.speed, prob.y, mask=prob.fit_mask,
                        max_nfev=30, x0=x0)
    return fr.effects_, fr


@dataclass
class _Baseline:
    """The baseline model's scores on the held-out window and its blocks."""

    y: np.ndarray
    nrmse: dict
    floor: dict
    blocks: list
    block_scores: list

    @property
    def overall(self) -> float:
        return _overall(self.nrmse)

    @property
    def excess(self) -> float:
        return self.overall - _overall(self.floor)


def _baseline(prob: _Problem, base_effs: dict, fit_fraction: float) -> _Baseline:
    hold = ~prob.fit_mask
    base = prob.simulate([base_effs])[0]
    base_n = nrmse_per_signal(prob.y, base, hold)
    floor = noise_floor(prob.y[hold])
    for k in OUT:
        if not (np.isfinite(floor[k]) and np.isfinite(base_n[k])):
            raise DataError(f"signal '{k}' has no spread in the held-out part of the record (the last "
                            f"{1 - fit_fraction:.0%}): there is nothing to score the model on; use a record with "
                            "excitation throughout")
    blocks = np.array_split(np.flatnonzero(hold), N_BLOCKS)
    scores = [_overall(nrmse_per_signal(prob.y[b], base[b])) for b in blocks]
    return _Baseline(base, base_n, floor, blocks, scores)


def _score_candidate(prob: _Problem, b: _Baseline, name: str, effs: dict, fr, thresholds) -> dict:
    """The ranking row of one fitted candidate (held-out scores, significance, evidence)."""
    min_excess, min_share, max_p = thresholds
    hold = ~prob.fit_mask
    yw = prob.simulate([effs])[0]
    wn = nrmse_per_signal(prob.y, yw, hold)
    wo = _overall(wn)
    base_o, excess = b.overall, b.excess
    gain = base_o - wo
    g_blocks = np.array(b.block_scores) - [_overall(nrmse_per_signal(prob.y[blk], yw[blk])) for blk in b.blocks]
    improved = int(np.sum(g_blocks > 0))
    p_sign = _sign_test_p(improved, g_blocks.size)
    return {
        "effect": name,
        "category": EFFECTS[name].category,
        "params": {k: round(float(v), 6) for k, v in effs[name].items()},
        "all_params": {k: {p: round(float(x), 6) for p, x in v.items()} for k, v in effs.items()},
        "overall_nrmse": round(wo, 6),
        "nrmse": {k: round(v, 6) for k, v in wn.items()},
        "error_reduction": round(1.0 - wo / base_o, 6) if base_o > 0 else 0.0,
        "share_of_excess_removed": round(gain / excess, 4) if excess > 0 else None,
        "significant": bool(excess > min_excess and gain > min_share * excess and p_sign <= max_p),
        "blocks_improved": f"{improved}/{g_blocks.size}",
        "sign_test_p": round(p_sign, 5),
        "std_errors": ({n: (None if not np.isfinite(s) else float(s)) for n, s in zip(fr.names, fr.std_errors_)}
                       if fr is not None else {}),
        "evidence": _evidence(prob.t, prob.y, b.y, yw, hold, float(np.median(np.diff(prob.t)))),
    }


@dataclass
class ExplainResult:
    """Outcome of :func:`explain_signals`: the candidates ranked, the verdict and the advice.

    Parameters
    ----------
    baseline : dict
        ``signals`` (per-signal ``nrmse``, ``fit_percent``), ``overall_nrmse`` and
        ``effects`` of the model as given (held-out window).
    noise_floor : dict
        ``signals`` and ``overall_nrmse`` that white measurement noise alone gives.
    excess_over_noise : float
        Baseline overall NRMSE minus the noise floor.
    fit_fraction : float
        Share of the record the candidates were fitted on (the rest scores them).
    ranking : list of dict
        One row per candidate, best first: ``effect, category, params`` (fitted),
        ``all_params`` (the whole model), ``overall_nrmse, nrmse, error_reduction,
        share_of_excess_removed, significant, blocks_improved, sign_test_p,
        std_errors, evidence``.
    verdict : str or None
        The best significant effect, or None.
    verdict_category : str or None
        ``physics``, ``sensor`` or ``parameter``.
    verdict_params, verdict_all_params : dict or None
        The verdict's fitted parameters, and the whole model's effects with it.
    advice : str
        What to do next, in one sentence.
    steps : list of ExplainResult
        With several steps (:func:`explain_steps`), every step's result (this is the first).
    """

    baseline: dict
    noise_floor: dict
    excess_over_noise: float
    fit_fraction: float
    ranking: list
    verdict: str | None
    verdict_category: str | None
    verdict_params: dict | None
    verdict_all_params: dict | None
    advice: str
    steps: list = field(default_factory=list, repr=False)

    @property
    def best(self) -> dict | None:
        """The ranking row of the verdict (None without a verdict)."""
        return next((r for r in self.ranking if r["effect"] == self.verdict), None) if self.verdict else None

    def error_history(self) -> list:
        """Overall and per-signal held-out NRMSE of the baseline and after each added verdict.

        Returns
        -------
        list of dict
            ``{model, overall_nrmse, signals}``, ``model`` = ``baseline`` or ``+ effect``.
        """
        hist = [{"model": "baseline", "overall_nrmse": self.baseline["overall_nrmse"],
                 "signals": {k: v["nrmse"] for k, v in self.baseline["signals"].items()}}]
        for s in self.steps or [self]:
            if s.verdict is None:
                break
            b = s.best
            hist.append({"model": f"+ {s.verdict}", "overall_nrmse": b["overall_nrmse"], "signals": dict(b["nrmse"])})
        return hist

    def final_effects(self) -> dict:
        """The effects of the model after the last step with a verdict (the baseline's without one)."""
        out = dict(self.baseline["effects"])
        for s in self.steps or [self]:
            if s.verdict is None:
                break
            out = {k: dict(p) for k, p in s.verdict_all_params.items()}
        return out

    def to_dict(self) -> dict:
        """The ``explain.json`` structure (plain types).

        Returns
        -------
        dict
        """
        out = {k: getattr(self, k) for k in ("baseline", "noise_floor", "excess_over_noise", "fit_fraction",
                                             "ranking", "verdict", "verdict_category", "verdict_params",
                                             "verdict_all_params", "advice")}
        if len(self.steps) > 1:
            out["steps"] = [{"verdict": s.verdict, "verdict_params": s.verdict_params, "baseline": s.baseline,
                             "advice": s.advice, "ranking": s.ranking} for s in self.steps]
        out["error_history"] = self.error_history()
        return out


def explain_signals(vehicle, t, steer, speed, y, candidates=None, fit_fraction: float = 0.7,
                    min_excess: float = 0.01, min_share: float = 0.2, max_p: float = 0.06,
                    refit=()) -> ExplainResult:
    """Rank the candidate effects for one measurement (arrays; :func:`diagbench.explain` takes a Measurement).

    Parameters
    ----------
    vehicle : VehicleParams
        Its ``effects`` are the baseline model.
    t, steer, speed : (T,) arrays
        Uniform time [s], road-wheel angle [rad], speed [m/s].
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (SI).
    candidates : sequence of str, optional
        Effect names; default every catalogue effect the vehicle does not have.
    fit_fraction : float
        Share of the record used to fit (the rest scores).
    min_excess, min_share, max_p : float
        Significance rule (module docstring).
    refit : sequence of str
        Parameter names (``effect.param``) re-fitted together with each candidate.

    Returns
    -------
    ExplainResult

    Raises
    ------
    DataError
        If a signal has no spread in the held-out window.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    split = int(round(fit_fraction * t.size))
    fit_mask = np.zeros(t.size, bool)
    fit_mask[:split] = True
    prob = _Problem(vehicle, t, np.asarray(steer, float), np.asarray(speed, float), y, fit_mask)
    base_effs = {k: dict(v) for k, v in vehicle.effects.items()}
    b = _baseline(prob, base_effs, fit_fraction)
    ranking = []
    for name in (c for c in (candidates or DEFAULT_CANDIDATES) if c not in base_effs):
        effs, fr = _fit_candidate(prob, base_effs, name, refit)
        ranking.append(_score_candidate(prob, b, name, effs, fr, (min_excess, min_share, max_p)))
    ranking.sort(key=lambda r: r["overall_nrmse"])
    top = ranking[0] if ranking else None
    verdict = top["effect"] if top is not None and top["significant"] else None
    res = ExplainResult(
        baseline={"signals": {k: {"nrmse": round(v, 6), "fit_percent": round(100 * (1 - v), 3)}
                              for k, v in b.nrmse.items()},
                  "overall_nrmse": round(b.overall, 6), "effects": base_effs},
        noise_floor={"signals": {k: round(v, 6) for k, v in b.floor.items()},
                     "overall_nrmse": round(_overall(b.floor), 6)},
        excess_over_noise=round(b.excess, 6), fit_fraction=fit_fraction, ranking=ranking, verdict=verdict,
        verdict_category=EFFECTS[verdict].category if verdict else None,
        verdict_params=top["params"] if verdict else None,
        verdict_all_params=top["all_params"] if verdict else None,
        advice=_advice(top, verdict, b.excess, min_excess))
    res.steps = [res]
    return res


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


def explain_steps(vehicle, t, steer, speed, y, steps: int = 1, **kw) -> ExplainResult:
    """Repeat :func:`explain_signals`, adding each verdict (with its fitted parameters) to the model.

    Parameters already added are re-fitted together with each new candidate.

    Parameters
    ----------
    vehicle : VehicleParams
    t, steer, speed, y : arrays
        As for :func:`explain_signals`.
    steps : int
        Most verdicts to add (it stops early on a null verdict).
    **kw
        Passed to :func:`explain_signals`.

    Returns
    -------
    ExplainResult
        The first step's result; ``.steps`` holds every step's.
    """
    import dataclasses

    results, v = [], vehicle
    for _ in range(int(steps)):
        added = [f"{e}.{p}" for e in v.effects if e not in vehicle.effects for p in EFFECTS[e].params]
        r = explain_signals(v, t, steer, speed, y, refit=added, **kw)
        results.append(r)
        if r.verdict is None:
            break
        v = dataclasses.replace(v, effects={k: dict(p) for k, p in r.verdict_all_params.items()})
    first = results[0]
    first.steps = results
    return first
