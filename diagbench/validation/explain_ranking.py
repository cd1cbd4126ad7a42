"""The ranking of ``explain``: one row per candidate effect (or pair), and the choice of the verdict among them.

A row holds a candidate's fitted parameters and its out-of-sample score against the
baseline (:func:`~diagbench.validation.scoring.judge`); :func:`pick` names the verdict
(the fewest parameters win a tie); :func:`pair_rows` fits pairs when no single
candidate passes, or when two significant ones fix different signals.
"""
from __future__ import annotations

import numpy as np

from vehicle_models.effects import EFFECTS
from vehicle_models.response import OUT

from diagbench.validation.excitation import parameter_spread
from diagbench.validation.scoring import (
    Candidate, Problem, apply_values, block_errors, evidence, fit_candidate, judge, signals_of,
)

__all__ = ["TIE_SHARE", "TIE_SE", "PAIR_POOL", "PAIR_SEP", "COMPLEMENT_OVERLAP", "overall", "entry_effects",
           "category_of", "candidate_row", "cv_nrmse", "pick", "complementary", "pair_rows"]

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


def overall(d: dict) -> float:
    """The mean of ``ay, yaw_rate, roll_rate`` in ``d`` (an overall NRMSE).

    Parameters
    ----------
    d : dict
        Signal name -> value.

    Returns
    -------
    float
    """
    return float(np.mean([d[k] for k in OUT]))


def entry_effects(name) -> tuple:
    """The effects of a ranking entry: ``"a"`` -> ``("a",)``, a pair ``"a+b"`` -> ``("a", "b")``.

    Parameters
    ----------
    name : str or sequence of str
        An effect, a pair name joined by :data:`PAIR_SEP`, or the effects themselves.

    Returns
    -------
    tuple of str
    """
    return tuple(name) if isinstance(name, (tuple, list)) else tuple(str(name).split(PAIR_SEP))


def category_of(name) -> str:
    """The category of a verdict: an effect's own; a pair's ``physics`` if one member is, else ``sensor``.

    Parameters
    ----------
    name : str or sequence of str
        A ranking entry (:func:`entry_effects`).

    Returns
    -------
    str
        ``physics``, ``sensor`` or ``parameter``.
    """
    cats = [EFFECTS[n].category for n in entry_effects(name)]
    return cats[0] if len(cats) == 1 else ("physics" if "physics" in cats else "sensor")


def candidate_row(prob: Problem, name, cand: Candidate, base: Candidate, floor: dict, rules) -> dict:
    """The ranking row of a fitted candidate (an effect or a pair), judged against the baseline.

    Parameters
    ----------
    prob : Problem
        The record and its cross-validation folds.
    name : str or tuple of str
        The candidate's effect(s).
    cand, base : Candidate
        The fitted candidate and the fitted baseline.
    floor : dict
        Noise floor per signal.
    rules : tuple of float
        ``(min_excess, min_share, max_harm)``, the significance rule.

    Returns
    -------
    dict
        The row of ``explain.json``'s ``ranking``; parameters the log does not pin are held at their
        search start in ``cand.effects``.
    """
    members = entry_effects(name)
    label = PAIR_SEP.join(members)
    sc = judge(prob, base.cv, cand.cv, floor, *rules, signals=signals_of(members))
    base_o = overall({k: v for k, v in zip(OUT, cv_nrmse(prob, base.cv))})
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


def cv_nrmse(prob: Problem, yhat) -> list:
    """NRMSE of out-of-sample outputs per signal, in the order of ``OUT``.

    Parameters
    ----------
    prob : Problem
    yhat : (T, 3) array
        Cross-validated model outputs.

    Returns
    -------
    list of float
    """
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


def pick(ranking: list, base_o: float):
    """The verdict row: the best significant candidate, the one with the fewest parameters winning a tie.

    Candidates are compared by the error they remove from all three signals
    (``base_o - overall_nrmse``): a sensor effect and a vehicle effect are scored
    on different signals, so their shares of excess are not comparable.  Every
    significant candidate :func:`_tied` with the best is eligible; of those the
    one with the fewest parameters wins (the lower error among equals).

    Parameters
    ----------
    ranking : list of dict
        Rows (:func:`candidate_row`), best first.
    base_o : float
        The baseline's overall NRMSE.

    Returns
    -------
    dict or None
        None when no candidate is significant.
    """
    sig = [r for r in ranking if r["significant"]]
    if not sig:
        return None
    best = sig[0]
    eligible = [best] + [r for r in sig[1:] if r["n_params"] < best["n_params"] and _tied(r, best, base_o)]
    return min(eligible, key=lambda r: r["n_params"])


def _gain_profile(row: dict) -> np.ndarray:
    """A candidate's positive per-signal gains as shares of their sum (``ay, yaw_rate, roll_rate``)."""
    g = np.array([max(float((row.get("by_signal") or {}).get(k, {}).get("gain") or 0.0), 0.0) for k in OUT])
    return g / g.sum() if g.sum() > 0 else g


def complementary(significant: list) -> list:
    """Pairs of the best significant candidate with each of the next ones whose gains lie on other signals.

    E.g. an accelerometer height (a_y) beside the tyres' own nonlinearity
    (yaw and roll rate): each is real, and neither explains what the other
    does.  Overlap: the sum over signals of the smaller of the two
    :func:`_gain_profile` shares, below :data:`COMPLEMENT_OVERLAP`; the next
    :data:`PAIR_POOL` - 1 significant candidates are looked at.

    Parameters
    ----------
    significant : list of dict
        The significant rows, best first.

    Returns
    -------
    list of (str, str)
    """
    if len(significant) < 2:
        return []
    best = significant[0]
    pb = _gain_profile(best)
    return [(best["effect"], r["effect"]) for r in significant[1:PAIR_POOL]
            if float(np.minimum(pb, _gain_profile(r)).sum()) < COMPLEMENT_OVERLAP]


def pair_rows(prob: Problem, base_effs: dict, base: Candidate, floor: dict, rules, singles: list, progress,
           only=None) -> list:
    """Rows of pairs of single candidates fitted jointly.

    By default (when no single one passes) the pool is the :data:`PAIR_POOL`
    singles that remove the most error (physics and sensor effects that lower
    the error at all); ``only`` names the pairs instead (two complementary
    significant ones).  A pair passes only if it passes the significance rule
    on the signals of both *and* each member adds a real share (``min_share /
    2`` of the excess) to what the other removes alone: a real effect with a
    fit to noise beside it is no pair.  It is named only if it also beats the
    best single beyond a tie (:func:`pick`).

    Parameters
    ----------
    prob : Problem
    base_effs : dict
        The baseline's effects.
    base : Candidate
        The fitted baseline.
    floor : dict
        Noise floor per signal.
    rules : tuple of float
        ``(min_excess, min_share, max_harm)``.
    singles : list of dict
        The rows of the single candidates, best first.
    progress : callable or None
        ``progress(done, total, label)`` after each pair.
    only : list of (str, str), optional
        The pairs to fit (default: every pair of the pool).

    Returns
    -------
    list of dict
        One row per pair (``pair``: True).
    """
    pool = [r for r in singles if r["category"] != "parameter" and (r["gain"] or 0) > 0][:PAIR_POOL]
    gain_of = {r["effect"]: r for r in singles}
    rows = []
    pairs = list(only) if only is not None else [(a["effect"], b["effect"]) for i, a in enumerate(pool)
                                                 for b in pool[i + 1:]]
    for j, pair in enumerate(pairs):
        cand = fit_candidate(prob, base_effs, pair)
        row = candidate_row(prob, pair, cand, base, floor, rules)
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
