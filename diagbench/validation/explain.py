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
:data:`~diagbench.validation.explain_ranking.TIE_SHARE`) the one with fewer
parameters wins: a common latency of all three sensors and a steering dead
time are the same thing in a log.  The rows and that choice:
:mod:`~diagbench.validation.explain_ranking`; the advice:
:mod:`~diagbench.validation.explain_advice`.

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
from diagbench.validation.excitation import excitation
from diagbench.validation.explain_advice import verdict_advice
from diagbench.validation.explain_ranking import (
    candidate_row, category_of, complementary, cv_nrmse, overall, pair_rows, pick,
)
from diagbench.validation.scoring import Problem, fit_candidate

__all__ = ["noise_floor", "explain_signals", "explain_steps", "ExplainResult", "DEFAULT_CANDIDATES"]

DEFAULT_CANDIDATES = tuple(EFFECTS)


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
    base_n = dict(zip(OUT, cv_nrmse(prob, base.cv)))
    for k in OUT:
        if not (np.isfinite(floor[k]) and np.isfinite(base_n[k])):
            raise DataError(f"signal '{k}' has no spread in the record: there is nothing to score the model on; use "
                            "a record with excitation")
    floor_o, base_o = overall(floor), overall(base_n)
    exc = excitation(t, steer, speed, y, segments)
    rules = (min_excess, min_share, max_harm)
    ranking = []
    for i, name in enumerate(names):
        cand = fit_candidate(prob, base_effs, name)
        ranking.append(candidate_row(prob, name, cand, base, floor, rules))
        if progress:
            progress(i + 2, total, name)
    ranking.sort(key=lambda r: r["overall_nrmse"])
    if not any(r["significant"] for r in ranking):
        ranking += pair_rows(prob, base_effs, base, floor, rules, ranking, progress)
        ranking.sort(key=lambda r: r["overall_nrmse"])
    else:  # two significant candidates that fix different signals are two effects: try them together
        comp = complementary([r for r in ranking if r["significant"] and r["category"] != "parameter"])
        if comp:
            singles = list(ranking)
            tried = pair_rows(prob, base_effs, base, floor, rules, ranking, progress, only=comp)
            ranking = sorted(singles + tried, key=lambda r: r["overall_nrmse"])
            if pick(ranking, base_o) not in tried:  # a pair that does not win is not kept in the ranking
                ranking = singles
    for r in ranking:
        r["regimes"] = r["evidence"]["regimes"]
    top = ranking[0] if ranking else None
    chosen = pick(ranking, base_o)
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
        advice=verdict_advice(chosen or top, verdict, excess, min_excess, ranking, exc),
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
