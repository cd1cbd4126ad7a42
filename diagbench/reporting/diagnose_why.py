"""``diagnose`` says why: the false-alarm episodes in ``summary.json``, report.md and on the terminal.

The episodes, their regime, evidence and pointer are computed by
:func:`diagbench.diagnosis.why.false_alarm_episodes`; this module adds each
pointer's ``window`` and ``commands`` (the ``diagbench explain`` and ``fit``
lines to run, on at least :data:`EXPLAIN_WINDOW` s of log time around the
episode, inside the diagnosed log) and writes the report section "Why the false
alarms" (one row per episode, at most :data:`MAX_ROWS`) and the terminal's line
for the worst episode (the largest residual / limit).
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from diagbench.diagnosis.why import false_alarm_episodes

__all__ = ["why_episodes", "explain_commands", "why_markdown", "worst_episode", "worst_line", "EXPLAIN_WINDOW",
           "MAX_ROWS"]

#: shortest log window of the suggested commands, centred on the episode [s] (explain needs excitation to fit)
EXPLAIN_WINDOW = 10.0
#: episodes tabulated in report.md (the rest are counted)
MAX_ROWS = 20


def explain_commands(pointer: dict, window, vehicle: str, data: str, mapping=None, out: str = "out/why") -> list:
    """The ``diagbench explain`` (and ``fit``) command lines of a pointer.

    Parameters
    ----------
    pointer : dict
        :func:`~diagbench.diagnosis.why.episode_pointer`'s ``candidates`` and ``params``.
    window : (float, float)
        ``--start`` and ``--end`` [s of log time].
    vehicle, data : str
        ``--vehicle`` and ``--data`` as ``diagnose`` was given them.
    mapping : str, optional
        ``--mapping`` of the log.
    out : str
        ``--out`` of ``explain``; ``fit`` writes to ``OUT_fit``.

    Returns
    -------
    list of str
        ``explain`` with ``--candidates`` (none: the whole catalogue), then ``fit --params`` if parameters
        are named.
    """
    common = (f"--vehicle {vehicle} --data {data}" + (f" --mapping {mapping}" if mapping else "")
              + f" --start {window[0]:.1f} --end {window[1]:.1f}")
    cand = f" --candidates {','.join(pointer['candidates'])}" if pointer["candidates"] else ""
    cmds = [f"diagbench explain {common}{cand} --out {out}"]
    if pointer["params"]:
        cmds.append(f"diagbench fit {common} --params {','.join(pointer['params'])} --out {out}_fit")
    return cmds


def _window(t0: float, t1: float, span) -> list:
    """At least :data:`EXPLAIN_WINDOW` s around ``[t0, t1]``, inside ``span``, on 0.1 s."""
    half = max(EXPLAIN_WINDOW, t1 - t0) / 2
    c = min(max((t0 + t1) / 2, span[0] + half), span[1] - half)
    return [round(float(np.floor(max(span[0], c - half) * 10) / 10), 1),
            round(float(np.ceil(min(span[1], c + half) * 10) / 10), 1)]


def why_episodes(res, names: list, files: dict) -> list:
    """The ``false_alarm_episodes`` of ``summary.json``: the episodes with their commands.

    Parameters
    ----------
    res : LogDiagnosis
    names : list of str
        The logs' display names.
    files : dict
        ``vehicle_file``, ``data_files``, ``mapping_files`` as ``diagnose`` was given them.

    Returns
    -------
    list of dict
        :func:`~diagbench.diagnosis.why.false_alarm_episodes`, each ``pointer`` with ``window``
        [s of log time] and ``commands``.
    """
    eps = false_alarm_episodes(res, names)
    data = list(files.get("data_files") or res.logs)
    maps = list(files.get("mapping_files") or [])
    spans = {}
    for s in res.segments:
        lo, hi = spans.get(names[s.log], (np.inf, -np.inf))
        spans[names[s.log]] = (min(lo, float(s.t[0])), max(hi, float(s.t[-1])))
    for n, ep in enumerate(eps, 1):
        k = names.index(ep["log"])
        p = ep["pointer"]
        p["window"] = _window(ep["start"], ep["end"], spans[ep["log"]])
        mp = maps[0] if len(maps) == 1 else (maps[k] if k < len(maps) else None)
        p["commands"] = explain_commands(p, p["window"], str(files.get("vehicle_file") or res.vehicle.name),
                                         str(data[k]), mp, f"out/why_{n}")
    return eps


def worst_episode(eps: list):
    """The episode with the largest residual / limit (the first of equals).

    Parameters
    ----------
    eps : list of dict
        :func:`why_episodes`.

    Returns
    -------
    dict or None
        None without an episode.
    """
    return max(eps, key=lambda e: e["worst"]["ratio"]) if eps else None


def _fired_text(f: dict) -> str:
    return (f"{f['residual']} {f['ratio']:.2f}× ({f['value']:.3g} / {f['limit']:.3g} {f['unit']}; "
            f"{f['sensor']} vs the {f['observer']} observer)")


def _regime_text(g: dict) -> str:
    lin = "" if g["abs_ay_of_linear_limit"] is None else f", {g['abs_ay_of_linear_limit']:.2f} of the linear limit"
    cal = "" if g["abs_ay_of_calibrated"] is None else f", {g['abs_ay_of_calibrated']:.2f} of the calibrated"
    return (f"a_y {g['ay']:.2f} m/s² (peak {g['abs_ay_max']:.2f}{lin}{cal}), {3.6 * g['speed']:.0f} km/h, "
            f"a_x {g['ax']:.2f} m/s², steer rate {g['steer_rate_deg_s']:.1f} deg/s (peak "
            f"{g['abs_steer_rate_max_deg_s']:.1f}), roll {g['roll_deg']:.2f} deg")


def _evidence_text(ep: dict) -> str:
    f = max(ep["fired"], key=lambda x: x["ratio"])
    me = f["model_error"]
    if me is None:
        return "uncalibrated"
    cov = "covered" if me["covered"] else "NOT covered"
    sig = "-" if me["sigmas"] is None else f"{me['sigmas']:.1f}"
    return f"{f['residual']} = {sig} × sigma {me['sigma']:.3g} {f['unit']} ({cov})"


def _pointer_text(p: dict) -> str:
    rules = ", ".join(x["rule"] for x in p["reasons"]) or "no rule"
    what = ", ".join(p["candidates"]) or "the whole catalogue"
    return f"{rules}: {what}" + (f"; fit {', '.join(p['params'])}" if p["params"] else "")


def why_markdown(eps: list) -> list:
    """The report section "Why the false alarms" (lines of markdown; none without an episode).

    Parameters
    ----------
    eps : list of dict
        :func:`why_episodes`.

    Returns
    -------
    list of str
    """
    if not eps:
        return []
    rules = Counter(x["rule"] for e in eps for x in e["pointer"]["reasons"])
    lines = ["## Why the false alarms", "",
             f"{len(eps)} episode(s) (alarms less than 0.3 s apart joined). Each: the residual against its limit "
             "at its worst sample, the regime there (peaks over the episode and the 0.3 s before it), the model "
             "error calibrated for that signal and regime (" + eps[0]["model_error"] + "), and the effects "
             "`explain` would check, by the rules of `diagbench.diagnosis.why`. Rules that hold: "
             + (", ".join(f"{k} in {v}" for k, v in rules.most_common()) or "none") + ".", "",
             "| # | log | from [s] | for [s] | worst residual / limit | regime | model error | explain would check |",
             "|---|---|---|---|---|---|---|---|"]
    for n, e in enumerate(eps[:MAX_ROWS], 1):
        f = max(e["fired"], key=lambda x: x["ratio"])
        others = ", ".join(f"{x['residual']} {x['ratio']:.2f}×" for x in e["fired"] if x is not f)
        lines.append(f"| {n} | {e['log']} | {e['start']:.2f} | {e['duration']:.2f} | {_fired_text(f)}"
                     + (f"; also {others}" if others else "") + f" | {_regime_text(e['regime'])} | "
                     f"{_evidence_text(e)} | {_pointer_text(e['pointer'])} |")
    lines += [f"| ... {len(eps) - MAX_ROWS} more | | | | | | | |"] if len(eps) > MAX_ROWS else []
    w = worst_episode(eps)
    lines += ["", f"The worst, #{eps.index(w) + 1} at {w['start']:.2f} s ({w['worst']['residual']} "
              f"{w['worst']['ratio']:.2f}× its limit):", ""]
    lines += [f"- {x['rule']}: {x['reason']}" for x in w["pointer"]["reasons"]] or \
        ["- no rule holds: try the whole catalogue"]
    lines += ["", "```bash", *w["pointer"]["commands"], "```", "",
              "Every episode's commands are in `summary.json` (`false_alarm_episodes[i].pointer.commands`).", ""]
    return lines


def worst_line(eps: list) -> str | None:
    """The terminal's line for the worst episode (:func:`worst_episode`).

    Parameters
    ----------
    eps : list of dict
        :func:`why_episodes`.

    Returns
    -------
    str or None
        None without an episode.
    """
    w = worst_episode(eps)
    if w is None:
        return None
    f = max(w["fired"], key=lambda x: x["ratio"])
    g = w["regime"]
    return (f"why: worst false alarm {w['start']:.2f} s ({w['log']}): {f['residual']} {f['ratio']:.2f}x its limit "
            f"({f['sensor']} vs the {f['observer']} observer) at a_y {g['ay']:.2f} m/s^2, {3.6 * g['speed']:.0f} "
            f"km/h, steer rate {g['steer_rate_deg_s']:.1f} deg/s; explain would check "
            f"{_pointer_text(w['pointer'])}")
