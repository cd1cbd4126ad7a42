"""Outputs of ``diagbench diagnose``: summary.json, report.md, figures and signals.csv of measured logs.

The ``summary.json`` fields are those of ``run`` (:func:`diagbench.reporting.run.summary_dict`)
with the log in place of the scenario, plus what a log adds: ``segments``, ``time_span``,
``logs`` (the same metrics per log), ``false_alarms`` (where and at which operating
point), ``false_alarm_episodes`` (why: :mod:`diagbench.reporting.diagnose_why`), ``data`` (what the loader did) and ``warnings``.  A log has no true plant
signals, so ``validity`` (tyre forces) is not written.  Several logs (``--data`` given
several times) are summed up as the worst case: ``false_alarm`` if any log false-alarmed,
``detection_delay`` the longest (null if any log missed the fault), ``isolated_sensor``
only if every log isolated the same sensor.  Times are seconds of log time.  Figures reuse
the run report's drawing functions (:mod:`diagbench.reporting.run_plots`) on a view of each
log, pieces side by side with the gaps left blank.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from diagbench.core.signals import G, SENSORS
from diagbench.diagnosis.metrics import run_metrics
from diagbench.diagnosis.residuals import DECISIONS
from diagbench.reporting import run_plots
from diagbench.reporting.diagnose_why import why_episodes, why_markdown, worst_line
from diagbench.reporting.figures import new_figure, save_figure
from diagbench.reporting.loader_doc import loader_doc
from diagbench.reporting.outputs import atomic_output_dir
from diagbench.reporting.run import threshold_text
from diagbench.reporting.signals_csv import csv_text, named_decisions

__all__ = ["log_metrics", "data_doc", "diagnose_summary", "terminal_lines", "log_view", "write_diagnose_outputs"]

FIGURES = (("Sensors and observer estimates", "fig_sensors_observers", "sensors_plot", (3, 1), (9, 7.5)),
           ("Residual signatures", "fig_signatures", "signatures_plot", (4, 1), (9, 7)),
           ("Residuals relative to thresholds", "fig_residual_margins", "residual_margin_plot", None, (9, 3.5)))


def _names(res) -> list:
    """The logs' file names (their paths where two share a name)."""
    names = [Path(p).name for p in res.logs]
    return names if len(set(names)) == len(names) else [str(p) for p in res.logs]


def _r(x, nd: int = 6):
    return None if x is None else round(float(x), nd)


def _peaks(segs) -> dict:
    """Peak residual / threshold over the fault-free, settled samples of ``segs`` (None without any)."""
    out = {}
    for s in segs:
        for k, v in s.output.residuals.margin().items():
            free = v[0][~s.fault_active & s.enabled]
            if free.size:
                out[k] = max(out.get(k) or 0.0, float(np.nanmax(free)))
            else:
                out.setdefault(k, None)
    return {k: None if v is None else round(v, 4) for k, v in out.items()}


def log_metrics(segs, faults, name: str) -> dict:
    """The ``run`` metrics of one log from its pieces (each diagnosed from a restart).

    Parameters
    ----------
    segs : list of SegmentDiagnosis
        The log's pieces in time order.
    faults : list of Fault
    name : str
        The log's name, written into each alarm (``log``).

    Returns
    -------
    dict
        :func:`~diagbench.diagnosis.metrics.run_metrics` fields over the whole log (``max_lateral_accel``
        is the peak |a_y| as logged), ``residual_peaks_fault_free``, ``time_span`` (first and last
        diagnosed sample, s of log time).
    """
    ms = []
    for s in segs:
        r = s.output.residuals
        ms.append(run_metrics(s.t, r.decision[0], {x: r.sums[x][0] for x in SENSORS}, faults, s.fault_active,
                              float(np.max(np.abs(s.logged[:, 0])))))
        for a in ms[-1]["alarms"]:
            a["log"] = name

    def first(key):
        return next((m[key] for m in ms if m[key] is not None), None)

    iso = first("isolated_sensor")
    return {"log": name, "alarms": [a for m in ms for a in m["alarms"]], "first_alarm_time": first("first_alarm_time"),
            "detection_delay": first("detection_delay"), "isolated_sensor": iso,
            "isolation_correct": None if not faults else (iso is not None and iso in {f.sensor for f in faults}),
            "false_alarm": any(m["false_alarm"] for m in ms),
            "max_lateral_accel": max(m["max_lateral_accel"] for m in ms),
            "residual_peaks_fault_free": _peaks(segs),
            "time_span": {"start": _r(segs[0].t[0]), "end": _r(segs[-1].t[-1])}}


def _false_alarms(res, names) -> list:
    """Every alarm raised while no fault was active: time, decision, residuals set, operating point."""
    out = []
    for s in res.segments:
        r = s.output.residuals
        d = r.decision[0]
        prev = np.concatenate([[0], d[:-1]])
        for k in np.flatnonzero((d != prev) & (d != 0) & ~s.fault_active):
            out.append({"log": names[s.log], "time": _r(s.t[k]), "sensor": DECISIONS[d[k]],
                        "residuals": [n for n, b in r.bits.items() if b[0, k]], "ay": _r(s.logged[k, 0], 4),
                        "speed": _r(s.speed[k], 3), "steer_deg": _r(np.rad2deg(s.steer[k]), 3)})
    return out


def _worst(logs: list, faults) -> dict:
    """The worst case over several logs (module docstring)."""
    if len(logs) == 1:
        return {k: v for k, v in logs[0].items() if k not in ("log", "time_span")}
    first = next((lg for lg in logs if lg["first_alarm_time"] is not None), None)
    delays = [lg["detection_delay"] for lg in logs]
    isos = {lg["isolated_sensor"] for lg in logs}
    peaks = {}
    for lg in logs:
        for k, v in lg["residual_peaks_fault_free"].items():
            peaks[k] = v if peaks.get(k) is None else (peaks[k] if v is None else max(peaks[k], v))
    return {"alarms": [a for lg in logs for a in lg["alarms"]],
            "first_alarm_time": first["first_alarm_time"] if first else None,
            "first_alarm_log": first["log"] if first else None,
            "detection_delay": None if not faults or None in delays else max(delays),
            "isolated_sensor": isos.pop() if len(isos) == 1 else None,
            "isolation_correct": None if not faults else all(lg["isolation_correct"] for lg in logs),
            "false_alarm": any(lg["false_alarm"] for lg in logs),
            "max_lateral_accel": max(lg["max_lateral_accel"] for lg in logs), "residual_peaks_fault_free": peaks}


def data_doc(measurements, inputs) -> dict:
    """What the loader and the model inputs did to each log (``compare``'s ``data``, several logs merged).

    Parameters
    ----------
    measurements : list of Measurement
    inputs : list of ModelInputs
        One per measurement.

    Returns
    -------
    dict
        ``findings`` (prefixed by the log's name when there are several), ``dropped``,
        ``quality``, ``held``, ``invalid``.
    """
    data = {"findings": [], "dropped": [], "quality": [], "held": {}, "invalid": {}}
    for m, inp in zip(measurements, inputs):
        doc = loader_doc([m], inp)
        pre = f"{Path(m.source).name}: " if len(measurements) > 1 else ""
        data["findings"] += [pre + f for f in doc["findings"]]
        for key in ("dropped", "quality"):
            data[key] += doc[key]
        for key in ("held", "invalid"):
            data[key].update(doc[key])
    return data


def _verdict(s: dict) -> str:
    first = s["first_alarm_time"]
    alarms = "no alarm" if first is None else f"{len(s['alarms'])} alarm(s), first at {first:.2f} s"
    delay = "-" if s["detection_delay"] is None else f"{s['detection_delay']:.3f} s"
    return (f"{alarms}, detection delay {delay}, isolated {s['isolated_sensor'] or '-'}, "
            f"false alarm {s['false_alarm']}, peak |a_y| {s['max_lateral_accel']:.2f} m/s^2")


def terminal_lines(summary: dict, out) -> list:
    """What ``diagnose`` prints: notes, warnings, one line per log (several), the verdict.

    Parameters
    ----------
    summary : dict
        From :func:`diagnose_summary`.
    out : str or Path
        The output folder.

    Returns
    -------
    list of str
    """
    s = summary
    lines = [f"note: {f}" for f in s["data"]["findings"]] + [f"warning: {w}" for w in s["warnings"]]
    many = len(s["logs"]) > 1
    lines += [f"  {lg['log']}: {_verdict(lg)}" for lg in s["logs"]] if many else []
    n_fa = sum(lg["false_alarm"] for lg in s["logs"])
    extra = f" ({n_fa} of {len(s['logs'])} logs with a false alarm)" if many else ""
    why = worst_line(s.get("false_alarm_episodes") or [])
    return lines + ([why] if why else []) + [f"{s['scenario']} ({s['method']}): {_verdict(s)}{extra} -> {out}/report.md"]


def _observers(bank) -> dict:
    from diagbench.simulation.pipeline import observer_info

    try:
        return observer_info(bank)
    except (AttributeError, KeyError, TypeError):
        return bank.to_dict() if hasattr(bank, "to_dict") else {}


def diagnose_summary(res, files: dict, data: dict | None = None, warnings=()) -> dict:
    """The ``summary.json`` mapping of a :class:`~diagbench.diagnosis.logs.LogDiagnosis`.

    Parameters
    ----------
    res : LogDiagnosis
    files : dict
        ``vehicle_file``, ``data_files`` and the other inputs and options, copied into ``settings``.
    data : dict, optional
        What the loader did (``findings``, ``dropped``, ``held``, ``invalid``, ...).
    warnings : sequence of str
        What the user must see (sign and steer-gain checks of the model against the logs).

    Returns
    -------
    dict
        The module docstring's fields.
    """
    names = _names(res)
    logs = [log_metrics(res.of_log(k), res.faults, names[k]) for k in range(len(names))]
    rate = res.diagnosis.ecu_rate
    segs = [{"log": names[s.log], "t0": _r(s.t[0]), "t1": _r(s.t[-1]), "duration": _r(s.t.size / rate),
             "samples": int(s.t.size)} for s in res.segments]
    for lg in logs:
        lg["time_span"]["diagnosed"] = _r(sum(x["duration"] for x in segs if x["log"] == lg["log"]))
    d = dict(data or {})
    d["findings"] = list(d.get("findings", [])) + list(res.findings)
    d.pop("segments", None)
    v = res.vehicle
    return {"scenario": names[0] if len(names) == 1 else ", ".join(names),
            "data_file": ", ".join(files.get("data_files", [])),
            "vehicle": v.name, "vehicle_file": files.get("vehicle_file"), "method": res.diagnosis.method,
            "faults": [f.to_dict() for f in res.faults], **_worst(logs, res.faults),
            "false_alarms": _false_alarms(res, names), "false_alarm_episodes": why_episodes(res, names, files),
            "observers": _observers(res.bank), "segments": segs,
            "time_span": logs[0]["time_span"] if len(logs) == 1 else {lg["log"]: lg["time_span"] for lg in logs},
            "logs": logs, "data": d, "warnings": list(warnings),
            "settings": {"vehicle": v.name, "effects": {k: dict(p) for k, p in v.effects.items()},
                         "diagnosis": res.diagnosis.to_dict(), **files}}


# ------------------------------------------------------------------ figures
@dataclasses.dataclass
class _View:
    """What the run report's drawing functions read, for one log (a batch of one, gaps as NaN)."""

    t: np.ndarray
    measured: dict
    estimates: np.ndarray
    residuals: object
    faults: list


def _joined(arrays):
    """Concatenate along axis 1 (batch of one) with one NaN sample between pieces."""
    parts = []
    for i, a in enumerate(arrays):
        a = np.asarray(a, dtype=float)
        if i:
            parts.append(np.full(a[:, :1].shape, np.nan))
        parts.append(a)
    return np.concatenate(parts, axis=1)


def log_view(res, k: int):
    """The pieces of log ``k`` as one result the run report's ``*_plot`` functions draw.

    Parameters
    ----------
    res : LogDiagnosis
    k : int
        Log index.

    Returns
    -------
    object
        ``t`` (log time; one blank sample in each gap), ``measured``, ``estimates``,
        ``residuals`` (a :class:`~diagbench.diagnosis.residuals.ResidualResult`), ``faults``.
    """
    segs = res.of_log(k)
    t = [segs[0].t]
    for a, b in zip(segs[:-1], segs[1:]):
        t += [np.array([min(a.t[-1] + 1.0 / res.diagnosis.ecu_rate, (a.t[-1] + b.t[0]) / 2)]), b.t]  # a tick held
    rs = [s.output.residuals for s in segs]
    kw = {}
    for f in dataclasses.fields(rs[0]):
        val = getattr(rs[0], f.name)
        if f.name == "thresholds" or val is None:
            kw[f.name] = val
        elif isinstance(val, dict):
            kw[f.name] = {n: _joined([getattr(r, f.name)[n] for r in rs]) for n in val}
        else:
            kw[f.name] = _joined([getattr(r, f.name) for r in rs])
    return _View(np.concatenate(t), {s: _joined([x.measured[None, :, j] for x in segs]) for j, s in enumerate(SENSORS)},
                 _joined([x.output.estimates for x in segs]), type(rs[0])(**kw), list(res.faults))


# ------------------------------------------------------------------ report
def _fmt(x, unit: str) -> str:
    return "-" if x is None else f"{x:.3f} {unit}"


def _fault_text(f: dict) -> str:
    mag = "" if f["magnitude"] is None else f" {f['magnitude']:.4g}"
    end = "" if f["end"] is None else f" to {f['end']:g} s"
    return f"{f['kind']}{mag} (SI) on {f['sensor']} from {f['start']:g} s{end}"


def _outcome(s: dict) -> list:
    return ["| quantity | value |", "|---|---|",
            f"| injected faults | {', '.join(_fault_text(f) for f in s['faults']) or 'none'} |",
            f"| first alarm | {_fmt(s['first_alarm_time'], 's')}"
            + (f" ({s['first_alarm_log']})" if s.get("first_alarm_log") else "") + " |",
            f"| detection delay | {_fmt(s['detection_delay'], 's')} |",
            f"| isolated sensor | {s['isolated_sensor'] or '-'} |",
            f"| isolation correct | {'-' if s['isolation_correct'] is None else s['isolation_correct']} |",
            f"| false alarm | {s['false_alarm']} |", f"| alarms raised | {len(s['alarms'])} |",
            f"| peak lateral acceleration (logged) | {s['max_lateral_accel']:.2f} m/s² "
            f"({s['max_lateral_accel'] / G:.2f} g) |", ""]


def _markdown(s: dict, figs: dict) -> str:
    d = s["settings"]["diagnosis"]
    lines = [f"# diagbench diagnose: {s['scenario']}", "",
             f"- vehicle: **{s['vehicle']}** (`{s['vehicle_file']}`); effects: "
             + (", ".join(s["settings"]["effects"]) or "none"),
             f"- method: **{s['method']}**; ECU {d['ecu_rate']:g} Hz; persistence {d['persistence']}; thresholds: "
             + ", ".join(f"{k} {threshold_text(k, d['thresholds'][k])}" for k in SENSORS),
             f"- logs: " + ", ".join(f"`{p}`" for p in s["settings"]["data_files"])
             + f"; {len(s['segments'])} piece(s) diagnosed, "
             f"{sum(x['duration'] for x in s['segments']):.2f} s in all (observers restart after each gap)", "",
             "## Outcome", "", *_outcome(s)]
    if len(s["logs"]) > 1:
        lines += ["## Per log", "", "| log | alarms | first alarm [s] | delay [s] | isolated | false alarm | peak "
                  "a_y [m/s²] |", "|---|---|---|---|---|---|---|"]
        lines += [f"| {lg['log']} | {len(lg['alarms'])} | {_fmt(lg['first_alarm_time'], '')} | "
                  f"{_fmt(lg['detection_delay'], '')} | {lg['isolated_sensor'] or '-'} | {lg['false_alarm']} | "
                  f"{lg['max_lateral_accel']:.2f} |" for lg in s["logs"]]
        lines.append("")
    fa = s["false_alarms"]
    if fa:
        lines += ["## False alarms", "",
                  "An alarm while no fault was injected: the model and the log disagree by more than the threshold "
                  "there. `diagbench compare` shows where the model fails, `explain` and `fit` calibrate it"
                  + ("; the robust method (`--method robust`) widens its limits where the model is uncertain."
                     if s["method"] == "paper" else "."), "",
                  "| log | time [s] | decision | residuals set | a_y [m/s²] | speed [km/h] | steer [deg] |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {a['log']} | {a['time']:.2f} | {a['sensor']} | {', '.join(a['residuals']) or '-'} | "
                  f"{a['ay']:.2f} | {a['speed'] * 3.6:.1f} | {a['steer_deg']:.2f} |" for a in fa[:20]]
        lines += [f"| ... {len(fa) - 20} more | | | | | | |"] if len(fa) > 20 else []
        lines.append("")
    lines += why_markdown(s.get("false_alarm_episodes") or [])
    if s["alarms"]:
        lines += ["## Alarms", "", "| log | time [s] | decision | Y1+Y2 | R1+R2 | L1+L2 |", "|---|---|---|---|---|---|"]
        for a in s["alarms"][:20]:
            x = a["sums"]
            lines.append(f"| {a['log']} | {a['time']:.2f} | {a['sensor']} | {x['yaw_rate']} | {x['roll_rate']} | "
                         f"{x['ay']} |")
        lines += [f"| ... {len(s['alarms']) - 20} more | | | | | |"] if len(s["alarms"]) > 20 else []
        lines.append("")
    peaks = s["residual_peaks_fault_free"]
    limit = "threshold" if s["method"] == "paper" else "adaptive limit"
    lines += [f"## Fault-free residual peaks (residual / {limit})", "", "| " + " | ".join(peaks) + " |",
              "|" + "---|" * len(peaks), "| " + " | ".join("-" if x is None else f"{x:.2f}" for x in peaks.values())
              + " |", "", "## Pieces diagnosed (log time)", "", "| log | from [s] | to [s] | duration [s] |",
              "|---|---|---|---|"]
    lines += [f"| {x['log']} | {x['t0']:.2f} | {x['t1']:.2f} | {x['duration']:.2f} |" for x in s["segments"]]
    lines += ["", "## What was done to the data", ""] + [f"- {f}" for f in s["data"].get("findings", [])] + [""]
    if s["warnings"]:
        lines += ["## Warnings", ""] + [f"- {w}" for w in s["warnings"]] + [""]
    lines += ["## Figures", "", "Log time on the x axis; gaps between pieces are left blank.", ""]
    for title, name in figs.items():
        lines += [f"### {title}", "", f"![{title}]({name})", ""]
    lines += ["Files: `summary.json` (metrics), `signals.csv` (every ECU sample of every piece, SI units, `time` in "
              "s of log time; `logged_*` the sensors as logged, `meas_*` with the injected faults; `decision` by "
              "name: " + ", ".join(f"`{x}`" for x in DECISIONS) + "; `fault_active` 0/1).", ""]
    return "\n".join(lines)


def _signals(res) -> dict:
    """Every ECU sample of every piece as flat columns (for signals.csv)."""
    segs = res.segments
    cat = np.concatenate
    names = _names(res)
    out = {"log": [names[s.log] for s in segs for _ in s.t],
           "segment": cat([np.full(s.t.size, i) for i, s in enumerate(segs)]), "time": cat([s.t for s in segs]),
           "steer": cat([s.steer for s in segs]), "speed": cat([s.speed for s in segs])}
    for j, x in enumerate(SENSORS):
        out[f"logged_{x}"] = cat([s.logged[:, j] for s in segs])
        out[f"meas_{x}"] = cat([s.measured[:, j] for s in segs])
    for a, obs in enumerate(SENSORS):
        for b, x in enumerate(SENSORS):
            if a != b:
                out[f"est_{x}_by_{obs}"] = cat([s.output.estimates[0, :, a, b] for s in segs])
                if segs[0].output.std is not None:
                    out[f"std_{x}_by_{obs}"] = cat([s.output.std[0, :, a, b] for s in segs])
    r0 = segs[0].output.residuals
    for prefix, attr in (("res", "values"), ("bit", "bits"), ("sum", "sums")):
        for k in getattr(r0, attr):
            out[f"{prefix}_{k}"] = cat([getattr(s.output.residuals, attr)[k][0] for s in segs])
    out["decision"] = cat([s.output.residuals.decision[0] for s in segs])
    out["fault_active"] = cat([s.fault_active for s in segs]).astype(int)
    return out


def write_diagnose_outputs(res, summary: dict, out, force: bool = False) -> None:
    """Write ``summary.json``, ``report.md``, the figures and ``signals.csv`` into ``out``, whole or not at all.

    Parameters
    ----------
    res : LogDiagnosis
    summary : dict
        From :func:`diagnose_summary`.
    out : str or Path
        Output folder (:class:`~diagbench.reporting.outputs.atomic_output_dir`).
    force : bool
        Replace an existing non-empty ``out`` whole.

    Raises
    ------
    ConfigError
        ``out`` cannot be written.
    """
    many = len(res.logs) > 1
    figs = {}
    with atomic_output_dir(out, force=force) as tmp:
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n", encoding="utf-8")
        (tmp / "signals.csv").write_text(csv_text(named_decisions(_signals(res))), encoding="utf-8")
        for k, log in enumerate(res.logs):
            view = log_view(res, k)
            for title, stem, func, grid, size in FIGURES:
                name = f"{stem}_{k + 1}.png" if many else f"{stem}.png"
                fig, axes = new_figure(*(grid or (1, 1)), figsize=size, sharex=True)  # outside pyplot
                getattr(run_plots, func)(view, 0, axes)
                if many:
                    fig.suptitle(Path(log).name, fontsize=9)
                save_figure(fig, tmp / name)
                figs[f"{title}: {Path(log).name}" if many else title] = name
        (tmp / "report.md").write_text(_markdown(summary, figs), encoding="utf-8")
