"""Markdown sections of the ``fit`` and ``explain`` reports (text only; conventions in :mod:`.report_sections`).

Parameters are shown in their SI unit; NRMSE is dimensionless ``[-]``.  Optional keys
(``at_bound`` and ``regimes`` of a ranking row, ``validation``) give no output when
absent.
"""
from __future__ import annotations

from pathlib import Path

from diagbench.core.signals import SENSORS

from diagbench.reporting.validation_sections import cell, md_table, param_unit, per_log

__all__ = ["fit_sections", "explain_sections"]


# ------------------------------------------------------------------ fit
def fit_sections(doc: dict) -> dict:
    """The tables of the fit report.

    Parameters
    ----------
    doc : dict
        The fit document (``parameters``, ``nrmse_before``, ``nrmse_after``, ...).

    Returns
    -------
    dict
        ``parameters`` (initial, fitted and standard error in the parameter's SI
        unit) and ``nrmse`` (before / after per signal), lists of lines.
    """
    prows = []
    for n, p in (doc.get("parameters") or {}).items():
        prows.append((n, param_unit(n), cell(p.get("initial"), ".5g"), cell(p.get("value"), ".5g"),
                      cell(p.get("std_error"), ".3g"), cell(p.get("relative_std_error"), ".2f", 100.0)))
    par = md_table(["parameter", "unit", "initial [unit]", "fitted [unit]", "std. error [unit]",
                    "rel. std. error [%]"], prows)
    before, after = doc.get("nrmse_before") or {}, doc.get("nrmse_after") or {}
    rows = [(k, cell(before.get(k), ".4f"), cell(after.get(k), ".4f")) for k in SENSORS if k in before or k in after]
    rows.append(("overall", cell(doc.get("overall_nrmse_before"), ".4f"), cell(doc.get("overall_nrmse_after"), ".4f")))
    return {"parameters": par, "nrmse": md_table(["signal", "NRMSE before [-]", "NRMSE after [-]"], rows)}


# ------------------------------------------------------------------ explain
def _ranking(rows) -> list[str]:
    out = []
    for r in rows:
        eff = r.get("effect", "?")
        p = ", ".join(f"{k} = {cell(v, '.4g')}{_unit_suffix(param_unit(k if '.' in k else f'{eff}.{k}'))}"
                      for k, v in (r.get("params") or {}).items()) or "-"
        ev = r.get("evidence") or {}
        evs = ev.get("signal", "-")
        if "lag_before" in ev:
            evs += f" (lag {cell(ev['lag_before'], '+.3f')} → {cell(ev.get('lag_after'), '+.3f')} s)"
        if "region" in ev:
            evs += (f", most at |a_y| {cell(ev['region'].get('abs_ay_from'), '.1f')}-"
                    f"{cell(ev['region'].get('abs_ay_to'), '.1f')} m/s²")
        bound = r.get("at_bound") or []
        name = eff + (f" (on bound: {', '.join(bound)})" if bound else "")
        sig = r.get("significant")
        out.append((name, r.get("category", "-"), p, cell(r.get("overall_nrmse")),
                    cell(r.get("error_reduction"), ".1f", 100.0), cell(r.get("share_of_excess_removed"), ".0f", 100.0),
                    r.get("blocks_improved", "-"), "-" if sig is None else ("yes" if sig else "no"), evs))
    return md_table(["effect", "kind", "fitted parameters [SI]", "NRMSE [-]", "error reduction [%]",
                     "share of excess [%]", "blocks improved [count]", "significant", "evidence"], out)


def _unit_suffix(unit: str) -> str:
    return "" if unit == "-" else f" {unit}"


def _regimes(doc: dict) -> list[str]:
    rk = doc.get("ranking") or []
    row = next((r for r in rk if r.get("effect") == doc.get("verdict")), None) if doc.get("verdict") else None
    row = row or (rk[0] if rk else None)
    reg = (row or {}).get("regimes") or ((row or {}).get("evidence") or {}).get("regimes")
    if not reg:
        return []
    role = "the verdict" if row.get("effect") == doc.get("verdict") else "the top candidate"
    return [f"### Evidence per |a_y| regime: {row.get('effect')} ({role})", ""] + md_table(
        ["|a_y| from [m/s²]", "|a_y| to [m/s²]", "NRMSE before [-]", "NRMSE after [-]", "samples [count]"],
        [(cell(g.get("abs_ay_from"), ".2f"), cell(g.get("abs_ay_to"), ".2f"), cell(g.get("nrmse_before")),
          cell(g.get("nrmse_after")), g.get("samples", "-")) for g in reg if isinstance(g, dict)])


def _by_signal(doc: dict) -> list[str]:
    """The excess over noise removed per signal by the verdict (else the top candidate)."""
    rk = doc.get("ranking") or []
    row = next((r for r in rk if r.get("effect") == doc.get("verdict")), None) if doc.get("verdict") else None
    row = row or (rk[0] if rk else None)
    by = (row or {}).get("by_signal")
    if not by:
        return []
    role = "the verdict" if row.get("effect") == doc.get("verdict") else "the top candidate"
    on = set(row.get("scored_on") or SENSORS)
    rows = [(k, "yes" if k in on else "no", cell(d.get("excess")), cell(d.get("gain")),
             cell(d.get("share_of_excess_removed"), ".0f", 100.0), cell(d.get("harm"), ".2f"))
            for k, d in by.items() if isinstance(d, dict)]
    return [f"### Evidence per signal: {row.get('effect')} ({role})", "",
            "An effect is scored on the signals it acts on (a sensor effect on its sensor, the vehicle's physics "
            "on all three); on no signal may it add more than a fixed share of the error it removes.", ""] + md_table(
        ["signal", "scored on", "excess over noise [-]", "NRMSE removed [-]", "share of excess removed [%]",
         "harm [-]"], rows) + [""]


def _hint(doc: dict) -> list[str]:
    """Terms outside the catalogue that explain what is left (a hint, never a verdict)."""
    rows = [(h.get("signal"), h.get("term"), h.get("meaning"), cell(h.get("share_explained"), ".0f", 100.0),
             cell(h.get("coefficient"), ".4g"), h.get("unit", "-")) for h in doc.get("hint") or []]
    if not rows:
        return []
    return ["### Outside the catalogue (a hint, not a verdict)", "",
            "No catalogue effect passes; these physically named terms explain a real share of the remaining "
            "residual out of sample (sparse forward regression). Several terms stand for one another; the first "
            "is a direction to look.", ""] + md_table(
        ["signal", "term", "meaning", "share of the residual [%]", "coefficient [SI]", "unit"], rows) + [""]


def _nrmse_cell(x) -> str:
    if isinstance(x, dict):
        if "overall" in x or "overall_nrmse" in x:
            return cell(x.get("overall", x.get("overall_nrmse")))
        return ", ".join(f"{k} {cell(v)}" for k, v in x.items())
    return cell(x)


def _validation(doc: dict) -> list[str]:
    parts = per_log(doc.get("validation"))
    if not parts:
        return []
    rows = [(Path(t).name or "-", _nrmse_cell(d.get("nrmse_before")), _nrmse_cell(d.get("nrmse_after")))
            for t, d in parts]
    return ["## Validation per log", ""] + md_table(["log", "NRMSE before [-]", "NRMSE after [-]"], rows)


def _history(doc: dict) -> list[str]:
    hist = doc.get("error_history") or []
    rows = [(h.get("model", "?"), *(cell((h.get("signals") or {}).get(k)) for k in SENSORS), cell(h.get("overall_nrmse")))
            for h in hist]
    return ["## The error after each added effect", ""] + md_table(
        ["model", *(f"{k} NRMSE [-]" for k in SENSORS), "overall NRMSE [-]"], rows)


def explain_sections(doc: dict) -> dict:
    """The text sections of the explain report.

    Parameters
    ----------
    doc : dict
        The explain document (``ranking``, ``verdict``, ``error_history``; optional
        ``logs``, ``validation``, rows with ``at_bound`` and ``regimes``).

    Returns
    -------
    dict
        ``ranking`` (table, candidates whose fit ended on a search bound marked),
        ``regimes`` (evidence per signal and per |a_y| regime of the verdict, else of the top
        candidate), ``validation`` (per log) and ``history``, lists of lines.
    """
    return {"ranking": _ranking(doc.get("ranking") or []),
            "regimes": _by_signal(doc) + _regimes(doc) + _hint(doc),
            "validation": _validation(doc), "history": _history(doc)}
