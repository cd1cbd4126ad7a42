"""Rank candidate missing effects (``diagbench explain``) and add the ones the data need.

For each catalogue effect the model does not have yet, its parameters are
fitted and the extended model is scored out of sample
(:mod:`~diagbench.validation.scoring`: cross-validation over interleaved
blocks of the record, or over the logs when there are several).  The
ranking is by the cross-validated ``overall_nrmse`` (mean over ``ay,
yaw_rate, roll_rate``).  ``fit`` names vehicle parameters (e.g. the cornering
stiffnesses) fitted jointly with every candidate *and* with the baseline, so a
missing effect is not masked by a stiffness that moved to compensate it, and
a wrong stiffness is not taken for a missing effect.

Significance: the baseline must be clearly above the *noise floor*, the
candidate must remove a real share of the excess out of sample, and it must
not be a fit to noise (:func:`~diagbench.validation.scoring.judge`)::

    excess      = nrmse_baseline - noise_floor             (cross-validated)
    gain        = nrmse_baseline - nrmse_with
    significant = excess > min_excess and gain > min_share * excess and harm <= max_harm

``harm`` is the error a candidate adds in the blocks where it does worse over
the error it removes where it does better: a local effect (tyre saturation in
the few seconds at the limit) passes, a fit to noise does not.  Among
significant candidates that remove nearly the same error (within
:data:`TIE_SHARE`) the one with fewer parameters wins: a common latency of all
three sensors and a steering dead time are the same thing in a log.

The noise floor of each signal is estimated from the data themselves: the
white-noise level from the second differences (``std(diff(y, 2)) / sqrt(6)``)
divided by the signal's spread.  A parameter fitted onto its search bound is
flagged (``at_bound``) and the advice says so.  A ``parameter`` verdict
(``cornering_stiffness_scale``) is not added as an effect: :func:`explain_steps`
re-fits the vehicle parameters it points at instead.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from diagbench.core.errors import DataError
from vehicle_models.effects import EFFECTS
from vehicle_models.response import OUT

from diagbench.validation.fit import fit_parameters
from diagbench.validation.excitation import excitation, parameter_spread
from diagbench.validation.scoring import Candidate, Problem, apply_values, block_errors, evidence, fit_candidate, judge, signals_of

__all__ = ["noise_floor", "explain_signals", "explain_steps", "ExplainResult", "DEFAULT_CANDIDATES", "TIE_SHARE"]

DEFAULT_CANDIDATES = tuple(EFFECTS)
#: candidates whose gain is within this share of the best one's count as a tie (fewer parameters win)
TIE_SHARE = 0.1
#: ... and so do those whose block-wise out-of-sample error is within this many standard errors of the
#: best one's (the one-standard-error rule of cross-validation, on paired block differences)
TIE_SE = 1.0
#: when no single candidate passes, pairs of the best this many are fitted jointly
PAIR_POOL = 4
#: the name of a pair verdict joins its two effects
PAIR_SEP = "+"
#: two significant candidates whose gains overlap on less than this share of the signals' error (each
#: candidate's positive per-signal gains as shares of its own) fix different things: they are fitted as a pair
COMPLEMENT_OVERLAP = 0.3


def noise_floor(y: np.ndarray) -> dict:
    """Estimated NRMSE that white measurement noise alone gives, per output column of ``y`` (T, 3).

    ``sigma = std(diff(y, 2)) / sqrt(6)`` (white noise of variance ``sigma^2``
    has second differences of variance ``6 sigma^2``) over ``std(y)``, on the
    finite samples of each column.

    Parameters
    ----------
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (SI; NaN for missing samples).

    Returns
    -------
    dict of str to float
        Signal name -> noise-floor NRMSE [-]; NaN for a signal without spread,
        0 with fewer than 4 finite samples.
    """
    out = {}
    for i, k in enumerate(OUT):
        a = y[:, i][np.isfinite(y[:, i])]
        sd = np.std(a)
        sigma = np.std(np.diff(a, 2)) / np.sqrt(6.0) if a.size > 3 else 0.0
        out[k] = float(sigma / sd) if sd > 0 else float("nan")
    return out


@dataclass
class ExplainResult:
    """Outcome of :func:`explain_signals`: the candidates ranked, the verdict and the advice.

    Parameters
    ----------
    baseline : dict
        ``signals`` (per-signal ``nrmse``, ``fit_percent``), ``overall_nrmse``,
        ``effects`` and ``fitted_vehicle`` of the model as given (cross-validated).
    noise_floor : dict
        ``signals`` and ``overall_nrmse`` that white measurement noise alone gives.
    excess_over_noise : float
        Baseline overall NRMSE minus the noise floor.
    fit_fraction : None
        Kept for old readers of explain.json (the scoring is cross-validated now).
    ranking : list of dict
        One row per candidate, best first: ``effect, category, n_params, params``
        (fitted), ``all_params`` (the whole model), ``fitted_vehicle``,
        ``fold_params``, ``at_bound``, ``overall_nrmse, nrmse, error_reduction,
        share_of_excess_removed, significant, blocks_improved, harm, flip_p,
        evidence, regimes``.
    verdict : str or None
        The chosen significant effect, or None.
    verdict_category : str or None
        ``physics``, ``sensor`` or ``parameter``.
    verdict_params, verdict_all_params : dict or None
        The verdict's fitted parameters, and the whole model's effects with it.
    advice : str
        What to do next, in one sentence.
    folds : int
        Number of cross-validation folds.
    scoring : str
        ``interleaved blocks`` or ``logs``.
    steps : list of ExplainResult
        With several steps (:func:`explain_steps`), every step's result (this is the first).
    final : dict
        The joint re-fit of all added effects after the last step (``values``,
        ``overall_nrmse``, ``at_bound``, ``vehicle``, ``effects``).
    refitted : dict
        For a parameter verdict: the re-fitted vehicle parameters.
    excitation : dict
        What the record holds (:func:`~diagbench.validation.excitation.excitation`):
        |a_y| range, steer-rate spectrum, speed and a_x ranges.
    hint : list
        When nothing passes and the error is above noise: physical terms outside
        the catalogue that explain a real share of what is left
        (:func:`~diagbench.validation.hint.residual_hint`); a hint, never a verdict.
    """

    baseline: dict
    noise_floor: dict
    excess_over_noise: float
    fit_fraction: float | None
    ranking: list
    verdict: str | None
    verdict_category: str | None
    verdict_params: dict | None
    verdict_all_params: dict | None
    advice: str
    folds: int = 2
    scoring: str = "interleaved blocks"
    steps: list = field(default_factory=list, repr=False)
    final: dict = field(default_factory=dict, repr=False)
    refitted: dict = field(default_factory=dict)
    excitation: dict = field(default_factory=dict)
    hint: list = field(default_factory=list)

    @property
    def best(self) -> dict | None:
        """The ranking row of the verdict (None without a verdict)."""
        return next((r for r in self.ranking if r["effect"] == self.verdict), None) if self.verdict else None

    def error_history(self) -> list:
        """Overall and per-signal cross-validated NRMSE of the baseline and after each step.

        Returns
        -------
        list of dict
            ``{model, overall_nrmse, signals}``; ``model`` is ``baseline``,
            ``+ effect`` or ``fit a, b`` (a parameter verdict), then
            ``joint re-fit`` (on all data) when effects were added.
        """
        hist = [{"model": "baseline", "overall_nrmse": self.baseline["overall_nrmse"],
                 "signals": {k: v["nrmse"] for k, v in self.baseline["signals"].items()}}]
        for s in self.steps or [self]:
            if s.verdict is None:
                break
            b = s.best
            label = f"fit {', '.join(s.refitted)}" if s.refitted else f"+ {s.verdict}"
            hist.append({"model": label, "overall_nrmse": b["overall_nrmse"], "signals": dict(b["nrmse"])})
        if self.final.get("values"):
            hist.append({"model": "joint re-fit (all data)", "overall_nrmse": round(self.final["overall_nrmse"], 6),
                         "signals": {k: round(v, 6) for k, v in self.final["nrmse"].items()}})
        return hist

    def final_vehicle(self):
        """The vehicle after all steps (with the joint re-fit; the vehicle as given when nothing was added).

        Returns
        -------
        VehicleParams or None
            None only for a result made by :func:`explain_signals` alone (no steps were run).
        """
        return self.final.get("vehicle")

    def final_effects(self) -> dict:
        """The effects of the model after the last step (the baseline's without a verdict)."""
        v = self.final_vehicle()
        return dict(v.effects) if v is not None else dict(self.baseline["effects"])

    def to_dict(self) -> dict:
        """The ``explain.json`` structure (plain types).

        Returns
        -------
        dict
        """
        out = {k: getattr(self, k) for k in ("baseline", "noise_floor", "excess_over_noise", "folds", "scoring",
                                             "ranking", "verdict", "verdict_category", "verdict_params",
                                             "verdict_all_params", "advice", "refitted", "excitation",
                                             "hint")}
        if len(self.steps) > 1:
            out["steps"] = [{"verdict": s.verdict, "verdict_params": s.verdict_params, "baseline": s.baseline,
                             "advice": s.advice, "refitted": s.refitted, "ranking": s.ranking} for s in self.steps]
        out["error_history"] = self.error_history()
        if self.final.get("values"):
            out["final"] = {k: self.final[k] for k in ("values", "overall_nrmse", "nrmse", "at_bound", "warnings")}
        return out


def _overall(d: dict) -> float:
    return float(np.mean([d[k] for k in OUT]))


def _members(name) -> tuple:
    """The effects of a ranking entry: ``"a"`` -> ``("a",)``, a pair ``"a+b"`` -> ``("a", "b")``."""
    return tuple(name) if isinstance(name, (tuple, list)) else tuple(str(name).split(PAIR_SEP))


def category_of(name) -> str:
    """The category of a verdict: an effect's own; a pair's ``physics`` if one member is, else ``sensor``."""
    cats = [EFFECTS[n].category for n in _members(name)]
    return cats[0] if len(cats) == 1 else ("physics" if "physics" in cats else "sensor")


def _row(prob: Problem, name, cand: Candidate, base: Candidate, floor: dict, rules) -> dict:
    members = _members(name)
    label = PAIR_SEP.join(members)
    sc = judge(prob, base.cv, cand.cv, floor, *rules, signals=signals_of(members))
    base_o = _overall({k: v for k, v in zip(OUT, _cv_nrmse(prob, base.cv))})
    spread = _spread(prob, members, cand) if sc["significant"] or sc["gain"] > 0.5 * rules[1] * max(
        float(np.mean([sc["by_signal"][k]["excess"] for k in sc["scored_on"]])), 0.0) else {}
    weak = [n for n, d in spread.items() if not d["identifiable"]]
    # a candidate none of whose parameters the log pins is not named; one with some is, the others said so and
    # held at their search start (a value the log does not determine is never reported as fitted)
    none_pinned = bool(spread) and len(weak) == len(spread)
    for n in weak:
        e, p = n.split(".", 1)
        cand.effects[e][p] = float(EFFECTS[e].params[p].initial)
    params = (cand.effects[members[0]].items() if len(members) == 1 else
              [(f"{m}.{p}", x) for m in members for p, x in cand.effects[m].items()])
    small = [m for m in members if _negligible(m, cand.effects[m], weak)]
    return {
        "effect": label,
        "effects": list(members),
        "std": {n: None if d["std"] is None else round(d["std"], 9) for n, d in spread.items()} or None,
        "not_identifiable": weak,
        "negligible": small,
        "category": category_of(members),
        "n_params": sum(len(EFFECTS[m].params) for m in members),
        "params": {k: round(float(v), 9) for k, v in params},
        "all_params": {k: {p: round(float(x), 9) for p, x in v.items()} for k, v in cand.effects.items()},
        "fitted_vehicle": {n: round(float(getattr(cand.vehicle, n)), 6) for n in prob.fit_names if "." not in n},
        "fold_params": cand.fold_params,
        "at_bound": cand.at_bound,
        "overall_nrmse": sc["overall_nrmse"],
        "nrmse": sc["nrmse"],
        "error_reduction": round(1.0 - sc["overall_nrmse"] / base_o, 6) if base_o > 0 else 0.0,
        "share_of_excess_removed": sc["share_of_excess_removed"],
        "scored_on": sc["scored_on"],
        "by_signal": sc["by_signal"],
        "gain": sc["gain"],
        "significant": sc["significant"] and not none_pinned and not small,
        "blocks_improved": sc["blocks_improved"],
        "harm": sc["harm"],
        "flip_p": sc["flip_p"],
        "evidence": evidence(prob, base.cv, cand.cv),
        "regimes": None,
        "block_error": [round(float(x), 6) for x in block_errors(prob, cand.cv)],
    }


def _negligible(name: str, values: dict, weak=()) -> bool:
    """All fitted parameters of effect ``name`` lie within the size that matters of doing nothing.

    (:attr:`~vehicle_models.effects.registry.Effect.negligible`; parameters held
    by ``explain_fixed`` or not identifiable from the log do not count.)
    """
    cls = EFFECTS[name]
    tiny = [abs(values[p] - null) <= size for p, (null, size) in cls.negligible.items()
            if p not in cls.explain_fixed and f"{name}.{p}" not in weak and p in values]
    return bool(tiny) and all(tiny)


def _spread(prob: Problem, members, cand: Candidate) -> dict:
    """Standard deviation and identifiability of a candidate's free parameters.

    Taken at the fitted values and, where the effect has a null value
    (:attr:`~vehicle_models.effects.registry.Effect.negligible`), also at the
    edge of the null (the smallest size that matters), the larger counting: a parameter the data pin only through a
    second-order term (a mounting yaw angle at constant speed acts only through
    cos(yaw) on a_y, a 1 % gain that any gain error of the model can take) is
    not identifiable.
    """
    specs = [(f"{m}.{p}", s) for m in members for p, s in EFFECTS[m].params.items()
             if p not in EFFECTS[m].explain_fixed]
    if not specs:
        return {}
    names = [n for n, _ in specs]
    split = [n.split(".", 1) for n in names]
    vals = [cand.effects[e][p] for e, p in split]
    # at the edge of the null: the null itself may change the model's structure (a lag of 0 has no state)
    nulls = []
    for (e, p), v in zip(split, vals):
        null, size = EFFECTS[e].negligible.get(p, (v, 0.0))
        nulls.append(v if size == 0.0 else null + (size if v >= null else -size))
    lo, hi = [s.lower for _, s in specs], [s.upper for _, s in specs]

    def sim(X):
        return prob.simulate([apply_values(cand.vehicle, cand.effects, dict(zip(names, x))) for x in X])

    at_fit = parameter_spread(sim, names, vals, lo, hi, prob.y, signals_of(members))
    if np.allclose(nulls, vals):
        return at_fit
    at_null = parameter_spread(sim, names, nulls, lo, hi, prob.y, signals_of(members))
    out = {}
    for n in names:
        a, b = at_fit[n], at_null[n]
        sa = a["std"] if a["std"] is not None else np.inf
        sb = b["std"] if b["std"] is not None else np.inf
        out[n] = a if sa >= sb else b
        out[n] = {"std": out[n]["std"], "identifiable": bool(a["identifiable"] and b["identifiable"])}
    return out


def _cv_nrmse(prob: Problem, yhat) -> list:
    from diagbench.validation.fit import nrmse_per_signal

    d = nrmse_per_signal(prob.y, yhat, np.ones(prob.t.size, bool))
    return [d[k] for k in OUT]


def _tied(r: dict, best: dict, base_o: float) -> bool:
    """Whether ``r`` removes as much error as ``best`` as far as the data can tell.

    Within :data:`TIE_SHARE` of its gain, or its block-wise out-of-sample error
    no more than :data:`TIE_SE` standard errors above the best one's (paired
    differences over the blocks: the one-standard-error rule).
    """
    gb, gr = base_o - best["overall_nrmse"], base_o - r["overall_nrmse"]
    if gb - gr <= TIE_SHARE * gb:
        return True
    a, b = np.asarray(r.get("block_error") or []), np.asarray(best.get("block_error") or [])
    if a.size < 3 or a.size != b.size:
        return False
    d = a - b
    return bool(d.sum() <= TIE_SE * np.sqrt(d.size) * np.std(d, ddof=1))


def _pick(ranking: list, base_o: float):
    """The verdict row: the best significant candidate, the one with the fewest parameters winning a tie.

    Candidates are compared by the error they remove from all three signals
    (``base_o - overall_nrmse``): a sensor effect and a vehicle effect are scored
    on different signals, so their shares of excess are not comparable.  Every
    significant candidate :func:`_tied` with the best is eligible; of those the
    one with the fewest parameters wins (the lower error among equals).
    """
    sig = [r for r in ranking if r["significant"]]
    if not sig:
        return None
    best = sig[0]
    eligible = [best] + [r for r in sig[1:] if r["n_params"] < best["n_params"] and _tied(r, best, base_o)]
    return min(eligible, key=lambda r: r["n_params"])


def explain_signals(vehicle, t, steer, speed, y, candidates=None, min_excess: float = 0.01,
                    min_share: float = 0.2, max_harm: float = 0.3, refit=(), fit=(), segments=None,
                    log_index=None, progress=None, initial: str = "estimate",
                    intersample: str = "foh") -> ExplainResult:
    """Rank the candidate effects for one record (arrays; :func:`diagbench.explain` takes measurements).

    Parameters
    ----------
    vehicle : VehicleParams
        Its ``effects`` are the baseline model.
    t, steer, speed : (T,) arrays
        Model time [s] (uniform within pieces), road-wheel angle [rad], speed [m/s].
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (SI).
    candidates : sequence of str, optional
        Effect names; default every catalogue effect the vehicle does not have.
    min_excess, min_share, max_harm : float
        Significance rule (module docstring).
    refit : sequence of str
        Parameters (``effect.param``) of effects added before, re-fitted with each candidate.
    fit : sequence of str
        Vehicle parameters fitted jointly with each candidate and with the baseline.
    segments : sequence of (int, int), optional
        Pieces of the record (a log cut at gaps, or several logs); default one.
    log_index : (T,) int array, optional
        Log of every sample; with several logs the folds are the logs.
    progress : callable, optional
        ``progress(done, total, label)`` after each candidate (a terminal progress line).
    initial : {"estimate", "steady", "zero"}
        How each piece's initial state is chosen; ``estimate`` re-fits it for
        every candidate and every fitted variant, so no effect wins by repairing the start.
    intersample : {"foh", "zoh"}
        How the inputs vary between samples (:func:`vehicle_models.response.simulate_models`).

    Returns
    -------
    ExplainResult

    Raises
    ------
    DataError
        If a signal has no spread (nothing to score the model on).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    segments = tuple(segments) if segments else ((0, t.size),)
    log_index = np.zeros(t.size, int) if log_index is None else np.asarray(log_index)
    prob = Problem(vehicle, t, np.asarray(steer, float), np.asarray(speed, float), y, segments, log_index,
                   tuple(refit) + tuple(fit), initial, intersample)
    base_effs = {k: dict(v) for k, v in vehicle.effects.items()}
    names = [c for c in (candidates or DEFAULT_CANDIDATES) if c not in base_effs]
    total = len(names) + 1
    base = fit_candidate(prob, base_effs, None)
    if progress:
        progress(1, total, "baseline")
    floor = noise_floor(y)
    base_n = dict(zip(OUT, _cv_nrmse(prob, base.cv)))
    for k in OUT:
        if not (np.isfinite(floor[k]) and np.isfinite(base_n[k])):
            raise DataError(f"signal '{k}' has no spread in the record: there is nothing to score the model on; use "
                            "a record with excitation")
    floor_o, base_o = _overall(floor), _overall(base_n)
    exc = excitation(t, steer, speed, y, segments)
    rules = (min_excess, min_share, max_harm)
    ranking = []
    for i, name in enumerate(names):
        cand = fit_candidate(prob, base_effs, name)
        ranking.append(_row(prob, name, cand, base, floor, rules))
        if progress:
            progress(i + 2, total, name)
    ranking.sort(key=lambda r: r["overall_nrmse"])
    if not any(r["significant"] for r in ranking):
        ranking += _pairs(prob, base_effs, base, floor, rules, ranking, progress)
        ranking.sort(key=lambda r: r["overall_nrmse"])
    else:  # two significant candidates that fix different signals are two effects: try them together
        comp = _complementary([r for r in ranking if r["significant"] and r["category"] != "parameter"])
        if comp:
            singles = list(ranking)
            tried = _pairs(prob, base_effs, base, floor, rules, ranking, progress, only=comp)
            ranking = sorted(singles + tried, key=lambda r: r["overall_nrmse"])
            if _pick(ranking, base_o) not in tried:  # a pair that does not win is not kept in the ranking
                ranking = singles
    for r in ranking:
        r["regimes"] = r["evidence"]["regimes"]
    top = ranking[0] if ranking else None
    chosen = _pick(ranking, base_o)
    verdict = chosen["effect"] if chosen else None
    excess = base_o - floor_o
    res = ExplainResult(
        baseline={"signals": {k: {"nrmse": round(v, 6), "fit_percent": round(100 * (1 - v), 3)}
                              for k, v in base_n.items()},
                  "overall_nrmse": round(base_o, 6), "effects": base_effs,
                  "fitted_vehicle": {n: float(getattr(base.vehicle, n)) for n in fit if "." not in n}},
        noise_floor={"signals": {k: round(v, 6) for k, v in floor.items()}, "overall_nrmse": round(floor_o, 6)},
        excess_over_noise=round(excess, 6), fit_fraction=None, ranking=ranking, verdict=verdict,
        verdict_category=category_of(verdict) if verdict else None,
        verdict_params=chosen["params"] if verdict else None,
        verdict_all_params=chosen["all_params"] if verdict else None,
        advice=_advice(chosen or top, verdict, excess, min_excess, ranking, exc),
        folds=prob.n_folds, scoring="logs" if np.unique(log_index).size > 1 else "interleaved blocks",
        excitation=exc)
    if verdict is None and excess > min_excess:
        from diagbench.validation.hint import residual_hint

        full = prob.simulate([(base.vehicle, base_effs)])[0]
        res.hint = residual_hint(t, prob.steer, prob.speed, y, full, segments=segments)
        if res.hint:
            h = res.hint[0]
            res.advice += (f"; outside the catalogue, {h['term']} ({h['meaning']}) explains "
                           f"{h['share_explained']:.0%} of what is left of {h['signal']} (a hint, not a verdict)")
    res.steps = [res]
    return res


def _gain_profile(row: dict) -> np.ndarray:
    """A candidate's positive per-signal gains as shares of their sum (``ay, yaw_rate, roll_rate``)."""
    g = np.array([max(float((row.get("by_signal") or {}).get(k, {}).get("gain") or 0.0), 0.0) for k in OUT])
    return g / g.sum() if g.sum() > 0 else g


def _complementary(significant: list) -> list:
    """Pairs of the best significant candidate with each of the next ones whose gains lie on other signals.

    E.g. an accelerometer height (a_y) beside the tyres' own nonlinearity
    (yaw and roll rate): each is real, and neither explains what the other
    does.  Overlap: the sum over signals of the smaller of the two
    :func:`_gain_profile` shares, below :data:`COMPLEMENT_OVERLAP`; the next
    :data:`PAIR_POOL` - 1 significant candidates are looked at.
    """
    if len(significant) < 2:
        return []
    best = significant[0]
    pb = _gain_profile(best)
    return [(best["effect"], r["effect"]) for r in significant[1:PAIR_POOL]
            if float(np.minimum(pb, _gain_profile(r)).sum()) < COMPLEMENT_OVERLAP]


def _pairs(prob: Problem, base_effs: dict, base: Candidate, floor: dict, rules, singles: list, progress,
           only=None) -> list:
    """Rows of pairs of single candidates fitted jointly.

    By default (when no single one passes) the pool is the :data:`PAIR_POOL`
    singles that remove the most error (physics and sensor effects that lower
    the error at all); ``only`` names the pairs instead (two complementary
    significant ones).  A pair passes only if it passes the significance rule
    on the signals of both *and* each member adds a real share (``min_share /
    2`` of the excess) to what the other removes alone: a real effect with a
    fit to noise beside it is no pair.  It is named only if it also beats the
    best single beyond a tie (:func:`_pick`).
    """
    pool = [r for r in singles if r["category"] != "parameter" and (r["gain"] or 0) > 0][:PAIR_POOL]
    gain_of = {r["effect"]: r for r in singles}
    rows = []
    pairs = list(only) if only is not None else [(a["effect"], b["effect"]) for i, a in enumerate(pool)
                                                 for b in pool[i + 1:]]
    for j, pair in enumerate(pairs):
        cand = fit_candidate(prob, base_effs, pair)
        row = _row(prob, pair, cand, base, floor, rules)
        row["pair"] = True
        if row["significant"]:
            sig = signals_of(pair)
            ex = float(np.mean([row["by_signal"][k]["excess"] for k in sig]))

            def alone(m):  # the member's gain on the pair's signals
                return float(np.mean([gain_of[m]["by_signal"][k]["gain"] for k in sig]))

            need = 0.5 * rules[1] * ex
            row["significant"] = bool(row["gain"] - alone(pair[1]) > need and row["gain"] - alone(pair[0]) > need)
        rows.append(row)
        if progress:
            progress(j + 1, len(pairs), f"pair {row['effect']}")
    return rows


def _advice(top, verdict, excess, min_excess, ranking=(), exc=None) -> str:
    if top is None:
        return "no candidate effects left to try"
    if verdict is None and excess > min_excess:
        weak = next((r for r in ranking if r.get("not_identifiable") and not r["significant"]), None)
        small = next((r for r in ranking if r.get("negligible") and not r["significant"]), None)
        if weak is not None:
            e = exc or {}
            return (f"not enough excitation for {weak['effect']}: it would remove "
                    f"{weak['share_of_excess_removed'] or 0:.0%} of the {excess:.3f} NRMSE above noise, but "
                    f"{', '.join(weak['not_identifiable'])} is not identifiable from this log (standard deviation "
                    f"over a tenth of its search range; the log holds |a_y| up to {e.get('abs_ay_max')} m/s², "
                    f"steer-rate power 90 % below {e.get('steer_rate_f90_hz')} Hz, speed {e.get('speed_range')} "
                    "m/s): record a manoeuvre that excites it")
        if small is not None and small is ranking[0]:
            p = ", ".join(f"{k} = {v:g}" for k, v in small["params"].items())
            return (f"no catalogue effect of a size that matters explains the {excess:.3f} NRMSE above noise: the "
                    f"best, {small['effect']} ({p}), would remove {small['share_of_excess_removed'] or 0:.0%} of it, "
                    "but its fitted size is below the smallest that matters (Effect.negligible: e.g. one sample of "
                    "latency, 0.15 m of lever arm). Check parameters with `diagbench fit` (or `explain --fit`) or "
                    "consider a missing effect outside the catalogue")
    if verdict is None:
        if excess <= min_excess:
            return (f"the model is within {excess:.3f} NRMSE of the noise floor: nothing left to explain "
                    "beyond measurement noise")
        share = top["share_of_excess_removed"] or 0.0
        return (f"no single catalogue effect explains a real part of the {excess:.3f} NRMSE above noise out of "
                f"sample; the best, {top['effect']}, removes {share:.0%} of it (harm {top['harm']}). Check "
                "parameters with `diagbench fit` (or `explain --fit`) or consider a missing effect outside the "
                "catalogue")
    cat = category_of(verdict)
    p = ", ".join(f"{k} = {v:g}" for k, v in top["params"].items()) or "no parameters"
    bound = (f" (NOTE: {', '.join(top['at_bound'])} ended on its search bound: the value is a limit of the search, "
             "not a fitted value; the true one may lie beyond, or another cause is at work)") if top["at_bound"] else ""
    if cat == "parameter":
        fit = ",".join(EFFECTS[verdict].refit_params)
        return (f"{verdict} ({p}) explains the error best: this is a wrong parameter, not missing physics; the next "
                f"step re-fits {fit} (`diagbench fit --params {fit}`){bound}")
    what = " and ".join(_members(verdict)) + " together (fitted jointly: neither passes alone)" \
        if len(_members(verdict)) > 1 else verdict
    on = ", ".join(top.get("scored_on") or OUT)
    msg = (f"add {what} ({p}): it removes {top['share_of_excess_removed']:.0%} of the error above noise on {on} out "
           f"of sample{bound}")
    if top.get("not_identifiable"):
        msg += (f"; {', '.join(top['not_identifiable'])} is not identifiable from this log (not enough excitation): "
                "it is held at its search start, not reported as fitted")
    if verdict == "steering_dead_time" and top["params"].get("dead_time", 0) < 0:
        msg += ("; the dead time is negative: the logged steer lags the vehicle (logger or bus latency), which "
                "is a property of the measurement, not of the car")
    return msg


def explain_steps(vehicle, t, steer, speed, y, steps: int = 1, fit=(), progress=None, initial: str = "estimate",
                  intersample: str = "foh", **kw) -> ExplainResult:
    """Repeat :func:`explain_signals`, adding each verdict to the model; re-fit all additions jointly at the end.

    A physics or sensor verdict is added as an effect with its fitted
    parameters (held while the next candidates are fitted, which keeps each
    step at the speed of one); a parameter verdict re-fits the vehicle
    parameters it points at.  After the last step, all added effect
    parameters (and ``fit``) are re-fitted jointly on the whole record
    (:attr:`ExplainResult.final`), so an effect that absorbed part of a later
    one is corrected there.

    Parameters
    ----------
    vehicle : VehicleParams
        Its ``effects`` are the baseline model.
    t, steer, speed, y : arrays
        As for :func:`explain_signals`.
    steps : int
        Most verdicts to add (it stops early on a null verdict).
    fit : sequence of str
        Vehicle parameters fitted jointly with every candidate.
    progress : callable, optional
        ``progress(done, total, label)``.
    initial : {"estimate", "steady", "zero"}
        How each piece's initial state is chosen (as in :func:`explain_signals`).
    intersample : {"foh", "zoh"}
        How the inputs vary between samples (as in :func:`explain_signals`).
    **kw
        Passed to :func:`explain_signals` (``candidates``, ``segments``, ``log_index``, rules).

    Returns
    -------
    ExplainResult
        The first step's result; ``.steps`` holds every step's, ``.final`` the joint re-fit.
    """
    results, v = [], vehicle
    for step in range(int(steps)):
        def prog(done, total, label, _s=step):
            if progress:
                progress(done, total, f"step {_s + 1}: {label}")

        r = explain_signals(v, t, steer, speed, y, fit=fit, progress=prog, initial=initial, intersample=intersample,
                            **kw)
        results.append(r)
        if r.verdict is None:
            break
        row = r.best
        if r.verdict_category == "parameter":
            names = list(EFFECTS[r.verdict].refit_params)
            fr = fit_parameters(v, v.effects, names, t, steer, speed, y, segments=kw.get("segments"), initial=initial,
                                intersample=intersample)
            r.refitted = dict(zip(names, map(float, fr.values_)))
            v = dataclasses.replace(fr.vehicle_, effects=dict(v.effects))
        else:
            changes = {n: row["fitted_vehicle"][n] for n in row["fitted_vehicle"]}
            v = dataclasses.replace(v, effects={k: dict(p) for k, p in r.verdict_all_params.items()}, **changes)
    first = results[0]
    first.steps = results
    first.final = _final_fit(vehicle, v, t, steer, speed, y, fit, kw.get("segments"), initial, intersample)
    return first


def _final_fit(original, v, t, steer, speed, y, fit, segments, initial="estimate", intersample="foh") -> dict:
    """Joint re-fit of every added effect parameter (and ``fit``) on the whole record."""
    names = [f"{e}.{p}" for e in v.effects if e not in original.effects for p in EFFECTS[e].params]
    names += [n for n in fit if n not in names]
    out = {"vehicle": v, "effects": dict(v.effects), "names": names}
    if not names:
        return out
    fr = fit_parameters(v, v.effects, names, t, steer, speed, y, segments=segments, max_nfev=40, initial=initial,
                        intersample=intersample)
    out.update(vehicle=dataclasses.replace(fr.vehicle_, effects=fr.effects_), effects=fr.effects_,
               values={n: float(x) for n, x in zip(names, fr.values_)}, nrmse=fr.nrmse_after,
               overall_nrmse=float(np.mean(list(fr.nrmse_after.values()))), at_bound=list(fr.at_bound),
               warnings=list(fr.warnings))
    return out
