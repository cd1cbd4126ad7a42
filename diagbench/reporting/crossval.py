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
           f"({cv['confidence']:.0%}); it holds when the held-back rate is at most the bound; p: the chance "
           "of that many alarming windows or more at the bound (Poisson).", "",
           "| held-back log | thresholds | bound /h | windows (min) | false alarms | rate /h | holds | p | "
           "detected in time |", "|---|---|---|---|---|---|---|---|---|"]
    for f in cv["folds"]:
        thr = ", ".join(f"{f['values'][s]:g} {units.get(s, '')}".strip() for s in SENSORS)
        out.append(f"| {f['log']} | {thr} | {_num(f['bound_per_hour'])} | {f['windows']} ({f['hours'] * 60:.1f}) | "
                   f"{f['false_alarm_windows']} | {_num(f['rate_per_hour'])} | {'yes' if f['holds'] else 'NO'} | "
                   f"{f['p_value']:.3g} | {f['detected_within']} of {f['faulty_runs']} |")
    out += ["", f"The bound holds on {sum(f['holds'] for f in cv['folds'])} of {len(cv['folds'])} held-back logs.", ""]
    return out
