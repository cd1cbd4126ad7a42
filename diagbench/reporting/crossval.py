"""The report table of a cross-validation over logs (:func:`~diagbench.studies.crossval.cross_validate`)."""
from __future__ import annotations

from diagbench.core.signals import SENSORS

__all__ = ["crossval_markdown"]


def _num(v) -> str:
    return "inf" if v is None or v == float("inf") else f"{v:.3g}"


def crossval_markdown(cv: dict) -> list:
    """The ``## Cross-validation over logs`` section of ``report.md``, as lines.

    Parameters
    ----------
    cv : dict
        ``tune.json``'s ``cross_validation``.

    Returns
    -------
    list of str
    """
    units = cv.get("threshold_units", {})
    out = ["## Cross-validation over logs", "",
           "Leave-one-log-out: thresholds recommended from the other logs' runs, then the held-back log's "
           "fault-free windows counted at them. The bound is the training logs' false-alarm upper bound "
           f"({cv['confidence']:.0%}); p: the chance of that many alarming windows or more at the bound "
           "(Poisson); the bound holds when p is at least 1 - confidence (the held-back log does not "
           "contradict it).", "",
           "| held-back log | thresholds | bound /h | windows (min) | false alarms | rate /h | below bound | p | "
           "holds | detected in time |", "|---|---|---|---|---|---|---|---|---|---|"]
    for f in cv["folds"]:
        thr = ", ".join(f"{f['values'][s]:g} {units.get(s, '')}".strip() for s in SENSORS)
        out.append(f"| {f['log']} | {thr} | {_num(f['bound_per_hour'])} | {f['windows']} ({f['hours'] * 60:.1f}) | "
                   f"{f['false_alarm_windows']} | {_num(f['rate_per_hour'])} | {'yes' if f['below_bound'] else 'no'} | "
                   f"{f['p_value']:.3g} | {'yes' if f['holds'] else 'NO'} | {f['detected_within']} of {f['faulty_runs']} |")
    pl = cv["pooled"]
    out += ["", f"The bound holds on {sum(f['holds'] for f in cv['folds'])} of {len(cv['folds'])} held-back logs. "
            f"Pooled over the held-back logs: {pl['false_alarm_windows']} false alarm(s) in {pl['hours'] * 60:.1f} min, "
            f"{_num(pl['rate_per_hour'])} /h (largest bound {_num(pl['bound_per_hour'])} /h).", ""]
    return out
