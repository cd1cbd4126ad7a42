"""Study report: ROC curves, detection delay vs fault magnitude, false alarms vs speed and a_y, thresholds.

Computing is apart from drawing: every ``*_plot(result, ..., ax=None)`` draws
from the :func:`~diagbench.studies.tune.tune` mapping; :func:`write_tune_outputs`
writes ``tune.json``, ``thresholds.yaml``, ``report.md`` and the figures, each file atomic
(:func:`~diagbench.reporting.outputs_write.write_atomic`).  The ``*_plot`` functions called without
axes open a pyplot figure (:func:`~diagbench.reporting.figures.pyplot`) laid out by
:func:`~diagbench.reporting.figures.fit_margins`; fault magnitudes are shown in
:data:`~diagbench.core.signals.DISPLAY_UNITS` (ASCII).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from diagbench.core.signals import DISPLAY_UNITS, SENSORS
from diagbench.reporting.figures import fit_margins, png_bytes, pyplot
from diagbench.reporting.outputs_write import write_atomic

__all__ = ["roc_plot", "delay_plot", "false_alarms_plot", "thresholds_yaml", "report_markdown",
           "write_tune_outputs", "FIGURES"]

LABEL = {"ay": "lateral acceleration", "yaw_rate": "yaw rate", "roll_rate": "roll rate"}
FIGURES = {"roc": "fig_roc.png", "delay": "fig_delay_vs_magnitude.png",
           "speed": "fig_false_alarms_vs_speed.png", "max_lateral_accel": "fig_false_alarms_vs_lateral_accel.png"}


def _axes(axes, n, height: float = 3.6):
    if axes is not None:
        return None, list(np.atleast_1d(axes))
    fig, ax = pyplot().subplots(1, n, figsize=(4.2 * n, height), squeeze=False)
    return fig, list(ax[0])


def _floats(values) -> np.ndarray:
    """A list that may hold None (a JSON null: an infinite rate) as floats, None as NaN."""
    return np.array([np.nan if v is None else v for v in values], dtype=float)


#: the ROC's y range: P = 0 and P = 1 stay clear of the frame
ROC_YLIM = (-0.04, 1.07)


def _rate_axis(ax, floor: float, top: float) -> None:
    """The false-alarm-rate axis of the ROC: linear from 0 to ``floor`` (one false alarm in the study), log above.

    Zero sits apart, left of the frame's edge; major ticks at 0 and every decade from ``floor`` to ``top``,
    minor ticks at 2..9 of each decade.
    """
    from matplotlib.ticker import FixedLocator, FuncFormatter

    ax.set_xscale("symlog", linthresh=floor, linscale=1.0)
    lo_dec, hi_dec = int(np.ceil(np.log10(floor))), int(np.floor(np.log10(top)))
    majors = [0.0] + [10.0 ** e for e in range(lo_dec, hi_dec + 1)]
    minors = [m * 10.0 ** e for e in range(lo_dec - 1, hi_dec + 1) for m in range(2, 10)
              if floor <= m * 10.0 ** e <= top]
    ax.xaxis.set_major_locator(FixedLocator(majors))
    ax.xaxis.set_minor_locator(FixedLocator(minors))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlim(-0.35 * floor, top * 10 ** 0.12)


def roc_plot(result: dict, axes=None):
    """Detection probability within the deadline vs false-alarm rate, one panel per sensor.

    The rate axis is linear up to one false alarm in the study and logarithmic above (zero drawn apart
    from the frame); the y range leaves room above P = 1. The recommended threshold's points are open
    circles, each labelled with its probability; the legend is below each panel.

    Parameters
    ----------
    result : dict
        From :func:`~diagbench.studies.tune.tune`.
    axes : sequence of 3 matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure or None
        The new figure (None when ``axes`` were given).
    """
    fig, axs = _axes(axes, len(SENSORS), height=4.8)
    floor = 3600.0 / (result["fault_free_runs"] * result["run_time"])  # one false alarm in the study
    d = result["target"]["detect_within"]
    for ax, s in zip(axs, SENSORS):
        sen = result["sensors"][s]
        x = _floats(sen["false_alarm_rate_per_hour"])
        unit, scale = DISPLAY_UNITS[s].ascii, DISPLAY_UNITS[s].to_si
        for e in sen["detection"]:
            ax.plot(x, e["probability_within"], lw=1.2, label=f"{e['kind']} {e['magnitude'] / scale:.3g} {unit}")
        thr = np.asarray(sen["thresholds"])
        rec = result["recommended"][s]
        j = int(np.argmin(np.abs(thr - rec["threshold"])))
        if sen["detection"] and np.isfinite(x[j]):
            p = [e["probability_within"][j] for e in sen["detection"]]
            ax.plot([x[j]] * len(p), p, "o", ms=6, mfc="white", mec="k", mew=1.3, zorder=5, clip_on=False,
                    label=f"recommended: {rec['value']:g} {rec['unit']}")
            for q in sorted({round(float(v), 2) for v in p}):
                ax.annotate(f"{q:.2f}", (x[j], q), xytext=(5, 2), textcoords="offset points", fontsize=6,
                            va="bottom", zorder=6)
        ax.axvline(result["target"]["false_alarm_rate_per_hour"], color="tab:red", ls="--", lw=0.8,
                   label=f"target rate {result['target']['false_alarm_rate_per_hour']:g} /h")
        finite = x[np.isfinite(x)]
        _rate_axis(ax, floor, max(float(finite.max(initial=floor)), floor * 10))
        ax.set_ylim(*ROC_YLIM)
        ax.set_yticks(np.linspace(0.0, 1.0, 6))
        ax.set_xlabel("false alarms per hour (fault-free runs)")
        ax.set_ylabel(f"P(detected within {d * 1000:.0f} ms)")
        ax.set_title(f"{LABEL[s]} faults", fontsize=9)
        ax.grid(alpha=0.3)
        ax.grid(which="minor", alpha=0.12)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2, borderaxespad=0.0)
    if fig is not None:
        fit_margins(fig)
    return fig


def delay_plot(result: dict, axes=None):
    """Median and 90th-percentile detection delay vs fault magnitude at the recommended thresholds.

    Parameters
    ----------
    result : dict
        From :func:`~diagbench.studies.tune.tune`.
    axes : sequence of 3 matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure or None
    """
    fig, axs = _axes(axes, len(SENSORS))
    for ax, s in zip(axs, SENSORS):
        unit, scale = DISPLAY_UNITS[s].ascii, DISPLAY_UNITS[s].to_si
        for kind in sorted({e["kind"] for e in result["sensors"][s]["at_recommended"]}):
            es = [e for e in result["sensors"][s]["at_recommended"] if e["kind"] == kind and e["median_delay"] is not None]
            m = [e["magnitude"] / scale for e in es]
            ax.plot(m, [e["median_delay"] * 1000 for e in es], "o-", label=f"{kind}: median")
            ax.plot(m, [e["p90_delay"] * 1000 for e in es], "v--", label=f"{kind}: 90th percentile")
        ax.axhline(result["target"]["detect_within"] * 1000, color="tab:red", ls="--", lw=0.8, label="deadline")
        ax.set_xlabel(f"fault magnitude [{unit}]")
        ax.set_ylabel("detection delay [ms]")
        rec = result["recommended"][s]
        what = f"k_sigma {rec['value']:g}" if result.get("method") == "robust" else \
            f"threshold {rec['value']:g} {rec['unit']}"
        ax.set_title(f"{LABEL[s]}: {what}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    if fig is not None:
        fit_margins(fig)
    return fig


def false_alarms_plot(result: dict, column: str, ax=None):
    """Share of fault-free runs with a false alarm vs a run input, at the base and the recommended thresholds.

    The two series are drawn side by side (shifted a little along x) so neither hides the other; zero
    sits above the frame's bottom edge.  A series without any false alarm is said so in the axes
    ("no false alarm in N fault-free runs"), and the y range is then that of the confidence bounds.

    Parameters
    ----------
    result : dict
        From :func:`~diagbench.studies.tune.tune`.
    column : {'speed', 'max_lateral_accel'}
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure or None
    """
    fig = None
    if ax is None:
        fig, ax = pyplot().subplots(figsize=(5.5, 3.6))
    scale, xlabel = (3.6, "entry speed [km/h]") if column == "speed" else (1.0, "peak |a_y| [m/s²]")
    by = result["false_alarms_by"][column]
    centers = [np.asarray(by[k]["centers"], dtype=float) * scale for k in ("baseline", "recommended")]
    allx = np.concatenate(centers)
    span = float(np.ptp(allx)) if allx.size > 1 and np.ptp(allx) > 0 else 1.0
    top, none = 0.0, []
    for (key, style), dx, x in zip((("baseline", "s"), ("recommended", "o")), (-0.012, 0.012), centers):
        e = by[key]
        p = np.asarray(e["probability"], dtype=float)
        lo, hi = np.asarray(e["ci_low"], dtype=float), np.asarray(e["ci_high"], dtype=float)
        ax.errorbar(x + dx * span, p, yerr=np.vstack([p - lo, hi - p]), fmt=style + "-", capsize=3, ms=4,
                    label=f"{key} thresholds")
        top = max(top, float(np.max(hi, initial=0.0)), float(np.max(p, initial=0.0)))
        if sum(e.get("false_alarm_runs", [])) == 0:
            none.append(key)
    if none:
        n = result["fault_free_runs"]
        which = "at either threshold set" if len(none) == 2 else f"at the {none[0]} thresholds"
        ax.text(0.5, 0.96, f"no false alarm in {n} fault-free runs {which}\n"
                f"(error bars: {result['target']['confidence']:.0%} Clopper–Pearson)",
                transform=ax.transAxes, ha="center", va="top", fontsize=8,
                bbox=dict(boxstyle="round", fc="white", ec="0.6", alpha=0.9))
    top = top if top > 0 else 1.0
    ax.set_ylim(-0.04 * top, (1.4 if none else 1.12) * top)  # room for the text above the error bars
    ax.set_xlim(allx.min() - 0.08 * span, allx.max() + 0.08 * span) if allx.size else None
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fault-free runs with a false alarm")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.01), ncol=2, borderaxespad=0.0)
    if fig is not None:
        fit_margins(fig)
    return fig


def thresholds_yaml(result: dict) -> str:
    """The recommended thresholds as a ``diagnosis:`` snippet that scenario files accept.

    Parameters
    ----------
    result : dict
        From :func:`~diagbench.studies.tune.tune`.

    Returns
    -------
    str
        YAML text.
    """
    sysr, t = result["system"], result["target"]
    lines = [f"# diagbench tune: study {result['study']}, {result['fault_free_runs']} fault-free runs "
             f"({result['fault_free_hours']:.1f} h)",
             f"# false alarms at these thresholds: {sysr['false_alarm_runs']} runs, "
             f"{sysr['rate_per_hour']:.3g} /h, upper bound {sysr['upper_bound_per_hour']:.3g} /h at "
             f"{t['confidence']:.0%} (target {t['false_alarm_rate_per_hour']:g} /h"
             f"{'' if result['demonstrated'] else ', NOT demonstrated: ' + str(result['runs_needed']) + ' fault-free runs needed'})",
             "diagnosis:"]
    if result.get("method", "paper") != "robust":
        lines += ["  thresholds:"]
        lines += [f"    {s}: {result['recommended'][s]['value']:g} {result['recommended'][s]['unit']}" for s in SENSORS]
    else:
        import yaml

        lines[-1:] = ["# the robust method: k_sigma_<sensor> are limits in standard deviations of each residual",
                      "diagnosis:"]
        body = yaml.safe_dump(result["snippet"], sort_keys=False, default_flow_style=False)
        lines += ["  " + x for x in body.rstrip("\n").split("\n")]
    return "\n".join(lines) + "\n"


def _rate(e):
    lo, hi = e["ci_per_hour"]
    return f"{e['rate_per_hour']:.3g} /h ({lo:.3g}–{hi:.3g}; upper bound {e['upper_bound_per_hour']:.3g})"


def report_markdown(result: dict) -> str:
    """The study report (Markdown), with the figures of :data:`FIGURES`.

    Parameters
    ----------
    result : dict
        From :func:`~diagbench.studies.tune.tune`.

    Returns
    -------
    str
    """
    t, sysr, base = result["target"], result["system"], result["baseline"]
    conf = f"{t['confidence']:.0%}"
    ok = "meets" if result["demonstrated"] else "cannot yet show"
    out = [f"# Threshold tuning: {result['study']}", "",
           f"{result['runs']} runs, {result['fault_free_runs']} of them fault-free "
           f"({result['fault_free_hours']:.1f} h of driving, {result['run_time']:g} s each). Target: at most "
           f"{t['false_alarm_rate_per_hour']:g} false alarms per hour, shown at {conf} confidence "
           "(one-sided Clopper–Pearson upper bound); detection within "
           f"{t['detect_within'] * 1000:.0f} ms.", "",
           "## Recommended thresholds", ""]
    if result.get("method") == "robust":
        out += ["Method robust: each residual fires when `|r| > k_sigma x std + floor`; the sweep kept each residual's "
                "score `(|r| - floor) / std`, so every threshold below is a sensor's `k_sigma` (in standard "
                "deviations, `diagnosis.robust.k_sigma_<sensor>`).", ""]
    out += ["| sensor | threshold | fault-free runs over it | false-alarm rate (CI) |", "|---|---|---|---|"]
    for s in SENSORS:
        r = result["recommended"][s]
        raised = " (raised to the smallest accepted k_sigma)" if r.get("raised_to_minimum") else ""
        out.append(f"| {s} | {r['value']:g} {r['unit']}{raised} | {r['false_alarm_runs']} | {_rate(r)} |")
    out += ["", f"System (any residual): {sysr['false_alarm_runs']} of {result['fault_free_runs']} fault-free runs, "
            f"{_rate(sysr)}: it {ok} the target"
            + ("." if result["demonstrated"] else f" ({result['runs_needed']} fault-free runs without a false alarm "
                                                 "are needed; add runs)."),
            f"At the base scenario's thresholds: {base['false_alarm_runs']} runs, {_rate(base)}.", "",
            "`thresholds.yaml` holds these values as a `diagnosis:` snippet for a scenario file.", "",
            "## Detection at the recommended thresholds", ""]
    for s in SENSORS:
        sen = result["sensors"][s]
        unit, scale = DISPLAY_UNITS[s].ascii, DISPLAY_UNITS[s].to_si
        if not sen["at_recommended"]:
            continue
        mdf = ", ".join(f"{k} {v / scale:.3g} {unit}" if v is not None else f"{k}: none in the study"
                        for k, v in sen["minimal_detectable"].items())
        out += [f"**{s}** (minimal fault detected within {t['detect_within'] * 1000:.0f} ms in at least "
                f"{t['detection_probability']:.0%} of runs: {mdf})", "",
                "| fault | runs | detected in time | P (CI) | isolated in time | median / p90 delay |",
                "|---|---|---|---|---|---|"]
        for e in sen["at_recommended"]:
            delay = "–" if e["median_delay"] is None else \
                f"{e['median_delay'] * 1000:.0f} / {e['p90_delay'] * 1000:.0f} ms"
            out.append(f"| {e['kind']} {e['magnitude'] / scale:.3g} {unit} | {e['runs']} | {e['detected_within']} | "
                       f"{e['probability']:.3f} ({e['ci'][0]:.3f}–{e['ci'][1]:.3f}) | {e['isolated_within']} | {delay} |")
        out.append("")
    if result.get("cross_validation"):
        from diagbench.reporting.crossval import crossval_markdown

        out += crossval_markdown(result["cross_validation"])
    out += ["## Figures", "", "ROC: detection within the deadline vs false-alarm rate, over the threshold "
            "(open circles: the recommended threshold, each labelled with its probability; the rate axis is "
            "linear from 0 to one false alarm in the study and logarithmic above).", "",
            f"![ROC]({FIGURES['roc']})", "",
            "Detection delay vs fault magnitude at the recommended thresholds (runs detected within the "
            "study's horizon):", "", f"![delay vs magnitude]({FIGURES['delay']})", "",
            "False alarms of fault-free runs vs entry speed and peak lateral acceleration (error bars: "
            f"{conf} Clopper–Pearson):", "", f"![false alarms vs speed]({FIGURES['speed']})", "",
            f"![false alarms vs lateral acceleration]({FIGURES['max_lateral_accel']})", "",
            "Definitions: a fault-free run raises a false alarm when a residual exceeds its sensor's threshold "
            "at any step; a fault is detected when one residual of the faulty sensor exceeds its threshold "
            "after the fault start, isolated when both do. Rates per hour are `-ln(1 - p) / T` of the per-run "
            "probability `p`. `tune.json` holds every curve."]
    return "\n".join(out) + "\n"


def write_tune_outputs(result: dict, out) -> dict:
    """Write ``tune.json``, ``thresholds.yaml``, ``report.md`` and the figures into ``out`` (each atomic).

    Parameters
    ----------
    result : dict
        From :func:`~diagbench.studies.tune.tune`.
    out : str or Path
        The sweep folder.

    Returns
    -------
    dict
        File role -> path written.
    """
    out = Path(out)
    files = {"json": out / "tune.json", "yaml": out / "thresholds.yaml", "report": out / "report.md"}
    write_atomic(files["json"], (json.dumps(_clean(result), indent=1, allow_nan=False) + "\n").encode())
    write_atomic(files["yaml"], thresholds_yaml(result).encode())
    figs = {"roc": roc_plot(result), "delay": delay_plot(result), "speed": false_alarms_plot(result, "speed"),
            "max_lateral_accel": false_alarms_plot(result, "max_lateral_accel")}
    for k, fig in figs.items():
        files[k] = out / FIGURES[k]
        write_atomic(files[k], png_bytes(fig))
    write_atomic(files["report"], report_markdown(result).encode())
    return files


def _clean(x):
    """JSON-ready: numpy scalars as Python numbers, non-finite floats (an infinite rate) as null."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x
