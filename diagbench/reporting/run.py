"""Run reports: summary.json, a Markdown report with figures, a CSV of every signal.

Computing is apart from drawing: the ``*_plot(result, ax=None)`` functions
draw from a :class:`~diagbench.simulation.pipeline.BatchResult`; :func:`write_run_outputs`
writes everything into a staging folder and moves it into place, so an output
folder is written whole or not at all.

matplotlib is imported only when a figure is drawn (it takes a third of a
second to import): :func:`write_run_outputs` draws on figures outside pyplot
(Agg canvas); the ``*_plot`` functions called without axes open a pyplot
figure (pyplot then starts on the Agg backend, unless it was imported before).
The figures' margins come from :func:`fit_margins` (font metrics, no draw)
rather than ``tight_layout``, which costs about one more draw of each figure.
"""
from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

from diagbench.reporting.outputs import atomic_output_dir  # noqa: F401  (part of this module's API)
from diagbench.reporting.outputs_check import check_output  # noqa: F401  (part of this module's API)
from diagbench.core.signals import DISPLAY_UNITS
from diagbench.diagnosis.residuals import DECISIONS, SENSORS
from diagbench.diagnosis.validity import validity_report

__all__ = ["summary_dict", "write_run_outputs", "sensors_plot", "signatures_plot", "plant_vs_linear_plot",
           "residual_margin_plot", "trajectory_plot", "atomic_output_dir", "check_output", "fit_margins"]

#: the y label of each sensor's axes: its name and display unit
LABEL = {s: f"{name} [{DISPLAY_UNITS[s].unit}]" for s, name in (("ay", "a_y"), ("yaw_rate", "yaw rate"),
                                                                 ("roll_rate", "roll rate"))}
OBS = {"ay": "a_y-based", "yaw_rate": "yaw-rate-based", "roll_rate": "roll-rate-based"}
# matplotlib writes its version and a date into PNG metadata by default; drop them for reproducible files
PNG_META = {"Software": None}
FAULT_LABEL = "fault active"
FAULT_STYLE = dict(color="tab:red", alpha=0.08, lw=0)
#: the margin plot's y range starts here (log axis); smaller margins are drawn on the bottom edge
MARGIN_FLOOR = 0.05
#: legend placed right of the axes, never over the traces
OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)


def summary_dict(result, i: int = 0) -> dict:
    """The ``summary.json`` mapping of run ``i``.

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.pipeline.BatchResult`).
    i : int
        Index of the run.

    Returns
    -------
    dict
        ``scenario``, ``scenario_file``, ``faults``, the run's metrics
        (:func:`~diagbench.diagnosis.metrics.run_metrics`), ``validity``
        (:func:`~diagbench.diagnosis.validity.validity_report`),
        ``residual_peaks_fault_free`` (residual / threshold) and ``settings``.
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
    }


def _fault_free_peaks(result, i):
    """Peak residual / threshold over the fault-free part of the run (1.0 = threshold)."""
    free = ~result.fault_active[i]
    out = {}
    for k, v in result.residuals.margin().items():
        out[k] = round(float(v[i][free].max()), 4) if free.any() else None
    return out


def _shade_faults(ax, result):
    """Shade every fault window; the first span carries the legend entry ``fault active``."""
    for n, f in enumerate(result.faults):
        end = f.end if f.end is not None else result.t[-1]
        ax.axvspan(f.start, end, label=FAULT_LABEL if n == 0 else "_nolegend_", **FAULT_STYLE)


def sensors_plot(result, i: int = 0, axes=None):
    """Sensor (solid) vs the two observer estimates of it (paper figures 8, 9, 12).

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.pipeline.BatchResult`).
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
        _, axes = _pyplot().subplots(3, 1, figsize=(9, 7.5), sharex=True)
    t = result.t
    for j, s in enumerate(SENSORS):
        ax = axes[j]
        ax.plot(t, result.measured[s][i] * DISPLAY_UNITS[s].scale, "k-", lw=1.0, label=f"{s} sensor")
        styles = iter([":", "--"])
        for a, obs in enumerate(SENSORS):
            if a != j:
                ax.plot(t, result.estimates[i, :, a, j] * DISPLAY_UNITS[s].scale, next(styles), lw=1.3, label=f"{OBS[obs]} observer")
        _shade_faults(ax, result)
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
        A simulated batch (:class:`~diagbench.simulation.pipeline.BatchResult`).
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
        _, axes = _pyplot().subplots(4, 1, figsize=(9, 7), sharex=True)
    t = result.t
    for ax, (s, lab) in zip(axes, (("yaw_rate", "Y1+Y2"), ("roll_rate", "R1+R2"), ("ay", "L1+L2"))):
        ax.step(t, result.residuals.sums[s][i], where="post", lw=1.2)
        ax.set_ylim(-0.2, 2.3)
        ax.set_yticks([0, 1, 2])
        ax.set_ylabel(lab)
        _shade_faults(ax, result)
        ax.grid(alpha=0.3)
    ax = axes[3]
    ax.step(t, result.residuals.decision[i], where="post", color="tab:red", lw=1.2)
    ax.set_yticks(range(len(DECISIONS)))
    ax.set_yticklabels(DECISIONS, fontsize=7)
    ax.set_ylabel("decision")
    _shade_faults(ax, result)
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
        A simulated batch (:class:`~diagbench.simulation.pipeline.BatchResult`).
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
        _, axes = _pyplot().subplots(3, 1, figsize=(9, 7.5), sharex=True)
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
        A simulated batch (:class:`~diagbench.simulation.pipeline.BatchResult`).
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
        _, ax = _pyplot().subplots(figsize=(9, 3.5))
    peak = 1.0
    for k, v in result.residuals.margin().items():
        y = np.asarray(v[i], dtype=float)
        finite = y[np.isfinite(y)]
        if finite.size:
            peak = max(peak, float(finite.max()))
        ax.plot(result.t, np.maximum(y, MARGIN_FLOOR), lw=1.0, label=k)
    what = "threshold" if result.residuals.limits is None else "adaptive limit"
    ax.axhline(1.0, color="k", ls="--", lw=0.9, label=f"{what} = 1")
    _shade_faults(ax, result)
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
        A simulated batch (:class:`~diagbench.simulation.pipeline.BatchResult`).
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
        _, ax = _pyplot().subplots(figsize=(8, 3))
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


def _pyplot():
    """``matplotlib.pyplot``, imported on first use; a first import starts it on the Agg backend."""
    if "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(nrows: int = 1, ncols: int = 1, figsize=None, **kwargs):
    """A new figure outside pyplot (Agg canvas) and its axes, as ``plt.subplots`` returns them.

    Parameters
    ----------
    nrows, ncols : int
        The grid of axes.
    figsize : (float, float), optional
        Figure size [inches].
    **kwargs
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex`` ...).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : matplotlib Axes or array of Axes
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kwargs)


class _TextSizes:
    """Sizes [pixels] of single texts as :class:`~matplotlib.text.Text` lays them out, memoised.

    Parameters
    ----------
    renderer : matplotlib renderer
        Gives the font metrics (``get_text_width_height_descent``).
    """

    def __init__(self, renderer):
        self.renderer = renderer
        self._seen = {}

    def __call__(self, text: str, prop) -> tuple:
        """``(width, height, descent)`` of ``text`` in the font ``prop``: each line at least as high as "lp"."""
        key = (text, prop)
        if key not in self._seen:
            from matplotlib import cbook, rcParams

            tex = "TeX" if rcParams["text.usetex"] else False
            math = bool(cbook.is_math_text(text))
            lines = [text] if math else text.split("\n")
            _, h, d = self._metrics("lp", prop, tex)
            w = 0.0
            for line in lines:
                lw, lh, ld = self._metrics(line, prop, tex or math)
                w, h, d = max(w, lw), max(h, lh), max(d, ld)
            self._seen[key] = (w, h * (1.0 + 1.2 * (len(lines) - 1)), d)
        return self._seen[key]

    def _metrics(self, text, prop, ismath):
        key = (text, prop, ismath)
        if key not in self._seen:
            self._seen[key] = self.renderer.get_text_width_height_descent(text, prop, ismath=ismath)
        return self._seen[key]


def _tick_labels(axis, sizes):
    """The tick labels the next draw of ``axis`` shows, found without drawing (from its locators and formatters).

    Parameters
    ----------
    axis : matplotlib.axis.Axis
    sizes : _TextSizes

    Returns
    -------
    frac : ndarray
        Each label's place along the axes (0 to 1).
    width, below, above : ndarray
        Each label's width, and its extent below and above its tick [pixels], taken as horizontal.
    low, high : bool
        Labels shown left of / below the axes (``label1``), right of / above them (``label2``).
    offset, marks : float
        Distance of the labels from the axes' edge and length of the tick marks outside it [pixels].
    """
    lo, hi = axis.get_view_interval()
    tr = axis.get_transform()
    t_lo, t_hi = (float(v) for v in tr.transform(np.array([lo, hi], dtype=float)))
    frac, width, below, above = [], [], [], []
    low = high = False
    offset = marks = 0.0
    px = sizes.renderer.points_to_pixels
    for ticks, locator, formatter in ((axis.majorTicks, axis.get_major_locator(), axis.get_major_formatter()),
                                      (axis.minorTicks, axis.get_minor_locator(), axis.get_minor_formatter())):
        locs = np.asarray(locator(), dtype=float)
        if not locs.size:
            continue
        tick = ticks[0]
        if tick.tick1line.get_visible() or tick.tick2line.get_visible():
            marks = max(marks, px(tick.get_tick_padding()))
        show1, show2 = tick.label1.get_visible(), tick.label2.get_visible()
        if not (show1 or show2):
            continue
        labels = formatter.format_ticks(locs)  # as the draw does: every location, then those in view
        low, high = low or show1, high or show2
        offset = max(offset, px(tick.get_pad() + tick.get_tick_padding()))
        prop = tick.label1.get_fontproperties()
        baseline = tick.label1.get_verticalalignment() == "center_baseline"
        with np.errstate(all="ignore"):
            f = (np.asarray(tr.transform(locs), dtype=float) - t_lo) / (t_hi - t_lo)
        for fi, text in zip(f, labels):
            if text and np.isfinite(fi) and -1e-10 <= fi <= 1.0 + 1e-10:
                w, h, d = sizes(text, prop)
                up = (h - d) / 2 if baseline else h / 2
                frac.append(fi)
                width.append(w)
                below.append(h - up)
                above.append(up)
    return (np.array(frac), np.array(width), np.array(below), np.array(above), low, high, offset, marks)


def _overhang(ax, sizes) -> np.ndarray:
    """How far [pixels] the tick marks, labels, titles and an outside legend of ``ax`` reach beyond its frame.

    Parameters
    ----------
    ax : matplotlib Axes
    sizes : _TextSizes

    Returns
    -------
    ndarray (4,)
        Left, right, bottom, top (negative: inside the frame).
    """
    renderer, px = sizes.renderer, sizes.renderer.points_to_pixels
    box = ax.bbox
    out = np.zeros(4)
    yax, xax = ax.yaxis, ax.xaxis
    if yax.get_visible():
        frac, w, below, above, low, high, offset, marks = _tick_labels(yax, sizes)
        ticks = offset + (w.max() if w.size else 0.0)
        lab = yax.label
        shown = lab.get_visible() and lab.get_text()
        lab_w = lab.get_window_extent(renderer).width + px(yax.labelpad) if shown else 0.0
        on_left = yax.get_label_position() == "left"
        out[0] = max(out[0], marks, (ticks if low else 0.0) + (lab_w if on_left else 0.0))
        out[1] = max(out[1], (ticks if high else 0.0) + (0.0 if on_left else lab_w))
        if frac.size:  # the labels next to the bottom and top edges stick out by half their height
            out[2] = max(out[2], float(np.max(below - frac * box.height)))
            out[3] = max(out[3], float(np.max(above - (1.0 - frac) * box.height)))
        text = yax.get_major_formatter().get_offset()
        if text:  # e.g. "1e3" above the axis
            out[3] = max(out[3], px(3.0) + sizes(text, yax.offsetText.get_fontproperties())[1])
    x_top = 0.0
    if xax.get_visible():
        frac, w, below, above, low, high, offset, marks = _tick_labels(xax, sizes)
        h = below + above
        ticks = offset + (h.max() if h.size else 0.0)
        lab = xax.label
        shown = lab.get_visible() and lab.get_text()
        lab_h = lab.get_window_extent(renderer).height + px(xax.labelpad) if shown else 0.0
        at_bottom = xax.get_label_position() == "bottom"
        text = xax.get_major_formatter().get_offset()  # e.g. "1e3" below the axis' right end
        off_h = sizes(text, xax.offsetText.get_fontproperties())[1] + px(3.0) if text else 0.0
        x_top = ticks if high else 0.0
        out[2] = max(out[2], marks, (ticks if low else 0.0) + max(lab_h if at_bottom else 0.0, off_h))
        out[3] = max(out[3], x_top + (0.0 if at_bottom else lab_h))
        if frac.size:  # the labels next to the left and right edges stick out by half their width
            out[0] = max(out[0], float(np.max(w / 2 - frac * box.width)))
            out[1] = max(out[1], float(np.max(w / 2 - (1.0 - frac) * box.width)))
    for title in (ax.title, getattr(ax, "_left_title", None), getattr(ax, "_right_title", None)):
        if title is not None and title.get_visible() and title.get_text():
            # the draw puts it above the top tick labels, if any (Axes._update_title_position)
            out[3] = max(out[3], title.get_window_extent(renderer).y1 - box.y1 + x_top)
    leg = ax.get_legend()
    if leg is not None and leg.get_visible() and leg.get_bbox_to_anchor() is not ax.bbox:  # else inside the axes
        lb = leg.get_window_extent(renderer)
        out = np.maximum(out, [box.x0 - lb.x0, lb.x1 - box.x1, box.y0 - lb.y0, lb.y1 - box.y1])
    return out


def fit_margins(fig, pad: float = 1.08, passes: int = 2) -> None:
    """Set the margins and spacing of the axes of ``fig`` so that every label, title and legend fits.

    The rules of ``tight_layout`` (``pad`` font sizes of space at the figure's
    edges and between neighbouring axes) applied to text sizes taken from the
    font metrics and the tick locators and formatters, without drawing the
    figure (``tight_layout`` costs about one more draw).  A second pass
    measures again with the axes in their new place (the number of ticks
    depends on the axes' size).  For axes on one grid (``fig.subplots``) with
    horizontal tick labels; the axes keep their place if the texts leave no
    room.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (Agg canvas, or any canvas that can measure text).
    pad : float
        Space at the edges and between axes, in font sizes.
    passes : int
        Measure-and-place rounds.
    """
    from matplotlib import rcParams

    axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_subplotspec() is not None]
    if not axes:
        return
    get = getattr(fig.canvas, "get_renderer", None)  # Agg canvases; other backends: the figure's own
    renderer = get() if get is not None else fig._get_renderer()
    sizes = _TextSizes(renderer)
    W, H = fig.bbox.width, fig.bbox.height
    space = pad * rcParams["font.size"] / 72.0 * fig.dpi  # pixels
    nrows, ncols = axes[0].get_subplotspec().get_gridspec().get_geometry()
    for _ in range(passes):
        left, right = np.zeros((nrows, ncols + 1)), np.zeros((nrows, ncols + 1))
        bottom, top = np.zeros((nrows + 1, ncols)), np.zeros((nrows + 1, ncols))
        for ax in axes:
            ss = ax.get_subplotspec()
            rows, cols = ss.rowspan, ss.colspan
            lf, rt, bt, tp = _overhang(ax, sizes)
            left[rows, cols.start] = np.maximum(left[rows, cols.start], lf)
            right[rows, cols.stop] = np.maximum(right[rows, cols.stop], rt)
            top[rows.start, cols] = np.maximum(top[rows.start, cols], tp)
            bottom[rows.stop, cols] = np.maximum(bottom[rows.stop, cols], bt)
        hs, vs = left + right, top + bottom  # at each boundary between columns / rows
        ml = (max(hs[:, 0].max(), 0.0) + space) / W
        mr = (max(hs[:, -1].max(), 0.0) + space) / W
        mb = (max(vs[-1].max(), 0.0) + space) / H
        mt = (max(vs[0].max(), 0.0) + space) / H
        sup = getattr(fig, "_suptitle", None)  # what tight_layout reads (Figure.get_suptitle: matplotlib >= 3.8)
        if sup is not None and sup.get_visible() and sup.get_text():
            mt += (sup.get_window_extent(renderer).height + space) / H
        kw = dict(left=ml, right=1.0 - mr, bottom=mb, top=1.0 - mt)
        if ncols > 1:
            gap = (hs[:, 1:-1].max() + space) / W
            width = (1.0 - ml - mr - gap * (ncols - 1)) / ncols
            kw["wspace"] = gap / width if width > 0 else None
        if nrows > 1:
            gap = (vs[1:-1].max() + space) / H
            height = (1.0 - mt - mb - gap * (nrows - 1)) / nrows
            kw["hspace"] = gap / height if height > 0 else None
        if ml + mr >= 1.0 or mb + mt >= 1.0 or None in kw.values():
            return
        fig.subplots_adjust(**kw)


def _save(fig, path):
    """Lay out ``fig`` (:func:`fit_margins`), write it as a PNG without metadata (reproducible) and close it."""
    fit_margins(fig)
    fig.savefig(path, dpi=110, metadata=PNG_META)
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:  # a pyplot figure: free it (a figure made by _figure is simply dropped)
        plt.close(fig)


def _named_decisions(signals: dict) -> dict:
    """``signals`` with the ``decision`` column as names (:data:`~diagbench.diagnosis.residuals.DECISIONS`)."""
    if "decision" in signals:
        codes = np.asarray(signals["decision"]).astype(int)
        signals = {**signals, "decision": [DECISIONS[c] for c in codes]}
    return signals


def _csv_text(signals: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(signals)
    w.writerow(names)
    cols = [np.asarray(signals[n]) for n in names]
    for row in zip(*cols):
        w.writerow([f"{x:.9g}" if isinstance(x, (float, np.floating)) else str(x) for x in row])
    return buf.getvalue()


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
        + ("thresholds: " + ", ".join(f"{s} {_threshold_text(s, sc.diagnosis.thresholds[s])}" for s in SENSORS)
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
        f"| peak lateral acceleration | {summary['max_lateral_accel']:.2f} m/s² ({summary['max_lateral_accel'] / 9.80665:.2f} g) |",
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
        from diagbench.reporting.robust import robust_lines

        lines += robust_lines(result, i)
    peaks = summary["residual_peaks_fault_free"]
    lines += [f"## Fault-free residual peaks (residual / {'threshold' if result.residuals.limits is None else 'limit'})", "",
              "| " + " | ".join(peaks) + " |", "|" + "---|" * len(peaks),
              "| " + " | ".join("-" if x is None else f"{x:.2f}" for x in peaks.values()) + " |", ""]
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


def _threshold_text(sensor: str, value: float) -> str:
    """A threshold as stored (SI) and, for angular rates, in deg/s: ``0.07 rad/s (4.01 deg/s)``."""
    if sensor == "ay":
        return f"{value:.3g} m/s²"
    return f"{value:.3g} rad/s ({value * DISPLAY_UNITS[sensor].scale:.3g} deg/s)"


def _fmt(x, unit):
    return "-" if x is None else f"{x:.3f} {unit}"


def write_run_outputs(result, out: str | Path, i: int = 0, force: bool = False) -> dict:
    """Write ``summary.json``, ``report.md``, figures and ``signals.csv`` of run ``i`` into ``out``.

    All files are written at once (:class:`atomic_output_dir`).

    Parameters
    ----------
    result : BatchResult
        A simulated batch (:class:`~diagbench.simulation.pipeline.BatchResult`).
    out : str or Path
        Output folder (created if needed).
    i : int
        Index of the run.
    force : bool
        Replace an existing non-empty ``out`` whole.

    Returns
    -------
    dict
        The summary written (:func:`summary_dict`).

    Raises
    ------
    ConfigError
        ``out`` cannot be written (:func:`check_output`).
    """
    summary = summary_dict(result, i)
    figs = {
        "Sensors and observer estimates": "fig_sensors_observers.png",
        "Residual signatures": "fig_signatures.png",
        "Plant vs. linear 3-DOF model": "fig_plant_vs_linear.png",
        "Residuals relative to thresholds": "fig_residual_margins.png",
        "Trajectory": "fig_trajectory.png",
    }
    with atomic_output_dir(out, force=force) as tmp:
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=False) + "\n", encoding="utf-8")
        (tmp / "signals.csv").write_text(_csv_text(_named_decisions(result.run_signals(i))), encoding="utf-8")
        fig, axes = _figure(3, 1, figsize=(9, 7.5), sharex=True)
        sensors_plot(result, i, axes)
        _save(fig, tmp / figs["Sensors and observer estimates"])
        fig, axes = _figure(4, 1, figsize=(9, 7), sharex=True)
        signatures_plot(result, i, axes)
        _save(fig, tmp / figs["Residual signatures"])
        fig, axes = _figure(3, 1, figsize=(9, 7.5), sharex=True)
        plant_vs_linear_plot(result, i, axes)
        _save(fig, tmp / figs["Plant vs. linear 3-DOF model"])
        fig, ax = _figure(figsize=(9, 3.5))
        residual_margin_plot(result, i, ax)
        _save(fig, tmp / figs["Residuals relative to thresholds"])
        fig, ax = _figure(figsize=(8, 3))
        trajectory_plot(result, i, ax)
        _save(fig, tmp / figs["Trajectory"])
        if result.residuals.limits is not None:
            from diagbench.reporting.robust import limits_plot

            figs["Residuals and their adaptive limits"] = "fig_adaptive_limits.png"
            fig, axes = _figure(3, 1, figsize=(9, 7.5), sharex=True)
            limits_plot(result, i, axes)
            _save(fig, tmp / figs["Residuals and their adaptive limits"])
        (tmp / "report.md").write_text(_markdown(summary, result, figs, i), encoding="utf-8")
    return summary
