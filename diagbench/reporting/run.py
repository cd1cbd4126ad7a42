"""Run reports: summary.json, a Markdown report with figures, a CSV of every signal.

Computing is apart from drawing: the figures are drawn by the ``*_plot``
functions of :mod:`diagbench.reporting.run_plots` from a
:class:`~diagbench.simulation.batch_result.BatchResult`; :func:`write_run_outputs`
writes everything into a staging folder and moves it into place
(:class:`~diagbench.reporting.outputs.atomic_output_dir`), so an output folder
is written whole or not at all.  Its figures are made outside pyplot and saved
by :mod:`diagbench.reporting.figures` (matplotlib is imported only then).
"""
from __future__ import annotations

import json
from pathlib import Path

from diagbench.core.signals import DISPLAY_UNITS, G
from diagbench.diagnosis.isolability import isolability_analysis
from diagbench.diagnosis.residuals import DECISIONS, SENSORS
from diagbench.diagnosis.validity import validity_report
from diagbench.reporting.figures import new_figure, png_bytes
from diagbench.reporting.isolability import isolability_section
from diagbench.reporting.outputs import atomic_output_dir
from diagbench.reporting.robust import limits_plot, robust_lines
from diagbench.reporting.run_plots import plant_vs_linear_plot, residual_margin_plot, sensors_plot, \
    signatures_plot, trajectory_plot
from diagbench.reporting.signals_csv import csv_text, named_decisions

__all__ = ["summary_dict", "write_run_outputs", "run_figures", "RUN_FIGURES", "LIMITS_FIGURE", "threshold_text"]

def summary_dict(result, i: int = 0) -> dict:
    """The ``summary.json`` mapping of run ``i``.

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.batch_result.BatchResult`).
    i : int
        Index of the run.

    Returns
    -------
    dict
        ``scenario``, ``scenario_file``, ``faults``, the run's metrics
        (:func:`~diagbench.diagnosis.metrics.run_metrics`), ``validity``
        (:func:`~diagbench.diagnosis.validity.validity_report`),
        ``residual_peaks_fault_free`` (residual / threshold), ``observers``, ``settings`` and
        ``isolability`` (:func:`~diagbench.diagnosis.isolability.isolability_analysis` of the run's faults).
    """
    sc = result.scenario
    m = result.metrics[i]
    true_i = {k: v[i] for k, v in result.true.items()}
    peaks = _fault_free_peaks(result, i)
    known = [x for x in peaks.values() if x is not None]
    val = validity_report(result.t, true_i, m, result.fault_active[i], peak_margin=max(known) if known else None)
    return {
        "scenario": sc.name,
        "scenario_file": sc.source,
        "faults": [f.to_dict() for f in result.faults],
        **m,
        "validity": val,
        "residual_peaks_fault_free": peaks,
        "observers": result.observers,
        "settings": sc.to_dict(),
        "isolability": isolability_analysis([f.sensor for f in result.faults]),
    }


def _fault_free_peaks(result, i):
    """Peak residual / threshold over the fault-free part of the run (1.0 = threshold)."""
    free = ~result.fault_active[i]
    out = {}
    for k, v in result.residuals.margin().items():
        out[k] = round(float(v[i][free].max()), 4) if free.any() else None
    return out


def _markdown(summary: dict, result, figs: dict, i: int = 0) -> str:
    sc = result.scenario
    v = summary["validity"]
    lines = [f"# diagbench run: {sc.name}", ""]
    if sc.description:
        lines += [sc.description.strip(), ""]
    man = sc.maneuver.to_dict()
    lines += [
        f"- vehicle: **{sc.vehicle.name}**; maneuver: **{man.get('kind')}** at {man.get('speed', 0) * 3.6:.1f} km/h; "
        f"duration {sc.duration:g} s; seed {sc.seed}",
        f"- plant: {sc.plant_model} at {sc.plant_rate:g} Hz; ECU {sc.diagnosis.ecu_rate:g} Hz; diagnosis method: "
        f"**{sc.diagnosis.method}**; "
        + ("thresholds: " + ", ".join(f"{s} {threshold_text(s, sc.diagnosis.thresholds[s])}" for s in SENSORS)
           if sc.diagnosis.method == "paper" else "adaptive limits (see *Robust diagnosis* below)"),
        *_low_speed_lines(result.observers),
        "",
        "## Outcome",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| injected faults | {', '.join(f'{f.kind} on {f.sensor} from {f.start:g} s' for f in result.faults) or 'none'} |",
        f"| first alarm | {_fmt(summary['first_alarm_time'], 's')} |",
        f"| detection delay | {_fmt(summary['detection_delay'], 's')} |",
        f"| isolated sensor | {summary['isolated_sensor'] or '-'} |",
        f"| isolation correct | {summary['isolation_correct'] if summary['isolation_correct'] is not None else '-'} |",
        f"| false alarm | {summary['false_alarm']} |",
        f"| alarms raised | {len(summary['alarms'])} |",
        f"| peak lateral acceleration | {summary['max_lateral_accel']:.2f} m/s² ({summary['max_lateral_accel'] / G:.2f} g) |",
        "",
        "## Is the linear model valid here?",
        "",
        v["explanation"],
        "",
    ]
    if v["false_alarms"]:
        lines += ["| false alarm at [s] | decision | a_y [m/s²] | slip front [deg] | slip rear [deg] | front force below linear | rear force below linear |",
                  "|---|---|---|---|---|---|---|"]
        for fa in v["false_alarms"][:12]:
            lines.append(f"| {fa['time']:.2f} | {fa['sensor']} | {fa['ay']:.2f} | {fa['slip_front_deg']:.2f} | "
                         f"{fa['slip_rear_deg']:.2f} | {fa['tyre_force_deviation_front']:.0%} | {fa['tyre_force_deviation_rear']:.0%} |")
        if len(v["false_alarms"]) > 12:
            lines.append(f"| ... {len(v['false_alarms']) - 12} more | | | | | | |")
        lines.append("")
    if summary["alarms"]:
        lines += ["## Alarms", "", "| time [s] | decision | Y1+Y2 | R1+R2 | L1+L2 |", "|---|---|---|---|---|"]
        for a in summary["alarms"][:20]:
            s = a["sums"]
            lines.append(f"| {a['time']:.2f} | {a['sensor']} | {s['yaw_rate']} | {s['roll_rate']} | {s['ay']} |")
        if len(summary["alarms"]) > 20:
            lines.append(f"| ... {len(summary['alarms']) - 20} more | | | | |")
        lines.append("")
    if result.residuals.limits is not None:
        lines += robust_lines(result, i)
    peaks = summary["residual_peaks_fault_free"]
    lines += [f"## Fault-free residual peaks (residual / {'threshold' if result.residuals.limits is None else 'limit'})", "",
              "| " + " | ".join(peaks) + " |", "|" + "---|" * len(peaks),
              "| " + " | ".join("-" if x is None else f"{x:.2f}" for x in peaks.values()) + " |", ""]
    lines += isolability_section(summary["isolability"])
    lines += ["## Figures", ""]
    for title, name in figs.items():
        lines += [f"### {title}", "", f"![{title}]({name})", ""]
    lines += ["Files: `summary.json` (metrics), `signals.csv` (every signal at the ECU rate, SI units; `decision` "
              "by name: " + ", ".join(f"`{d}`" for d in DECISIONS) + "; `fault_active` 0/1).", ""]
    return "\n".join(lines)


def _low_speed_lines(obs: dict) -> list:
    """One bullet if an observer ran its low-speed structure (observers/lowspeed.py)."""
    low = {s: o["low_speed_kalman_below"] for s, o in obs.items() if isinstance(o, dict)
           and o.get("low_speed_kalman_below") is not None}
    rng = obs.get("speed_range")
    if not low or not rng or rng[0] >= max(low.values()) * 1.25:
        return []
    return ["- low speed: the run reaches " + f"{rng[0]:.1f} m/s; below "
            + ", ".join(f"{v:.1f} m/s ({s})" for s, v in low.items())
            + " the observers use a steady-state Kalman gain instead of the placed poles, blended back over the "
              "next 25 % of speed (the placement is singular or amplifies the sensor noise there)"]

def threshold_text(sensor: str, value: float) -> str:
    """A threshold as stored (SI) and, for angular rates, in deg/s: ``0.07 rad/s (4.01 deg/s)``.

    Parameters
    ----------
    sensor : str
        One of :data:`~diagbench.core.signals.SENSORS`.
    value : float
        The threshold [SI].

    Returns
    -------
    str
    """
    if sensor == "ay":
        return f"{value:.3g} m/s²"
    return f"{value:.3g} rad/s ({value * DISPLAY_UNITS[sensor].scale:.3g} deg/s)"


def _fmt(x, unit):
    return "-" if x is None else f"{x:.3f} {unit}"


#: the figures of a run: title in the report -> file (and the adaptive limits' with the robust method)
RUN_FIGURES = {
    "Sensors and observer estimates": "fig_sensors_observers.png",
    "Residual signatures": "fig_signatures.png",
    "Plant vs. linear 3-DOF model": "fig_plant_vs_linear.png",
    "Residuals relative to thresholds": "fig_residual_margins.png",
    "Trajectory": "fig_trajectory.png",
}
LIMITS_FIGURE = ("Residuals and their adaptive limits", "fig_adaptive_limits.png")


def run_figures(result, i: int = 0, only=None) -> dict:
    """The PNG files of run ``i``'s figures, as bytes (what :func:`write_run_outputs` writes).

    Parameters
    ----------
    result : BatchResult
        A simulated batch.
    i : int
        Index of the run.
    only : collection of str, optional
        Draw only these files (default all).

    Returns
    -------
    dict file name -> bytes
        The :data:`RUN_FIGURES`, and the adaptive limits' figure when the residuals have limits.
    """
    files = list(RUN_FIGURES.values())
    out = {}
    for name, plot, rows, size in ((files[0], sensors_plot, 3, (9, 7.5)), (files[1], signatures_plot, 4, (9, 7)),
                                   (files[2], plant_vs_linear_plot, 3, (9, 7.5)),
                                   (files[3], residual_margin_plot, 1, (9, 3.5)), (files[4], trajectory_plot, 1, (8, 3))):
        if only is not None and name not in only:
            continue
        fig, axes = new_figure(rows, 1, figsize=size, sharex=True) if rows > 1 else new_figure(figsize=size)
        plot(result, i, axes)
        out[name] = png_bytes(fig)
    if result.residuals.limits is not None and (only is None or LIMITS_FIGURE[1] in only):
        fig, axes = new_figure(3, 1, figsize=(9, 7.5), sharex=True)
        limits_plot(result, i, axes)
        out[LIMITS_FIGURE[1]] = png_bytes(fig)
    return out


def write_run_outputs(result, out: str | Path, i: int = 0, force: bool = False, pngs: dict | None = None) -> dict:
    """Write ``summary.json``, ``report.md``, figures and ``signals.csv`` of run ``i`` into ``out``.

    All files are written at once (:class:`~diagbench.reporting.outputs.atomic_output_dir`).

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.batch_result.BatchResult`).
    out : str or Path
        Output folder (created if needed).
    i : int
        Index of the run.
    force : bool
        Replace an existing non-empty ``out`` whole.
    pngs : dict file name -> bytes, optional
        The figures, already drawn by :func:`run_figures` (the CLI draws them in a worker process,
        :mod:`diagbench.reporting.figure_worker`); default: drawn here.

    Returns
    -------
    dict
        The summary written (:func:`summary_dict`).

    Raises
    ------
    ConfigError
        ``out`` cannot be written (:func:`~diagbench.reporting.outputs.check_output`).
    """
    summary = summary_dict(result, i)
    figs = dict(RUN_FIGURES)
    if result.residuals.limits is not None:
        figs[LIMITS_FIGURE[0]] = LIMITS_FIGURE[1]
    with atomic_output_dir(out, force=force) as tmp:
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=False) + "\n", encoding="utf-8")
        (tmp / "signals.csv").write_text(csv_text(named_decisions(result.run_signals(i))), encoding="utf-8")
        for name, data in (run_figures(result, i) if pngs is None else pngs).items():
            (tmp / name).write_bytes(data)
        (tmp / "report.md").write_text(_markdown(summary, result, figs, i), encoding="utf-8")
    return summary
