"""The advice of ``explain``: what to do next after the ranking, in one sentence of ``explain.json``."""
from __future__ import annotations

from vehicle_models.effects import EFFECTS
from vehicle_models.response import OUT

from diagbench.validation.explain_ranking import category_of, entry_effects

__all__ = ["verdict_advice"]


def verdict_advice(top, verdict, excess, min_excess, ranking=(), exc=None) -> str:
    """What to do next, in one sentence: add the verdict, re-fit a parameter, excite more, or look elsewhere.

    Parameters
    ----------
    top : dict or None
        The verdict's row, else the best row (None: no candidate was tried).
    verdict : str or None
        The verdict.
    excess : float
        Baseline overall NRMSE above the noise floor.
    min_excess : float
        Below this excess there is nothing to explain.
    ranking : sequence of dict
        All rows, best first.
    exc : dict, optional
        What the record holds (:func:`~diagbench.validation.excitation.excitation`).

    Returns
    -------
    str
    """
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
    what = " and ".join(entry_effects(verdict)) + " together (fitted jointly: neither passes alone)" \
        if len(entry_effects(verdict)) > 1 else verdict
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
