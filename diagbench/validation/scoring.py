"""How ``explain`` fits and scores a candidate effect: cross-validation over blocks or logs.

The record (one or several logs, each cut into pieces) is divided into
contiguous *blocks* of about :data:`BLOCK_SECONDS` (at least
:data:`MIN_BLOCKS` of them when the record allows).  *Folds* are the logs
when there are several (fit on the others, score on this one), otherwise
the even and the odd blocks: both halves span the whole record, so an effect
that acts only in a part of it (the tyre limit in a step steer) is fitted and
scored where it acts.  Every sample gets an out-of-sample (cross-validated)
prediction; the candidate's score is the overall NRMSE of those predictions.

Fitting per fold: a one-parameter effect by a batched coarse grid, a batched
fine grid and a parabola (three simulations for all folds together, robust
against local minima); several parameters, or vehicle parameters fitted
jointly (``explain --fit``), by trust-region least squares.  Parameters in an
effect's ``explain_fixed`` stay put (``sensor_delay`` is fitted relative to
the yaw-rate gyro: a latency common to all channels is a steering dead time
in a log, and the simpler effect should carry it).  Variants that
differ only in the measurement chain share one simulation of the vehicle
(:mod:`vehicle_models.response`), so sensor candidates cost almost nothing.

Significance (:func:`judge`): the baseline must be clearly above the noise
floor, the candidate must remove a real share of the excess out of sample,
and its block gains must not be a fit to noise — the error it adds in the
blocks where it does worse must be small against the error it removes where
it does better (``harm <= max_harm``).  Unlike a sign test over blocks this
lets a local effect pass (large gains in a few blocks, none elsewhere) while a
fit to noise (gains of both signs, of similar size) fails.  A sign-flip
randomisation p-value of the block gains is reported as evidence.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vehicle_models.effects import EFFECTS, effects_of
from vehicle_models.response import OUT, simulate_models

from diagbench.validation.fit import fit_parameters, nrmse_per_signal
from diagbench.validation.metrics import estimate_lag

__all__ = ["Problem", "Candidate", "fit_candidate", "judge", "evidence", "signals_of", "apply_values", "BLOCK_SECONDS",
           "MIN_BLOCKS", "REGIME_EDGES"]

#: target block length [s] and the least number of blocks
BLOCK_SECONDS = 2.0
MIN_BLOCKS = 10
#: |a_y| bin edges [m/s^2] of the evidence per regime
REGIME_EDGES = (0.0, 2.0, 4.0, 6.0, 8.0, np.inf)


@dataclass
class Problem:
    """One record to explain: the model's inputs, the measured outputs, folds and blocks.

    Parameters
    ----------
    vehicle : VehicleParams
        The baseline model (its effects included).
    t, steer, speed : (T,) arrays
        Model time [s], road-wheel angle [rad], speed [m/s].
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate``.
    segments : tuple of (int, int)
        Pieces simulated separately from matched initial states.
    log_index : (T,) int array
        Log of every sample (folds are the logs when there are several).
    fit_names : tuple of str
        Vehicle or effect parameters fitted jointly with every candidate (and the baseline).
    initial : str
        How each piece's initial state is chosen (``estimate``: fitted for every variant).
    intersample : str
        How the inputs vary between samples (``foh``: linearly).
    """

    vehicle: object
    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    y: np.ndarray
    segments: tuple
    log_index: np.ndarray
    fit_names: tuple = ()
    initial: str = "estimate"
    intersample: str = "foh"
    blocks: list = field(init=False)
    fold: np.ndarray = field(init=False)

    def __post_init__(self):
        dt = float(np.median(np.diff(self.t))) if self.t.size > 1 else 0.01
        total = sum(b - a for a, b in self.segments)
        n_target = max(MIN_BLOCKS, int(round(total * dt / BLOCK_SECONDS)))
        per = max(int(round(total / n_target)), 10)
        self.blocks = []
        for a, b in self.segments:
            k = max(1, int(round((b - a) / per)))
            self.blocks += [blk for blk in np.array_split(np.arange(a, b), k) if blk.size]
        self.fold = np.full(self.t.size, -1)
        logs = np.unique(self.log_index)
        if logs.size >= 2:
            self.fold = np.searchsorted(logs, self.log_index)
        else:
            for i, blk in enumerate(self.blocks):
                self.fold[blk] = i % 2

    @property
    def n_folds(self) -> int:
        """Number of folds."""
        return int(self.fold.max()) + 1

    def simulate(self, variants) -> np.ndarray:
        """Outputs (n, T, 3) of ``(vehicle, effects mapping)`` variants."""
        return simulate_models([(v, effects_of(e)) for v, e in variants], self.t, self.steer, self.speed,
                               segments=self.segments, y=self.y, initial=self.initial,
                               intersample=self.intersample)

    def cost(self, yhat, mask) -> float:
        """Mean NRMSE over the three signals on ``mask``."""
        return float(np.mean(list(nrmse_per_signal(self.y, yhat, mask).values())))


@dataclass
class Candidate:
    """A fitted candidate: cross-validated predictions and the parameters of every fold.

    Parameters
    ----------
    effects : dict
        The model's effects with the candidate (parameters fitted on all folds: their mean).
    vehicle : VehicleParams
        The vehicle with ``fit_names`` fitted (fold mean).
    cv : (T, 3) array
        Out-of-sample predictions.
    fold_params : list of dict
        Fitted values per fold, ``name -> value``.
    at_bound : list of str
        Parameters whose fit ended on a search bound in some fold.
    """

    effects: dict
    vehicle: object
    cv: np.ndarray
    fold_params: list
    at_bound: list


def _grid_fit(prob: Problem, effs: dict, name: str) -> list:
    """Per fold, the best value of a one-parameter effect (coarse grid, fine grid, parabola)."""
    p, spec = next(iter(EFFECTS[name].params.items()))
    v = prob.vehicle

    def sims(values):
        return prob.simulate([(v, {**effs, name: {p: float(g)}}) for g in values])

    coarse = np.linspace(spec.lower, spec.upper, 13)
    yc = sims(coarse)
    step = coarse[1] - coarse[0]
    fines, masks = [], []
    for f in range(prob.n_folds):
        train = prob.fold != f
        k = int(np.nanargmin([prob.cost(yi, train) for yi in yc]))
        fines.append(np.clip(np.linspace(coarse[k] - step, coarse[k] + step, 9), spec.lower, spec.upper))
        masks.append(train)
    yf = sims(np.concatenate(fines)).reshape(prob.n_folds, 9, *prob.y.shape)
    best = []
    for f, (fine, train) in enumerate(zip(fines, masks)):
        c = np.array([prob.cost(yi, train) for yi in yf[f]])
        j = int(np.nanargmin(c))
        b = fine[j]
        if 0 < j < fine.size - 1:  # vertex of the parabola through the best three
            x3, y3 = fine[j - 1:j + 2], c[j - 1:j + 2]
            den = (x3[0] - x3[1]) * (x3[0] - x3[2]) * (x3[1] - x3[2])
            if den != 0:
                a = (x3[2] * (y3[1] - y3[0]) + x3[1] * (y3[0] - y3[2]) + x3[0] * (y3[2] - y3[1])) / den
                bb = (x3[2] ** 2 * (y3[0] - y3[1]) + x3[1] ** 2 * (y3[2] - y3[0]) + x3[0] ** 2 * (y3[1] - y3[2])) / den
                if a > 0:
                    b = float(np.clip(-bb / (2 * a), x3[0], x3[2]))
        best.append({f"{name}.{p}": float(b)})
    return best


def _ls_fit(prob: Problem, effs: dict, names: list, vehicle) -> tuple:
    """Per fold, least-squares values of ``names`` (effect and vehicle parameters)."""
    out, bound = [], set()
    x0 = None
    for f in range(prob.n_folds):
        fr = fit_parameters(vehicle, effs, names, prob.t, prob.steer, prob.speed, prob.y, mask=prob.fold != f,
                            max_nfev=20, x0=x0, segments=prob.segments, initial=prob.initial,
                            intersample=prob.intersample)
        out.append(dict(zip(names, map(float, fr.values_))))
        bound |= set(fr.at_bound)
        x0 = fr.values_  # a warm start for the next fold
    return out, sorted(bound)


def apply_values(vehicle, effs: dict, values: dict):
    """The vehicle and effects with ``values`` (``name -> value``, vehicle keys or ``effect.param``).

    Parameters
    ----------
    vehicle : VehicleParams
    effs : dict
        Effect name -> parameters.
    values : dict
        ``name -> value``.

    Returns
    -------
    (VehicleParams, dict)
        New objects; the arguments are not changed.
    """
    import dataclasses

    effs = {k: dict(p) for k, p in effs.items()}
    changes = {}
    for n, val in values.items():
        if "." in n:
            e, p = n.split(".", 1)
            effs.setdefault(e, {})[p] = float(val)
        else:
            changes[n] = float(val)
    return (dataclasses.replace(vehicle, **changes) if changes else vehicle), effs


def fit_candidate(prob: Problem, base_effects: dict, name) -> Candidate:
    """Fit a candidate effect (``None``: the baseline) per fold and predict every fold out of sample.

    Parameters
    ----------
    prob : Problem
    base_effects : dict
        The baseline model's effects.
    name : str, tuple of str or None
        Candidate effect name, or several fitted jointly (a pair); ``None``
        fits only ``prob.fit_names`` (or nothing).

    Returns
    -------
    Candidate
    """
    effs = {k: dict(v) for k, v in base_effects.items()}
    names = list(prob.fit_names)
    free = []
    group = () if name is None else ((name,) if isinstance(name, str) else tuple(name))
    for n in group:
        cls = EFFECTS[n]
        effs[n] = {p: cls.explain_fixed.get(p, s.initial) for p, s in cls.params.items()}
        own = [p for p in cls.params if p not in cls.explain_fixed]
        free += own
        names = [f"{n}.{p}" for p in own] + [x for x in names if not x.startswith(n + ".")]
    name = group[0] if len(group) == 1 else (None if not group else group)
    if not names:
        y = prob.simulate([(prob.vehicle, effs)])[0]
        return Candidate(effs, prob.vehicle, y, [], [])
    if isinstance(name, str) and len(names) == 1 and len(free) == 1 and len(EFFECTS[name].params) == 1:
        fold_params, bound = _grid_fit(prob, effs, name), []
        spec = next(iter(EFFECTS[name].params.values()))
        for fp in fold_params:
            val = next(iter(fp.values()))
            if min(val - spec.lower, spec.upper - val) <= 0.005 * (spec.upper - spec.lower):
                bound = [names[0]]
    else:
        fold_params, bound = _ls_fit(prob, effs, names, prob.vehicle)
    variants = [apply_values(prob.vehicle, effs, fp) for fp in fold_params]
    ys = prob.simulate(variants)
    cv = np.full(prob.y.shape, np.nan)
    for f in range(prob.n_folds):
        sel = prob.fold == f
        cv[sel] = ys[f][sel]
    mean = {n: float(np.mean([fp[n] for fp in fold_params])) for n in fold_params[0]}
    v_all, e_all = apply_values(prob.vehicle, effs, mean)
    return Candidate(e_all, v_all, cv, fold_params, bound)


def block_errors(prob: Problem, yhat) -> np.ndarray:
    """Per block, the out-of-sample squared error summed over the three signals (each over its variance): (n_blocks,).

    What the one-standard-error rule of ``explain`` compares candidates on
    (:func:`diagbench.validation.explain.explain_signals`).

    Parameters
    ----------
    prob : Problem
    yhat : (T, 3) array
        Out-of-sample predictions.

    Returns
    -------
    (n_blocks,) array
    """
    return _block_sse(prob, yhat).sum(axis=1)


def _block_sse(prob: Problem, yhat) -> np.ndarray:
    """Per block and signal, the squared error normalised by the signal's variance: (n_blocks, 3)."""
    var = np.array([np.nanvar(prob.y[:, i]) for i in range(3)])
    var = np.where(var > 0, var, 1.0)
    e2 = np.nan_to_num((prob.y - yhat) ** 2 / var)
    return np.array([e2[b].sum(axis=0) for b in prob.blocks])


def signals_of(names) -> tuple:
    """The signals candidate effects act on, in :data:`OUT` order (what they are scored on).

    An effect's ``signals`` attribute names them (a sensor effect on its
    sensor); effects without one (the vehicle's physics, a wrong parameter, an
    input effect) act on all three.

    Parameters
    ----------
    names : str or sequence of str
        Effect name(s).

    Returns
    -------
    tuple of str
    """
    names = (names,) if isinstance(names, str) else tuple(names)
    acts = set()
    for n in names:
        acts |= set(getattr(EFFECTS[n], "signals", None) or OUT)
    return tuple(k for k in OUT if k in acts)


def _flip_p(g: np.ndarray, n_draws: int = 4000) -> float:
    """One-sided sign-flip randomisation p-value of ``sum(g) > 0`` (exact up to 12 blocks; seeded)."""
    g = g[np.abs(g) > 0]
    if g.size == 0:
        return 1.0
    obs = g.sum()
    if g.size <= 12:
        signs = 1 - 2 * ((np.arange(2 ** g.size)[:, None] >> np.arange(g.size)) & 1)
    else:
        signs = np.random.default_rng(0).choice([-1.0, 1.0], size=(n_draws, g.size))
    return float(np.mean(signs @ np.abs(g) >= obs - 1e-12))


def judge(prob: Problem, base_cv, cand_cv, floor, min_excess: float, min_share: float,
          max_harm: float, signals=OUT) -> dict:
    """Scores and significance of a candidate against the baseline (both cross-validated), per signal.

    The candidate is judged on the ``signals`` it acts on (:func:`signals_of`):
    their mean excess over the noise floor must exceed ``min_excess``, the
    candidate must remove ``min_share`` of it, and the error it adds in the
    blocks where it does worse on those signals must stay below ``max_harm``
    of the error it removes where it does better.  The harm rule also holds
    on every other signal: on none may it add more than ``max_harm`` of the
    error it removes on its own signals.

    Parameters
    ----------
    prob : Problem
    base_cv, cand_cv : (T, 3) arrays
        Out-of-sample predictions of the baseline and the candidate.
    floor : dict or float
        Noise-floor NRMSE per signal (a float: the same for all).
    min_excess, min_share, max_harm : float
        The significance rule.
    signals : sequence of str
        The signals the candidate is scored on.

    Returns
    -------
    dict
        ``overall_nrmse, nrmse, gain, share_of_excess_removed, blocks_improved, harm, flip_p, significant``
        (on the scored signals; ``overall_nrmse`` and ``nrmse`` over all three), ``scored_on``, and
        ``by_signal``: per signal ``excess, gain, share_of_excess_removed, harm``.
    """
    allm = np.ones(prob.t.size, bool)
    base_n = nrmse_per_signal(prob.y, base_cv, allm)
    cand_n = nrmse_per_signal(prob.y, cand_cv, allm)
    fl = floor if isinstance(floor, dict) else {k: float(floor) for k in OUT}
    S = [OUT.index(k) for k in signals]
    cand_o = float(np.mean(list(cand_n.values())))
    excess = float(np.mean([base_n[OUT[i]] - fl[OUT[i]] for i in S]))
    gain = float(np.mean([base_n[OUT[i]] - cand_n[OUT[i]] for i in S]))
    g = _block_sse(prob, base_cv) - _block_sse(prob, cand_cv)  # (blocks, 3)
    gs = g[:, S].sum(axis=1)
    pos_s, neg_s = np.clip(g, 0, None).sum(axis=0), np.clip(-g, 0, None).sum(axis=0)
    pos = float(pos_s[S].sum())
    harm = float(neg_s[S].sum()) / pos if pos > 0 else np.inf
    worst_other = max([float(neg_s[i]) / pos if pos > 0 else np.inf for i in range(3) if i not in S], default=0.0)
    sig = bool(excess > min_excess and gain > min_share * excess and harm <= max_harm and worst_other <= max_harm)
    by = {}
    for i, k in enumerate(OUT):
        ex = base_n[k] - fl[k]
        gk = base_n[k] - cand_n[k]
        by[k] = {"excess": round(ex, 6), "gain": round(gk, 6),
                 "share_of_excess_removed": round(gk / ex, 4) if ex > 0 else None,
                 "harm": round(float(neg_s[i] / pos_s[i]), 4) if pos_s[i] > 0 else None}
    return {"overall_nrmse": round(cand_o, 6), "nrmse": {k: round(v, 6) for k, v in cand_n.items()},
            "gain": round(gain, 6), "share_of_excess_removed": round(gain / excess, 4) if excess > 0 else None,
            "blocks_improved": f"{int(np.sum(gs > 0))}/{gs.size}", "harm": round(harm, 4) if np.isfinite(harm) else None,
            "flip_p": round(_flip_p(gs), 5), "significant": sig, "scored_on": list(signals), "by_signal": by}


def evidence(prob: Problem, base_cv, cand_cv) -> dict:
    """Where a candidate helps: per signal, per |a_y| regime, and the change of the lag.

    Parameters
    ----------
    prob : Problem
    base_cv, cand_cv : (T, 3) arrays
        Out-of-sample predictions.

    Returns
    -------
    dict
        ``error_reduction_by_signal``, ``signal`` (where it helps most), ``regimes``
        (list of ``abs_ay_from, abs_ay_to`` [m/s²], ``nrmse_before, nrmse_after, samples``),
        ``region`` (the regime with the largest drop), ``lag_before``, ``lag_after`` [s].
    """
    y = prob.y
    red = {}
    for i, k in enumerate(OUT):
        eb = np.sqrt(np.nansum((y[:, i] - base_cv[:, i]) ** 2))
        ew = np.sqrt(np.nansum((y[:, i] - cand_cv[:, i]) ** 2))
        red[k] = float(1.0 - ew / eb) if eb > 0 else 0.0
    best = max(red, key=red.get)
    ay = np.abs(y[:, 0])
    regimes = []
    for lo, hi in zip(REGIME_EDGES[:-1], REGIME_EDGES[1:]):
        m = (ay >= lo) & (ay < hi)
        if m.sum() < 20:
            continue
        b = float(np.mean(list(nrmse_per_signal(y, base_cv, m).values())))
        c = float(np.mean(list(nrmse_per_signal(y, cand_cv, m).values())))
        regimes.append({"abs_ay_from": lo, "abs_ay_to": None if not np.isfinite(hi) else hi,
                        "nrmse_before": round(b, 4), "nrmse_after": round(c, 4), "samples": int(m.sum())})
    ev = {"error_reduction_by_signal": {k: round(v, 4) for k, v in red.items()}, "signal": best,
          "regimes": regimes}
    drops = [(r["nrmse_before"] - r["nrmse_after"], r) for r in regimes if np.isfinite(r["nrmse_before"])]
    if drops:
        d, r = max(drops, key=lambda x: x[0])
        ev["region"] = {"abs_ay_from": r["abs_ay_from"], "abs_ay_to": r["abs_ay_to"], "nrmse_drop": round(d, 4)}
    i = OUT.index(best)
    dt = float(np.median(np.diff(prob.t))) if prob.t.size > 1 else 0.01
    ok = np.isfinite(y[:, i]) & np.isfinite(base_cv[:, i]) & np.isfinite(cand_cv[:, i])
    ev["lag_before"] = round(float(estimate_lag(y[ok, i], base_cv[ok, i], dt)[0]), 4)
    ev["lag_after"] = round(float(estimate_lag(y[ok, i], cand_cv[ok, i], dt)[0]), 4)
    return ev
