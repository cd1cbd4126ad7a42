"""What the run report adds for the robust method: each residual next to its adaptive limit."""
from __future__ import annotations

import numpy as np

from diagbench.core.signals import DISPLAY_UNITS, SENSORS
from diagbench.diagnosis.residuals import RESIDUALS, SUMS
from diagbench.reporting.figures import pyplot
from diagbench.reporting.run_plots import OUTSIDE, shade_faults

__all__ = ["limits_plot", "robust_lines", "SETTLE"]

#: the start-up transient of the filters: the y range of :func:`limits_plot` is set from the data after it
SETTLE = 1.0  # [s]


def _settled_top(t, curves, settle: float = SETTLE) -> tuple:
    """The top of a y range that shows ``curves`` after the start-up (``t >= t[0] + settle``), and the peak before.

    A run shorter than five times ``settle`` skips its first fifth instead.  Returns ``(top, startup_peak,
    skip)``: ``top`` is 8 % above the largest value after the start-up (None: nothing to scale on);
    ``startup_peak`` is the largest value before it when that is above ``top`` (the part the axes clip),
    else None; ``skip`` the start-up's length [s].
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return None, None, 0.0
    skip = min(settle, 0.2 * (t[-1] - t[0]))
    late = t >= t[0] + skip
    data = np.vstack([np.asarray(c, dtype=float) for c in curves])
    after = data[:, late]
    after = after[np.isfinite(after)]
    if not after.size or after.max() <= 0:
        return None, None, skip
    top = 1.08 * float(after.max())
    early = data[:, ~late]
    early = early[np.isfinite(early)]
    peak = float(early.max()) if early.size else 0.0
    return top, (peak if peak > top else None), skip


def limits_plot(result, i: int = 0, axes=None):
    """Per sensor: its two residuals and their adaptive limits in the sensor's display unit.

    The y range is that of the curves after the filters' start-up (the first :data:`SETTLE` s):
    a start-up transient above it is clipped, and the axes say so with its peak.  Units:
    :data:`~diagbench.core.signals.DISPLAY_UNITS`.

    Parameters
    ----------
    result : BatchResult
        A robust-method batch (``result.residuals.limits`` set).
    i : int
        Index of the run.
    axes : sequence of 3 matplotlib Axes, optional
        ``None`` = a new pyplot figure.

    Returns
    -------
    sequence of matplotlib Axes
    """
    if axes is None:
        _, axes = pyplot().subplots(3, 1, figsize=(9, 7.5), sharex=True)
    lim = result.residuals.limits
    for ax, sensor in zip(axes, SENSORS):
        unit, scale = DISPLAY_UNITS[sensor].unit, DISPLAY_UNITS[sensor].scale
        curves = []
        for name, color in zip(SUMS[sensor], ("C0", "C1")):
            v, li = result.residuals.values[name][i] * scale, lim[name][i] * scale
            ax.plot(result.t, v, color=color, lw=1.0, label=name)
            ax.plot(result.t, li, color=color, lw=1.0, ls="--", label=f"{name} limit")
            curves += [v, li]
        shade_faults(ax, result)
        top, peak, skip = _settled_top(result.t, curves)
        if top is not None:
            ax.set_ylim(-0.03 * top, top)
        if peak is not None:
            ax.text(0.01, 0.96, f"start-up transient (first {skip:.2g} s) clipped: peak {peak:.3g} {unit}",
                    transform=ax.transAxes, ha="left", va="top", fontsize=7, bbox=dict(boxstyle="round", fc="white", ec="0.6", alpha=0.9))
        ax.set_ylabel(f"|residual| [{unit}]")
        ax.set_title(f"{sensor} residuals (measured - other observers' estimate) and their adaptive limits",
                     fontsize=9)
        ax.legend(**OUTSIDE)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return axes


def robust_lines(result, i: int = 0) -> list:
    """Markdown section: the method and, per residual, why it did or did not fire.

    Parameters
    ----------
    result : BatchResult
        A robust-method batch.
    i : int
        Index of the run.

    Returns
    -------
    list of str
        Markdown lines.
    """
    sc = result.scenario
    rb = sc.diagnosis.robust
    free = ~np.asarray(result.fault_active[i])
    lines = ["## Robust diagnosis: why each residual did or did not fire", "",
             f"Method `robust`: one extended Kalman filter per sensor on the nonlinear model (Magic Formula tyres), "
             f"and adaptive limits `{rb.get('k_sigma', 4):g} x std + floor` (std: the residual's own standard "
             "deviation, estimate uncertainty plus sensor noise), a bit "
             f"after {sc.diagnosis.persistence} samples above. The limit grows where the model's own uncertainty "
             "grows (at the tyre limit, in transients).", "",
             "| residual | limit: median, 99th percentile, max | peak residual / limit (fault-free) | first above limit [s] |",
             "|---|---|---|---|"]
    for name, (sensor, _) in RESIDUALS.items():
        unit, scale = DISPLAY_UNITS[sensor].unit, DISPLAY_UNITS[sensor].scale
        v, lim = result.residuals.values[name][i], result.residuals.limits[name][i]
        m = v / lim
        peak = float(m[free].max()) if free.any() else float("nan")
        above = np.flatnonzero(m > 1.0)
        first = f"{result.t[above[0]]:.2f}" if above.size else "never"
        q = np.percentile(lim, [50, 99]) * scale
        lines.append(f"| {name} | {q[0]:.3g}, {q[1]:.3g}, {lim.max() * scale:.3g} {unit} | {peak:.2f} | {first} |")
    lines.append("")
    return lines
