"""Plots of the comparison results (drawing only; the numbers come from :mod:`.metrics`).

Every function takes ``ax=None``: without an axes a new :class:`matplotlib.figure.Figure`
on the Agg canvas is made (no pyplot, no display needed; save with
``ax.figure.savefig(path)``).  Each returns the axes it drew on.

The functions draw the numbers they are given: the caller converts to display
units (deg/s for rates, m/s² for a_y, s for time) and names the unit in the labels.
Correlation lags are drawn in seconds.
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["new_axes", "overlay_plot", "error_plot", "lag_seconds", "correlation_plot", "binned_error_plot"]


def new_axes(nrows: int = 1, figsize=(8.0, 3.0)):
    """A new Agg figure with ``nrows`` stacked axes (one axes if ``nrows == 1``).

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
    fig = Figure(figsize=(figsize[0], figsize[1] * nrows), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, squeeze=False)[:, 0]
    return axes[0] if nrows == 1 else list(axes)


def _none_to_nan(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def overlay_plot(t, meas, models: dict, ax=None, label: str = "measurement", ylabel: str = ""):
    """Measurement and one or more model outputs over time.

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
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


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
