"""Plots of the comparison results (drawing only; the numbers come from :mod:`diagbench.validation.metrics`).

Every function takes ``ax=None``: without an axes a new :class:`matplotlib.figure.Figure`
on the Agg canvas is made (:func:`new_axes`; no pyplot, no display needed; save with
:func:`~diagbench.reporting.figures.save_figure`).  Each returns the axes it drew on.

The functions draw the numbers they are given: the caller converts to display
units (deg/s for rates, m/s² for a_y, s for time) and names the unit in the labels.
Correlation lags are drawn in seconds.
"""
from __future__ import annotations

import numpy as np

from diagbench.reporting.figures import new_figure

__all__ = ["new_axes", "overlay_plot", "error_plot", "lag_seconds", "correlation_plot", "binned_error_plot",
           "ranking_plot", "OUTSIDE"]

#: a legend right of the axes, never over the data (the layout makes room for it)
OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize="small")


def new_axes(nrows: int = 1, figsize=(8.0, 3.0)):
    """A new Agg figure (:func:`~diagbench.reporting.figures.new_figure`) with ``nrows`` stacked axes.

    Parameters
    ----------
    nrows : int
        Number of axes, stacked vertically.
    figsize : (float, float)
        Width and height of *one* axes row [inch].

    Returns
    -------
    matplotlib Axes or list of them
        One axes if ``nrows == 1``, else a list of ``nrows``.
    """
    _, axes = new_figure(nrows, 1, figsize=(figsize[0], figsize[1] * nrows), squeeze=False)
    axes = axes[:, 0]
    return axes[0] if nrows == 1 else list(axes)


def _none_to_nan(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def overlay_plot(t, meas, models: dict, ax=None, label: str = "measurement", ylabel: str = ""):
    """Measurement and one or more model outputs over time (legend above the axes, outside the data).

    Stacked panels of one figure with the same entries share the legend above the first panel.

    Parameters
    ----------
    t : array_like (N,)
        Times [s].
    meas : array_like (N,)
        Measured signal (black).
    models : dict
        Legend label -> (N,) model output.
    ax : matplotlib Axes, optional
        Axes to draw on; ``None`` = :func:`new_axes`.
    label : str
        Legend label of the measurement.
    ylabel : str
        Y-axis label (give the unit).

    Returns
    -------
    matplotlib Axes
        The axes drawn on.
    """
    ax = ax if ax is not None else new_axes()
    ax.plot(t, meas, color="k", lw=1.2, label=label)
    for name, y in models.items():
        ax.plot(t, y, lw=1.0, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    _legend_above(ax)
    ax.grid(True, alpha=0.3)
    return ax


def _legend_above(ax) -> None:
    """A legend above the axes, outside the data; none when another axes of the figure shows the same entries.

    The traces of an overlay fill their window, so a legend inside covers them; stacked panels of the
    same measurement and models share the legend above the first one.
    """
    handles, labels = ax.get_legend_handles_labels()
    for other in ax.figure.axes:
        leg = other.get_legend()
        if other is not ax and leg is not None and [t.get_text() for t in leg.get_texts()] == labels:
            return
    ncol = len(labels) if sum(len(x) for x in labels) <= 100 else 1
    ax.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 1.01), ncol=max(ncol, 1),
              borderaxespad=0.0, fontsize="small", frameon=False)


def error_plot(t, err, intervals=(), ax=None, tolerance=None, ylabel: str = "error (meas - model)"):
    """Error over time, the tolerance as dashed lines and the failure intervals shaded.

    Parameters
    ----------
    t : array_like (N,)
        Times [s].
    err : array_like (N,)
        Error ``y - yhat``.
    intervals : sequence of dict
        :func:`~diagbench.validation.metrics.failure_intervals` (peaks marked ``x``).
    ax : matplotlib Axes, optional
        Axes to draw on; ``None`` = :func:`new_axes`.
    tolerance : float, optional
        Drawn at ``±tolerance``; ``None`` = no lines.
    ylabel : str
        Y-axis label.

    Returns
    -------
    matplotlib Axes
        The axes drawn on.
    """
    ax = ax if ax is not None else new_axes()
    ax.plot(t, err, color="C3", lw=1.0, label="error")
    if tolerance is not None:
        for s in (1, -1):
            ax.axhline(s * float(tolerance), color="k", ls="--", lw=0.8)
    for i, iv in enumerate(intervals):
        ax.axvspan(iv["start"], iv["end"], color="C1", alpha=0.25, label="fails" if i == 0 else None)
        ax.plot([iv["peak_time"]], [iv.get("peak_error", iv["peak_abs_error"])], "kx", ms=5)
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


def _stem(ax, lags, values, band, title, xlabel="lag [s]"):
    values = _none_to_nan(values)
    ax.vlines(lags, 0.0, values, color="C0", lw=1.2)
    ax.plot(lags, values, "o", color="C0", ms=3)
    if band is not None:
        for s in (1, -1):
            ax.axhline(s * band, color="C3", ls="--", lw=0.8)
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_title(title, fontsize="medium")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("correlation [-]")
    ax.grid(True, alpha=0.3)


def lag_seconds(resid_result: dict, dt: float | None = None):
    """The lags of a correlation result in seconds, or in samples when no step is known.

    Parameters
    ----------
    resid_result : dict
        Result of :func:`~diagbench.validation.metrics.resid_correlation` (or its JSON
        form); its ``lags_s`` are used when present.
    dt : float, optional
        Sample period [s]; used when the result has no ``lags_s`` (``dt * lags``).

    Returns
    -------
    lags : ndarray
        The lag of each correlation value.
    unit : str
        ``"s"``, or ``"samples"`` for a result without ``lags_s`` and no ``dt``.
    """
    if resid_result.get("lags_s") is not None:
        return np.asarray(resid_result["lags_s"], dtype=float), "s"
    lags = np.asarray(resid_result["lags"], dtype=float)
    return (lags * float(dt), "s") if dt is not None else (lags, "samples")


def correlation_plot(resid_result: dict, ax=None, which=None, dt: float | None = None):
    """Stem plots of a :func:`~diagbench.validation.metrics.resid_correlation` result.

    ``which=None`` draws the autocorrelation and every cross-correlation (``ax`` must
    then be None or a sequence of ``1 + len(cross)`` axes); ``which="auto"`` or an input
    name draws that one panel.  The 99 % bands are dashed.  The x axis is the lag in
    seconds (:func:`lag_seconds`).

    Parameters
    ----------
    resid_result : dict
        Result of ``resid_correlation`` (or its JSON form).
    ax : matplotlib Axes or sequence of them, optional
        ``None`` = new axes.
    which : str, optional
        ``"auto"``, an input name, or ``None`` for all panels.
    dt : float, optional
        Sample period [s], for an old result without ``lags_s``.

    Returns
    -------
    matplotlib Axes or list of them
        One axes if ``which`` is given, else the list of all panels.

    Raises
    ------
    ValueError
        The number of axes given does not match the panels.
    """
    lags, unit = lag_seconds(resid_result, dt)
    xlabel = f"lag [{unit}]"
    cross = resid_result.get("cross", {})
    panels = ["auto", *cross] if which is None else [which]
    if ax is None:
        axes = new_axes(len(panels))
        axes = axes if isinstance(axes, list) else [axes]
    else:
        axes = list(ax) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
    if len(axes) != len(panels):
        raise ValueError(f"correlation_plot: {len(panels)} panels need {len(panels)} axes, got {len(axes)}")
    for a, name in zip(axes, panels):
        if name == "auto":
            _stem(a, lags, resid_result["auto"], resid_result.get("band99"), "residual autocorrelation", xlabel)
        else:
            band = resid_result.get("cross_band99", {}).get(name, resid_result.get("band99"))
            _stem(a, lags, cross[name], band, f"cross-correlation e(t), {name}(t - lag)", xlabel)
    return axes[0] if which is not None else axes


def binned_error_plot(binned, ax=None, name: str | None = None, metric: str = "rmse", xlabel: str | None = None,
                      scale: float = 1.0, ylabel: str | None = None, xscale: float = 1.0):
    """Bars of ``rmse`` (or ``bias``) per operating-point bin, bin counts written above.

    Parameters
    ----------
    binned : list of dict or dict
        One variable's list of bins, or the dict of
        :func:`~diagbench.validation.metrics.binned_errors` together with ``name``.
    ax : matplotlib Axes, optional
        Axes to draw on; ``None`` = :func:`new_axes`.
    name : str, optional
        Variable to draw when ``binned`` is a dict; also the default x label.
    metric : str
        ``"rmse"`` or ``"bias"``.
    xlabel : str, optional
        X-axis label; default ``name``.
    scale : float
        Factor from the result's unit (SI) to the displayed one (e.g. ``180/pi``
        for deg/s).
    ylabel : str, optional
        Y-axis label (give the unit); default ``metric``.
    xscale : float
        Factor on the bin edges (e.g. ``3.6`` for speed in km/h).

    Returns
    -------
    matplotlib Axes
        The axes drawn on.
    """
    rows = binned[name] if isinstance(binned, dict) else binned
    ax = ax if ax is not None else new_axes()
    lo = np.array([r["lo"] for r in rows], dtype=float) * xscale
    hi = np.array([r["hi"] for r in rows], dtype=float) * xscale
    val = _none_to_nan([r[metric] for r in rows]) * scale
    ax.bar(lo, np.nan_to_num(val), width=hi - lo, align="edge", color="C0", edgecolor="k", alpha=0.7)
    top = np.nanmax(np.abs(val)) if np.isfinite(val).any() else 1.0
    for l0, h0, v, r in zip(lo, hi, val, rows):
        ax.text(0.5 * (l0 + h0), (0.0 if not np.isfinite(v) else v) + 0.02 * top, f"n={r['count']}",
                ha="center", va="bottom", fontsize="x-small")
    ax.set_xlabel(xlabel or (name or "operating point"))
    ax.set_ylabel(ylabel or metric)
    ax.grid(True, axis="y", alpha=0.3)
    return ax


#: bar colours of :func:`ranking_plot`
RANK_COLORS = {"significant": "tab:green", "not significant": "0.7"}


def ranking_plot(rows, ax=None, verdict: str | None = None, title: str | None = None):
    """Horizontal bars of each candidate's held-out error reduction, best on top, with a title and a legend.

    Green bars are candidates significant out of sample, grey ones are not; a hatched bar (and
    "negligible" after its value) is an effect below the size that matters (``negligible``); the
    verdict's bar is outlined in black.  Each bar carries its value.

    Parameters
    ----------
    rows : list of dict
        The ``ranking`` of the explain document (``effect``, ``error_reduction``, ``significant``,
        optional ``negligible``), in rank order.
    ax : matplotlib Axes, optional
        Axes to draw on; ``None`` = :func:`new_axes`.
    verdict : str, optional
        The effect chosen (outlined and named in the title).
    title : str, optional
        The title; default: what is ranked and the verdict.

    Returns
    -------
    matplotlib Axes
        The axes drawn on.
    """
    from matplotlib.patches import Patch

    ax = ax if ax is not None else new_axes(1, figsize=(8.0, 3.5))
    rows = list(rows)[::-1]  # barh draws bottom-up: the best on top
    names = [r["effect"] for r in rows]
    val = np.array([100.0 * (r.get("error_reduction") or 0.0) for r in rows], dtype=float)
    sig = [bool(r.get("significant")) for r in rows]
    small = [bool(r.get("negligible")) for r in rows]
    bars = ax.barh(names, val, color=[RANK_COLORS["significant" if g else "not significant"] for g in sig],
                   edgecolor=["k" if n == verdict else "none" for n in names],
                   linewidth=[1.5 if n == verdict else 0.0 for n in names])
    for b, neg in zip(bars, small):
        if neg:
            b.set_hatch("///")
            b.set_edgecolor("0.45")
    span = max(float(np.abs(val).max(initial=0.0)), 1.0)
    for y, (v, neg) in enumerate(zip(val, small)):
        text = f"{(v if abs(v) >= 0.05 else 0.0):.1f} %" + (" (negligible)" if neg else "")
        left = v < -0.15 * span  # a clearly negative bar: its value left of it, else right of zero
        ax.text((v - 0.01 * span) if left else (max(v, 0.0) + 0.01 * span), y, text, va="center",
                ha="right" if left else "left", fontsize="x-small")
    lo = min(0.0, float(val.min(initial=0.0)))
    ax.set_xlim(lo - (0.3 * span if lo < -0.15 * span else 0.02 * span), float(val.max(initial=0.0)) + 0.14 * span)
    ax.axvline(0.0, color="0.3", lw=0.6)
    ax.set_xlabel("error reduction on held-out data, 1 - NRMSE_with / NRMSE_baseline [%]")
    ax.tick_params(axis="y", labelsize="small")
    ax.grid(True, axis="x", alpha=0.3)
    handles = [Patch(color=RANK_COLORS["significant"], label="significant out of sample"),
               Patch(color=RANK_COLORS["not significant"], label="not significant")]
    if any(small):
        handles.append(Patch(facecolor="0.7", edgecolor="0.45", hatch="///", label="negligible effect size"))
    if verdict in names:
        handles.append(Patch(facecolor="white", edgecolor="k", linewidth=1.5, label=f"verdict: {verdict}"))
    ax.legend(handles=handles, **OUTSIDE)
    ax.set_title(title or "Candidate effects ranked by held-out error\n(each added alone to the baseline; "
                 + (f"verdict: {verdict})" if verdict else "no verdict)"), fontsize="medium")
    return ax
