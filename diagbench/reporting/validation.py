"""Markdown reports with figures for ``compare``, ``fit`` and ``explain`` (drawing only).

The reports read the result documents (the dicts written to the JSON files) and, for
``compare``, the measured and simulated arrays; they run no model.  The text sections
are in :mod:`.report_sections` and :mod:`.report_explain`.  Every figure uses one set
of display units (m/s² for a_y, deg/s for rates, s for time and lags) named in its
axis labels (:data:`~diagbench.core.signals.DISPLAY_UNITS`); vehicles are labelled by file, the vehicle
name in parentheses.  Figures are laid out and saved by :func:`~diagbench.reporting.figures.save_figure`
(deterministic: Agg, no software or date in the PNG metadata).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from diagbench.core.signals import DISPLAY_UNITS, SENSORS

from diagbench.reporting.figures import save_figure
from diagbench.reporting.validation_plots import binned_error_plot, correlation_plot, error_plot, new_axes, overlay_plot, ranking_plot
from diagbench.reporting.explain import explain_sections, fit_sections
from diagbench.reporting.validation_sections import common_sections, compare_sections, legend_label, vehicle_labels

__all__ = ["compare_report", "fit_report", "explain_report"]

ZOOM_HALF_WIDTH = 3.0  # [s] either side of the largest yaw-rate error


def _save(ax_or_axes, path: Path) -> None:
    """Save the figure of these axes (:func:`~diagbench.reporting.figures.save_figure`)."""
    ax = ax_or_axes[0] if isinstance(ax_or_axes, (list, tuple)) else ax_or_axes
    save_figure(ax.figure, path)


# ------------------------------------------------------------------ compare figures
def _zoom_window(t, y, sims) -> tuple[float, float]:
    """``(lo, hi)`` [s]: a window around the largest yaw-rate error, where differences are visible."""
    i = SENSORS.index("yaw_rate")
    err = np.abs(y[:, i] - sims["model"]["yaw_rate"])
    kmax = int(np.nanargmax(err)) if np.isfinite(err).any() else 0
    return max(t[0], t[kmax] - ZOOM_HALF_WIDTH), min(t[-1], t[kmax] + ZOOM_HALF_WIDTH)


def _fig_overlay(out: Path, doc: dict, t, y, sims, window) -> list[str]:
    lo, hi = window
    for name, sel in (("fig_overlay.png", slice(None)), ("fig_overlay_zoom.png", (t >= lo) & (t <= hi))):
        axes = new_axes(len(SENSORS), figsize=(9, 2.6))
        for ax, (i, k) in zip(axes, enumerate(SENSORS)):
            u, sc = DISPLAY_UNITS[k].unit, DISPLAY_UNITS[k].scale
            models = {legend_label(doc, key): sim[k][sel] * sc for key, sim in sims.items()}
            overlay_plot(t[sel], y[sel, i] * sc, models, ax=ax, ylabel=f"{k} [{u}]")
        _save(axes, out / name)
    return ["![overlay](fig_overlay.png)", "", f"Zoom on {lo:.1f}-{hi:.1f} s (largest yaw-rate error):", "",
            "![overlay zoom](fig_overlay_zoom.png)", ""]


def _fig_error(out: Path, doc: dict, t, y, sims) -> list[str]:
    axes = new_axes(len(SENSORS), figsize=(9, 2.4))
    for ax, (i, k) in zip(axes, enumerate(SENSORS)):
        u, s = DISPLAY_UNITS[k].unit, DISPLAY_UNITS[k].scale
        w = doc["where_it_fails"][k]
        ivs = [{**iv, "peak_abs_error": (iv.get("peak_abs_error") or 0) * s,
                "peak_error": (iv.get("peak_error", iv.get("peak_abs_error")) or 0) * s} for iv in w["intervals"]]
        error_plot(t, (y[:, i] - sims["model"][k]) * s, ivs, ax=ax, tolerance=w["tolerance"] * s,
                   ylabel=f"{k} error [{u}]")
    axes[0].set_title(f"measurement - {legend_label(doc, 'model')}", fontsize=9)
    _save(axes, out / "fig_error.png")
    return ["![error](fig_error.png)", ""]


def _fig_binned(out: Path, doc: dict) -> list[str]:
    axes = new_axes(len(SENSORS), figsize=(9, 2.4))
    for ax, k in zip(axes, SENSORS):
        u, s = DISPLAY_UNITS[k].unit, DISPLAY_UNITS[k].scale
        binned_error_plot(doc["where_it_fails"][k]["by_operating_point"], ax=ax, name="abs_ay",
                          xlabel="|a_y| [m/s²]", scale=s, ylabel=f"RMSE [{u}]")
        ax.set_title(f"{k}: error by |a_y|", fontsize=9)
    _save(axes, out / "fig_binned.png")
    return ["![binned](fig_binned.png)", ""]


def _fig_correlation(out: Path, doc: dict, dt: float) -> list[str]:
    ra = doc.get("residual_analysis") or {}
    if not all(k in ra for k in SENSORS):
        return []
    panels = ["auto", *ra[SENSORS[0]].get("cross", {})]
    axes = new_axes(len(SENSORS) * len(panels), figsize=(9, 1.9))
    for j, k in enumerate(SENSORS):
        for p, name in enumerate(panels):
            ax = axes[j * len(panels) + p]
            correlation_plot(ra[k], ax=ax, which=name, dt=dt)
            ax.set_title(f"{k}: {ax.get_title()} (99 % band dashed)", fontsize=8)
    _save(axes, out / "fig_correlation.png")
    return ["![correlation](fig_correlation.png)", ""]


def _compare_header(doc: dict) -> list[str]:
    effs = ", ".join(doc.get("effects") or []) or "none"
    data = doc.get("data_file", "?")
    return [f"# diagbench compare: {vehicle_labels(doc)['model']} vs. {Path(data).name}", "",
            f"Model: linear 3-DOF + effects ({effs}), vehicle `{doc.get('vehicle_file', '?')}`; data: `{data}`.", ""]


def compare_report(out: Path, doc: dict, t, y, sims: dict, m=None) -> None:
    """Write report.md and the figures of ``diagbench compare``.

    Parameters
    ----------
    out : Path
        Output folder (exists).
    doc : dict
        The compare document (``compare.json``).
    t : array_like (N,)
        Time [s].
    y : array_like (N, 3)
        Measured ``ay, yaw_rate, roll_rate`` (SI).
    sims : dict
        ``model`` (and ``baseline``) -> dict signal -> (N,) simulated output (SI).
    m : Measurement, optional
        Not used (kept for the CLI's call).
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    common, sec = common_sections(doc), compare_sections(doc)
    figs = ["## Figures", "", *_fig_overlay(out, doc, t, y, sims, _zoom_window(t, y, sims)),
            *_fig_error(out, doc, t, y, sims), *_fig_binned(out, doc), *_fig_correlation(out, doc, dt)]
    lines = [*_compare_header(doc), *common["warnings"], *common["vehicle"], *sec["fit"], *sec["side_by_side"],
             *sec["where_it_fails"], *common["data"], *figs]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")


# ------------------------------------------------------------------ fit
def fit_report(out: Path, doc: dict) -> None:
    """Write report.md of ``diagbench fit``.

    Parameters
    ----------
    out : Path
        Output folder (exists).
    doc : dict
        The fit document (``fit.json``).
    """
    common, sec = common_sections(doc), fit_sections(doc)
    lines = ["# diagbench fit", "", f"Data: `{doc.get('data_file', '?')}`; vehicle: `{doc.get('vehicle_file', '?')}`.",
             "", *common["warnings"], *common["vehicle"], "## Parameters", "", *sec["parameters"],
             "## Error before and after", "", *sec["nrmse"], *common["data"],
             "Standard errors assume white errors (Gauss-Newton covariance); treat them as a lower bound.",
             "The fitted vehicle is in `vehicle_fitted.yaml`.", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")


# ------------------------------------------------------------------ explain
def _fig_error_steps(out: Path, doc: dict) -> list[str]:
    hist = doc.get("error_history") or []
    if not hist:
        return []
    ax = new_axes(1, figsize=(8, 3.5))
    x = np.arange(len(hist))
    for k in SENSORS:
        ax.plot(x, [(h.get("signals") or {}).get(k, np.nan) for h in hist], "o-", label=k)
    ax.plot(x, [h.get("overall_nrmse", np.nan) for h in hist], "ks-", lw=2, label="overall")
    floor = (doc.get("noise_floor") or {}).get("overall_nrmse")
    if floor is not None:
        ax.axhline(floor, color="0.5", ls="--", lw=1, label="noise floor (overall)")
    ax.set_xticks(x)
    ax.set_xticklabels([h.get("model", "?") for h in hist], fontsize=8)
    ax.set_ylabel("held-out NRMSE [-]")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title("The error after each added effect", fontsize=9)
    _save(ax, out / "fig_error_steps.png")
    return ["![error after each step](fig_error_steps.png)", ""]


def _fig_ranking(out: Path, doc: dict) -> list[str]:
    rk = doc.get("ranking") or []
    if not rk:
        return []
    ax = ranking_plot(rk, verdict=doc.get("verdict"))  # title, legend of the colours, values on the bars
    _save(ax, out / "fig_ranking.png")
    return ["![ranking](fig_ranking.png)", ""]


def _explain_header(doc: dict) -> list[str]:
    b = doc.get("baseline") or {}
    logs = [x.get("data_file", "?") if isinstance(x, dict) else str(x) for x in doc.get("logs") or []]
    data = (f"{len(logs)} logs: " + ", ".join(f"`{x}`" for x in logs) if len(logs) > 1
            else f"`{doc.get('data_file', logs[0] if logs else '?')}`")
    floor = (doc.get("noise_floor") or {}).get("overall_nrmse")
    fmt = (lambda x: "-" if x is None else f"{x:.3f}")  # noqa: E731
    return ["# diagbench explain", "", f"Data: {data}; vehicle: `{doc.get('vehicle_file', '?')}` "
            f"(effects: {', '.join(b.get('effects') or []) or 'none'}).", "",
            f"Baseline held-out NRMSE **{fmt(b.get('overall_nrmse'))}**, noise floor estimate {fmt(floor)}, "
            f"excess {fmt(doc.get('excess_over_noise'))}.", "",
            f"**Verdict: {doc.get('verdict') or 'none'}** — {doc.get('advice', '')}.", ""]


def explain_report(out: Path, doc: dict) -> None:
    """Write report.md and the figures of ``diagbench explain``: ranking and the error after each added effect.

    Parameters
    ----------
    out : Path
        Output folder (exists).
    doc : dict
        The explain document (``explain.json``).
    """
    common, sec = common_sections(doc), explain_sections(doc)
    figs = [*_fig_error_steps(out, doc), *_fig_ranking(out, doc)]
    lines = [*_explain_header(doc), *common["warnings"], *common["vehicle"], "## Ranking (step 1)", "",
             *sec["ranking"], *sec["regimes"], *sec["validation"], *sec["history"], *common["data"], *figs,
             "The extended vehicle (input + verdicts with their fitted parameters) is in `vehicle_extended.yaml`.", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
