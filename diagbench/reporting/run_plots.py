"""The run report's figures: sensors and observer estimates, residual signatures, the plant against the
linear model, residual margins and the driven path, each drawn from a
:class:`~diagbench.simulation.batch_result.BatchResult` (``*_plot(result, i, axes=None)``).

Drawing only: the ``*_plot`` functions draw on the axes given (``write_run_outputs``
and ``diagnose`` give axes of :func:`~diagbench.reporting.figures.new_figure`) or,
without axes, on a new pyplot figure (:func:`~diagbench.reporting.figures.pyplot`).
Sensor signals are shown in :data:`~diagbench.core.signals.DISPLAY_UNITS`.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.signals import DISPLAY_UNITS
from diagbench.diagnosis.residuals import DECISIONS, SENSORS
from diagbench.reporting.figures import pyplot

__all__ = ["sensors_plot", "signatures_plot", "plant_vs_linear_plot", "residual_margin_plot", "trajectory_plot",
           "shade_faults", "OUTSIDE", "FAULT_LABEL", "FAULT_STYLE", "MARGIN_FLOOR"]

#: the y label of each sensor's axes: its name and display unit
LABEL = {s: f"{name} [{DISPLAY_UNITS[s].unit}]" for s, name in (("ay", "a_y"), ("yaw_rate", "yaw rate"),
                                                                 ("roll_rate", "roll rate"))}
OBS = {"ay": "a_y-based", "yaw_rate": "yaw-rate-based", "roll_rate": "roll-rate-based"}
FAULT_LABEL = "fault active"
FAULT_STYLE = dict(color="tab:red", alpha=0.08, lw=0)
#: the margin plot's y range starts here (log axis); smaller margins are drawn on the bottom edge
MARGIN_FLOOR = 0.05
#: legend placed right of the axes, never over the traces
OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)


def shade_faults(ax, result) -> None:
    """Shade every fault window; the first span carries the legend entry ``fault active``.

    Parameters
    ----------
    ax : matplotlib Axes
    result : BatchResult
        Its ``faults`` (``start``, ``end``) and ``t``.
    """
    for n, f in enumerate(result.faults):
        end = f.end if f.end is not None else result.t[-1]
        ax.axvspan(f.start, end, label=FAULT_LABEL if n == 0 else "_nolegend_", **FAULT_STYLE)


def sensors_plot(result, i: int = 0, axes=None):
    """Sensor (solid) vs the two observer estimates of it (paper figures 8, 9, 12).

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.batch_result.BatchResult`).
    i : int
        Index of the run.
    axes : sequence of 3 matplotlib Axes, optional
        One per sensor; ``None`` = a new pyplot figure.

    Returns
    -------
    sequence of matplotlib Axes
        The axes drawn on.
    """
    if axes is None:
        _, axes = pyplot().subplots(3, 1, figsize=(9, 7.5), sharex=True)
    t = result.t
    for j, s in enumerate(SENSORS):
        ax = axes[j]
        ax.plot(t, result.measured[s][i] * DISPLAY_UNITS[s].scale, "k-", lw=1.0, label=f"{s} sensor")
        styles = iter([":", "--"])
        for a, obs in enumerate(SENSORS):
            if a != j:
                ax.plot(t, result.estimates[i, :, a, j] * DISPLAY_UNITS[s].scale, next(styles), lw=1.3, label=f"{OBS[obs]} observer")
        shade_faults(ax, result)
        ax.set_ylabel(LABEL[s])
        ax.legend(**OUTSIDE)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("Sensors (solid) and observer estimates")
    return axes


def signatures_plot(result, i: int = 0, axes=None):
    """Residual sums Y1+Y2, R1+R2, L1+L2 and the decision over time (paper figures 10, 13).

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.batch_result.BatchResult`).
    i : int
        Index of the run.
    axes : sequence of 4 matplotlib Axes, optional
        ``None`` = a new pyplot figure.

    Returns
    -------
    sequence of matplotlib Axes
        The axes drawn on.
    """
    if axes is None:
        _, axes = pyplot().subplots(4, 1, figsize=(9, 7), sharex=True)
    t = result.t
    for ax, (s, lab) in zip(axes, (("yaw_rate", "Y1+Y2"), ("roll_rate", "R1+R2"), ("ay", "L1+L2"))):
        ax.step(t, result.residuals.sums[s][i], where="post", lw=1.2)
        ax.set_ylim(-0.2, 2.3)
        ax.set_yticks([0, 1, 2])
        ax.set_ylabel(lab)
        shade_faults(ax, result)
        ax.grid(alpha=0.3)
    ax = axes[3]
    ax.step(t, result.residuals.decision[i], where="post", color="tab:red", lw=1.2)
    ax.set_yticks(range(len(DECISIONS)))
    ax.set_yticklabels(DECISIONS, fontsize=7)
    ax.set_ylabel("decision")
    shade_faults(ax, result)
    ax.grid(alpha=0.3)
    if result.faults:
        from matplotlib.patches import Patch

        axes[0].legend(handles=[Patch(label=FAULT_LABEL, **FAULT_STYLE)], **OUTSIDE)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("Residual signatures")
    return axes


def plant_vs_linear_plot(result, i: int = 0, axes=None):
    """Nonlinear plant (solid) vs linear 3-DOF model with the same steer and speed (paper figures 7, 11).

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.batch_result.BatchResult`).
    i : int
        Index of the run.
    axes : sequence of 3 matplotlib Axes, optional
        One per sensor signal; ``None`` = a new pyplot figure.

    Returns
    -------
    sequence of matplotlib Axes
        The axes drawn on.
    """
    if axes is None:
        _, axes = pyplot().subplots(3, 1, figsize=(9, 7.5), sharex=True)
    t = result.t
    for ax, s in zip(axes, SENSORS):
        ax.plot(t, result.true[s][i] * DISPLAY_UNITS[s].scale, "k-", lw=1.0, label="plant (nonlinear)")
        if result.linear is not None:
            ax.plot(t, result.linear[s][i] * DISPLAY_UNITS[s].scale, ":", color="tab:blue", lw=1.5, label="linear 3-DOF model")
        ax.set_ylabel(LABEL[s])
        ax.legend(**OUTSIDE)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("Plant and linear 3-DOF model, same steer input")
    return axes


def residual_margin_plot(result, i: int = 0, ax=None):
    """Every residual divided by its threshold (1 = threshold), log scale with plain ticks.

    Ticks at 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, ... are labelled as plain
    numbers; margins below 0.05 are drawn on the bottom edge.  The legend
    (residuals, the threshold line, the fault window) sits right of the axes.

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.batch_result.BatchResult`).
    i : int
        Index of the run.
    ax : matplotlib Axes, optional
        ``None`` = a new pyplot figure.

    Returns
    -------
    matplotlib Axes
        The axes drawn on.
    """
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    if ax is None:
        _, ax = pyplot().subplots(figsize=(9, 3.5))
    peak = 1.0
    for k, v in result.residuals.margin().items():
        y = np.asarray(v[i], dtype=float)
        finite = y[np.isfinite(y)]
        if finite.size:
            peak = max(peak, float(finite.max()))
        ax.plot(result.t, np.maximum(y, MARGIN_FLOOR), lw=1.0, label=k)
    what = "threshold" if result.residuals.limits is None else "adaptive limit"
    ax.axhline(1.0, color="k", ls="--", lw=0.9, label=f"{what} = 1")
    shade_faults(ax, result)
    ax.set_yscale("log")
    top = 10 ** np.ceil(np.log10(peak * 1.2) + 1e-9)
    ax.set_ylim(MARGIN_FLOOR, max(top, 2.0))
    ticks = [m * 10.0 ** e for e in range(-2, int(np.log10(top)) + 1) for m in (1, 2, 5)]
    ax.yaxis.set_major_locator(FixedLocator([t for t in ticks if MARGIN_FLOOR <= t <= top * 1.001]))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_ylabel(f"residual / {what}")
    ax.set_xlabel("time [s]")
    ax.set_title(f"Residuals relative to their {what}s (above 1 = residual bit set)")
    ax.legend(**OUTSIDE)
    ax.grid(alpha=0.3)
    return ax


def trajectory_plot(result, i: int = 0, ax=None):
    """Driven path of the CG [m], the reference path and the cones of a lane change, if any.

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.batch_result.BatchResult`).
    i : int
        Index of the run.
    ax : matplotlib Axes, optional
        ``None`` = a new pyplot figure.

    Returns
    -------
    matplotlib Axes
        The axes drawn on.
    """
    if ax is None:
        _, ax = pyplot().subplots(figsize=(8, 3))
    path = getattr(result.scenario.maneuver, "path", None)
    if path is not None:
        cones = getattr(path, "cones", None)
        if cones is not None and len(cones):
            c = np.asarray(cones)
            ax.plot(c[:, 0], c[:, 1], "^", color="tab:orange", ms=4, label="cones")
        ax.plot(path.X, path.Y, "--", color="0.6", lw=0.8, label="reference")
    if "X" in result.position:
        X = result.position["X"][i]
        ax.plot(X, result.position["Y"][i], "k-", lw=1.0, label="vehicle CG")
        ax.set_xlim(min(X.min(), 0.0) - 5.0, X.max() + 5.0)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return ax
