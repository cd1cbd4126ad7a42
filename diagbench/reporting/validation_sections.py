"""Markdown sections of the ``compare`` / ``fit`` / ``explain`` reports (text only).

This module holds the parameters' SI units, the vehicle labels, the sections every report shows
and those of ``compare``; :mod:`.report_explain` those of ``fit`` and ``explain``.

Every function reads a result document (the dict written to ``compare.json``,
``fit.json`` or ``explain.json``) and returns Markdown lines; it runs no model and
computes nothing beyond a unit conversion or a sort.  A key the document does not
carry gives no section (or a ``-`` cell), so documents written before a key existed
still render.

Units: the documents hold SI; the tables show display units (m/s² for a_y, deg/s for
rates: :data:`~diagbench.core.signals.DISPLAY_UNITS`; s for times, km/h next to speeds) and every column names its unit in
brackets: ``[-]`` dimensionless, ``[%]``, ``[count]``, or ``[unit]`` = the unit in
the row's ``unit`` column (signals differ).  Text columns (signal, parameter,
effect, ...) carry none.  Parameters are shown in their SI unit.
"""
from __future__ import annotations

import math
from pathlib import Path

from diagbench.core.signals import DISPLAY_UNITS, SENSORS

from diagbench.validation.metrics import severity_order

__all__ = ["SI_UNITS", "MAX_INTERVALS", "cell", "per_log", "md_table", "vehicle_labels", "legend_label",
           "param_unit", "common_sections", "data_section", "compare_sections"]

#: SI unit of each named dimension (:data:`diagbench.core.units.DIMENSIONS`)
SI_UNITS = {
    "dimensionless": "-", "length": "m", "mass": "kg", "time": "s", "frequency": "Hz", "speed": "m/s",
    "acceleration": "m/s²", "jerk": "m/s³", "angle": "rad", "angular_rate": "rad/s",
    "angular_acceleration": "rad/s²", "inertia": "kg m²", "force": "N", "force_per_angle": "N/rad",
    "moment_per_angle": "N m/rad", "moment_damping": "N m s/rad", "angle_per_angle": "rad/rad",
    "compliance": "rad/N", "noise_density_accel": "m/s²/√Hz",
}
_POW = {2: "²", 3: "³"}
#: failure intervals listed per signal in report.md (all of them are in the JSON)
MAX_INTERVALS = 6


def cell(x, fmt=".3f", scale=1.0) -> str:
    """A number as a table cell: ``x * scale`` in ``fmt``; ``-`` for a missing or undefined value.

    Parameters
    ----------
    x : object
        The value; anything but a finite int or float (None, a bool, NaN, a string) gives ``-``.
    fmt : str
        Format specification (:func:`format`).
    scale : float
        Factor to the unit shown (e.g. ``180 / pi`` for deg/s).

    Returns
    -------
    str
    """
    if x is None or isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "-"
    return format(x * scale, fmt)


def md_table(header, rows) -> list[str]:
    """A Markdown table; ``|`` inside a cell is escaped.

    Parameters
    ----------
    header : sequence of str
        Column titles (with their units).
    rows : iterable of sequences
        Cells, converted with ``str``.

    Returns
    -------
    list of str
        The table lines and a blank line.
    """
    def esc(c):
        return str(c).replace("|", "\\|")

    out = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    return out + [""]


def _file_label(d: dict, full: bool = False) -> str:
    f, name = d.get("vehicle_file"), d.get("vehicle")
    if not f:
        return str(name or "?")
    base = str(f) if full else Path(str(f)).name
    return base if not name or name == base else f"{base} ({name})"


def vehicle_labels(doc: dict) -> dict:
    """Labels of the model's (and the baseline's) vehicle by *file*, the vehicle name in parentheses.

    Two files of the same name in different folders are labelled by their paths.

    Parameters
    ----------
    doc : dict
        A result document (``vehicle_file``, ``vehicle``; ``baseline.vehicle_file``).

    Returns
    -------
    dict
        ``model`` -> label, and ``baseline`` -> label when the document has a
        baseline vehicle.
    """
    sides = {"model": doc}
    b = doc.get("baseline")
    if isinstance(b, dict) and ("vehicle_file" in b or "vehicle" in b):
        sides["baseline"] = b
    labels = {k: _file_label(d) for k, d in sides.items()}
    if len(set(labels.values())) < len(labels):
        labels = {k: _file_label(d, full=True) for k, d in sides.items()}
    return labels


def legend_label(doc: dict, key: str) -> str:
    """Figure legend of ``model`` or ``baseline``: role, file label and effects.

    Parameters
    ----------
    doc : dict
        A compare document.
    key : str
        ``"model"`` or ``"baseline"``.

    Returns
    -------
    str
        E.g. ``"baseline: car.yaml (sedan) + steering_lag"``.
    """
    d = doc if key == "model" else doc.get("baseline", {})
    effs = d.get("effects") or []
    return f"{key}: {vehicle_labels(doc).get(key, key)}" + (f" + {', '.join(effs)}" if effs else "")


def param_unit(name: str) -> str:
    """SI unit of a fitted parameter: a vehicle key or ``effect.param``.

    Parameters
    ----------
    name : str
        E.g. ``"izz"`` or ``"steering_dead_time.dead_time"``.

    Returns
    -------
    str
        The unit (``"-"`` dimensionless), ``"SI"`` for an unknown name.
    """
    if "." in name:
        from vehicle_models.effects import EFFECTS

        eff, par = name.split(".", 1)
        spec = EFFECTS[eff].params.get(par) if eff in EFFECTS else None
        dim = spec.dimension if spec is not None else None
    else:
        from vehicle_models.params import VEHICLE_FIELDS

        dim = VEHICLE_FIELDS[name].dimension if name in VEHICLE_FIELDS else None
    return _si_unit(dim)


def _si_unit(dim) -> str:
    """SI unit of a named dimension; one not in :data:`SI_UNITS` is spelled from its base exponents."""
    if dim in SI_UNITS:
        return SI_UNITS[dim]
    from diagbench.core.units import DIMENSIONS

    if dim not in DIMENSIONS:
        return "SI"

    def part(base, e):
        e = abs(e)
        return base + ("" if e == 1 else _POW.get(e, f"^{e:g}"))

    vec = list(zip(("m", "kg", "s", "rad"), DIMENSIONS[dim]))
    num = " ".join(part(b, e) for b, e in vec if e > 0) or "1"
    den = [part(b, e) for b, e in vec if e < 0]
    return num if not den else f"{num}/{den[0]}" if len(den) == 1 else f"{num}/({' '.join(den)})"


# ------------------------------------------------------------------ sections of every report
def _warnings(doc: dict) -> list[str]:
    ws = doc.get("warnings") or []
    return ["## Warnings", "", *(f"- {w}" for w in ws), ""] if ws else []


def per_log(x) -> list[tuple[str, dict]]:
    """``(title, part)`` pairs of a per-log value: one dict, a list of dicts or file -> dict.

    Parameters
    ----------
    x : dict or list of dict
        A document's per-log value (``data``, ``validation``, ...): one log's dict (its title ``""``),
        a list of dicts (titled by their ``data_file``) or log name -> dict.

    Returns
    -------
    list of (str, dict)
        Empty for anything else.
    """
    if isinstance(x, list):
        return [(str(d.get("data_file", "")), d) for d in x if isinstance(d, dict)]
    if not isinstance(x, dict):
        return []
    if any(k in x for k in ("findings", "segments", "dropped", "data_file", "nrmse_before")):
        return [("", x)]
    return [(str(d.get("data_file", k)), d) for k, d in x.items() if isinstance(d, dict)]


def data_section(doc: dict) -> list[str]:
    """"What was done to the data": the loader's findings, the segments used and those dropped.

    Parameters
    ----------
    doc : dict
        A result document; ``data`` holds ``findings`` (list of str), ``segments``
        (``t0, t1, duration`` [s] of log time) and ``dropped`` (``t0, t1, reason``),
        for one log or a list of logs.

    Returns
    -------
    list of str
        The section, or no line without ``data``.
    """
    parts = per_log(doc.get("data"))
    if not parts:
        return []
    out = ["## What was done to the data", ""]
    for title, d in parts:
        if title and len(parts) > 1:
            out += [f"### {Path(title).name}", ""]
        out += [f"- {x}" for x in d.get("findings") or []] or ["- nothing: the log was used as it is"]
        out.append("")
        segs = [s for s in d.get("segments") or [] if isinstance(s, dict)]
        if segs:
            dur = [s.get("duration", _diff(s)) for s in segs]
            out.append(f"Segments used ({len(segs)}, {cell(sum(x for x in dur if x is not None), '.1f')} s in all):")
            out += [""] + md_table(["segment", "t0 [s]", "t1 [s]", "duration [s]"],
                                   [(i + 1, cell(s.get("t0"), ".2f"), cell(s.get("t1"), ".2f"), cell(x, ".2f"))
                                    for i, (s, x) in enumerate(zip(segs, dur))])
        drop = [s for s in d.get("dropped") or [] if isinstance(s, dict)]
        if drop:
            out += [f"Dropped ({len(drop)}):", ""]
            out += md_table(["t0 [s]", "t1 [s]", "duration [s]", "reason"],
                            [(cell(s.get("t0"), ".2f"), cell(s.get("t1"), ".2f"), cell(s.get("duration", _diff(s)), ".2f"),
                              s.get("reason", "-")) for s in drop])
    return out


def _diff(s: dict):
    t0, t1 = s.get("t0"), s.get("t1")
    return t1 - t0 if isinstance(t0, (int, float)) and isinstance(t1, (int, float)) else None


def _vehicle_lines(info: dict) -> list[str]:
    k, kg = info.get("understeer_gradient"), info.get("understeer_gradient_deg_per_g")
    over = info.get("oversteer")
    if over is None and isinstance(k, (int, float)):
        over = k < 0
    kind = "" if over is None else (" (oversteers)" if over else " (understeers)")
    out = [f"- understeer gradient K = {cell(k, '.4g')} rad/(m/s²) = {cell(kg, '.3g')} deg/g{kind}"]
    for key, text, note in (("characteristic_speed", "characteristic speed", "the largest yaw-rate gain"),
                            ("critical_speed", "critical speed", "above it the linear model is unstable")):
        v = info.get(key)
        if v is not None:
            out.append(f"- {text} {cell(v, '.1f')} m/s = {cell(v, '.0f', 3.6)} km/h ({note})")
    if over:
        out.append("- an oversteering datasheet vehicle is unusual: check the cornering stiffnesses and lf/lr")
    return out


def _vehicle(doc: dict) -> list[str]:
    labels = vehicle_labels(doc)
    sides = [(k, d.get("vehicle_info")) for k, d in (("model", doc), ("baseline", doc.get("baseline") or {}))]
    sides = [(k, i) for k, i in sides if isinstance(i, dict) and k in labels]
    if not sides:
        return []
    out = ["## Vehicle", ""]
    for k, info in sides:
        out += [f"{k}: {labels[k]}", "", *_vehicle_lines(info), ""]
    return out


def common_sections(doc: dict) -> dict:
    """The sections every report shows when its document has them.

    Parameters
    ----------
    doc : dict
        A compare, fit or explain document.

    Returns
    -------
    dict
        ``warnings`` (from ``doc["warnings"]``), ``vehicle`` (from ``vehicle_info``
        of the model and the baseline) and ``data`` (:func:`data_section`), each a
        list of lines, empty when the key is absent.
    """
    return {"warnings": _warnings(doc), "vehicle": _vehicle(doc), "data": data_section(doc) + excitation_section(doc)}


def excitation_section(doc: dict) -> list[str]:
    """What the log holds: the excitation every verdict rests on (lines; empty without ``excitation``).

    Parameters
    ----------
    doc : dict
        A compare, fit or explain document.

    Returns
    -------
    list of str
    """
    e = doc.get("excitation")
    if not isinstance(e, dict) or not e:
        return []
    ay, sp, ax = e.get("ay_range") or [None, None], e.get("speed_range") or [None, None], e.get("ax_range") or [None, None]
    return ["### What the log holds (excitation)", "",
            f"{cell(e.get('duration_s'), '.1f')} s; a_y {cell(ay[0], '.2f')} to {cell(ay[1], '.2f')} m/s² (1st-99th "
            f"percentile, |a_y| up to {cell(e.get('abs_ay_max'), '.2f')}); speed {cell(sp[0], '.1f')}-{cell(sp[1], '.1f')} "
            f"m/s; a_x {cell(ax[0], '.2f')} to {cell(ax[1], '.2f')} m/s²; steer-rate power half below "
            f"{cell(e.get('steer_rate_f50_hz'), '.2f')} Hz, 90 % below {cell(e.get('steer_rate_f90_hz'), '.2f')} Hz. "
            "A parameter the log does not excite is reported as not identifiable, not as fitted.", ""]


# ------------------------------------------------------------------ compare
def _fit_table(doc: dict) -> list[str]:
    rows = []
    for k in SENSORS:
        s = doc["signals"].get(k)
        if s is None:
            continue
        u, sc = DISPLAY_UNITS[k].unit, DISPLAY_UNITS[k].scale
        lag = cell(s.get("lag"), "+.3f") + (" (search limit)" if s.get("lag_at_limit") else "")
        rows.append((k, u, cell(s.get("fit_percent"), ".1f"), cell(s.get("nrmse")), cell(s.get("rmse"), ".3g", sc),
                     cell(s.get("max_abs_error"), ".3g", sc), cell(s.get("bias"), ".3g", sc), lag))
    out = ["## Fit per signal", ""]
    out += md_table(["signal", "unit", "fit [%]", "NRMSE [-]", "RMSE [unit]", "max abs error [unit]", "bias [unit]",
                     "lag [s]"], rows)
    return out + [f"Overall NRMSE (mean of the three): **{cell(doc.get('overall_nrmse'))}**; "
                  "lag > 0: the model is late.", "", *_startup(doc)]


def _startup(doc: dict) -> list[str]:
    """The start-up error apart: the first seconds of every piece against the rest."""
    s = doc.get("startup")
    if not isinstance(s, dict) or not s.get("signals"):
        return []
    how = {"estimate": f"fitted to the first {s['window_s']:g} s of each piece (least squares through the model)",
           "steady": "matched to the first samples, nearest to steady state",
           "zero": "rest"}.get(s.get("initial"), str(s.get("initial")))
    rows = [(k, cell(r.get("nrmse_start")), cell(r.get("nrmse_rest"))) for k, r in s["signals"].items()]
    return ["## Start-up", "", f"Initial state: {how} (`--initial {s.get('initial')}`). The error of the first "
            f"{s['window_s']:g} s of each piece apart from the rest (both over the signal's spread of the whole "
            "record): a start-up error far above the rest means the model starts in the wrong state. Inputs "
            + ("held between samples (`--intersample zoh`)." if s.get("intersample") == "zoh" else
               "linear between samples (`--intersample foh`)."), "",
            *md_table(["signal", f"NRMSE first {s['window_s']:g} s", "NRMSE rest"], rows), ""]


def _side_by_side(doc: dict) -> list[str]:
    b = doc.get("baseline")
    if not isinstance(b, dict) or "signals" not in b:
        return []
    lab = vehicle_labels(doc)
    lm, lb = f"model {lab['model']}", f"baseline {lab.get('baseline', '')}".rstrip()
    rows = []
    for k in SENSORS:
        if k not in doc["signals"] or k not in b["signals"]:
            continue
        u, sc = DISPLAY_UNITS[k].unit, DISPLAY_UNITS[k].scale
        sm, sb = doc["signals"][k], b["signals"][k]
        rows.append((k, u, cell(sm.get("nrmse")), cell(sb.get("nrmse")), cell(sm.get("rmse"), ".3g", sc),
                     cell(sb.get("rmse"), ".3g", sc)))
    rows.append(("overall", "-", cell(doc.get("overall_nrmse")), cell(b.get("overall_nrmse")), "-", "-"))
    out = ["## Side by side", "", f"- model: `{doc.get('vehicle_file', '?')}` ({doc.get('vehicle', '?')}), effects: "
           f"{', '.join(doc.get('effects') or []) or 'none'}",
           f"- baseline: `{b.get('vehicle_file', '?')}` ({b.get('vehicle', '?')}), effects: "
           f"{', '.join(b.get('effects') or []) or 'none'}", ""]
    return out + md_table(["signal", "unit", f"{lm}: NRMSE [-]", f"{lb}: NRMSE [-]", f"{lm}: RMSE [unit]",
                           f"{lb}: RMSE [unit]"], rows)


def _worst_first(w: dict) -> list[dict]:
    """The intervals of one signal, most severe first (``worst_intervals`` if the document has it)."""
    ivs = w.get("intervals") or []
    order = w.get("worst_intervals")
    if not (isinstance(order, list) and sorted(order) == list(range(len(ivs)))):
        order = severity_order(ivs)
    return [{**ivs[i], "rank": ivs[i].get("rank", r)} for r, i in enumerate(order, start=1)]


def _signal_bullets(doc: dict, k: str, worst: list[dict]) -> list[str]:
    w = doc["where_it_fails"][k]
    u, s = DISPLAY_UNITS[k].unit, DISPLAY_UNITS[k].scale
    head = f"- **{k}** (tolerance {cell(w.get('tolerance'), '.3g', s)} {u}): {len(worst)} interval(s) above tolerance"
    if worst:
        head += (f", the worst peaks at {cell(worst[0].get('peak_abs_error'), '.3g', s)} {u} "
                 f"({cell(worst[0].get('peak_time'), '.2f')} s)")
    out = [head]
    op = w.get("by_operating_point") or {}
    for var, text, xs, xu in (("abs_ay", "|a_y|", 1.0, "m/s²"), ("speed", "speed", 3.6, "km/h")):
        bins = [b for b in op.get(var, []) if b.get("count")]
        b = max(bins, key=lambda b_: b_.get("rmse") or 0, default=None)
        if b:
            out.append(f"  - worst {text} bin {cell(b['lo'], '.3g', xs)}-{cell(b['hi'], '.3g', xs)} {xu}: RMSE "
                       f"{cell(b.get('rmse'), '.3g', s)} {u} ({b['count']} samples)")
    bands = (w.get("by_band") or {}).get("bands") or []
    if bands:
        out.append("  - RMSE by frequency band: " + ", ".join(
            f"{b['lo']:g}-{b['hi']:g} Hz {cell(b.get('rmse'), '.3g', s)} {u}" for b in bands))
    ra = (doc.get("residual_analysis") or {}).get(k)
    if ra:
        out.append(f"  - residual whiteness {'ok' if ra.get('whiteness_ok') else 'FAILS'}, independence from inputs "
                   f"{'ok' if ra.get('independence_ok') else 'FAILS (unmodelled dynamics from an input)'}")
    return out


def _where_it_fails(doc: dict) -> list[str]:
    wf = doc.get("where_it_fails") or {}
    keys = [k for k in SENSORS if k in wf]
    worst = {k: _worst_first(wf[k]) for k in keys}
    out = ["## Where it fails", ""]
    for k in keys:
        out += _signal_bullets(doc, k, worst[k])
    rows = []
    for k in keys:
        u, s = DISPLAY_UNITS[k].unit, DISPLAY_UNITS[k].scale
        rows += [(k, u, iv["rank"], cell(iv.get("peak_abs_error"), ".3g", s), cell(iv.get("duration"), ".2f"),
                  cell(iv.get("start"), ".2f"), cell(iv.get("end"), ".2f"), cell(iv.get("peak_time"), ".2f"))
                 for iv in worst[k][:MAX_INTERVALS]]
    if rows:
        out += ["", f"### Failure intervals, worst first (at most {MAX_INTERVALS} per signal)", ""]
        out += md_table(["signal", "unit", "rank", "peak abs error [unit]", "duration [s]", "start [s]", "end [s]",
                         "peak time [s]"], rows)
        more = [f"{k} {len(worst[k]) - MAX_INTERVALS} more" for k in keys if len(worst[k]) > MAX_INTERVALS]
        if more:
            out.append(f"Not shown: {', '.join(more)}. All intervals, in time order with their rank, are in "
                       "compare.json (`where_it_fails.<signal>.intervals`).")
    return out + [""]


def compare_sections(doc: dict) -> dict:
    """The text sections of the compare report.

    Parameters
    ----------
    doc : dict
        The compare document (:func:`~diagbench.validation.metrics.compare_summary`
        plus ``vehicle_file``, ``data_file``, ``vehicle``, ``effects``, ``baseline``).

    Returns
    -------
    dict
        ``fit`` (per-signal table), ``side_by_side`` (empty without a baseline) and
        ``where_it_fails`` (bullets and the intervals worst first), lists of lines.
    """
    return {"fit": _fit_table(doc), "side_by_side": _side_by_side(doc), "where_it_fails": _where_it_fails(doc)}
