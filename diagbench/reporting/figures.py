"""The one figure convention of every report: pyplot access, figure creation, layout and saving.

Every figure diagbench writes is made here and saved here: a figure outside
pyplot on the Agg canvas (:func:`new_figure`), laid out by :func:`fit_margins`
(the rules of ``tight_layout`` from the font metrics, without a draw) and
written as a PNG at :data:`DPI` without the matplotlib version and date in its
metadata (:func:`save_figure`, :func:`png_bytes`: reproducible files).

matplotlib is imported only when a figure is made (it takes a third of a second
to import), and nothing here selects a backend at import: :func:`pyplot` starts
pyplot on the Agg backend on its first import, for the ``*_plot`` functions
called without axes (interactive use), unless pyplot was imported before.
"""
from __future__ import annotations

import io
import sys

import numpy as np

__all__ = ["DPI", "PNG_META", "pyplot", "new_figure", "fit_margins", "save_figure", "png_bytes"]

#: the resolution of every PNG written [dots per inch]
DPI = 110
# matplotlib writes its version and a date into PNG metadata by default; drop them for reproducible files
#: PNG metadata of every figure written (no ``Software`` entry)
PNG_META = {"Software": None}


def pyplot():
    """``matplotlib.pyplot``, imported on first use; a first import starts it on the Agg backend.

    Returns
    -------
    module
        ``matplotlib.pyplot``.
    """
    if "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def new_figure(nrows: int = 1, ncols: int = 1, figsize=None, **kwargs):
    """A new figure outside pyplot (Agg canvas) and its axes, as ``plt.subplots`` returns them.

    Parameters
    ----------
    nrows, ncols : int
        The grid of axes.
    figsize : (float, float), optional
        Figure size [inches].
    **kwargs
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``squeeze`` ...).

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


def _close(fig) -> None:
    """Free a pyplot figure (a figure made by :func:`new_figure` is simply dropped)."""
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close(fig)


def save_figure(fig, path) -> None:
    """Lay out ``fig`` (:func:`fit_margins`), write it as a PNG at :data:`DPI` without metadata and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure of :func:`new_figure` or a pyplot figure.
    path : str or Path
        The PNG file.
    """
    fit_margins(fig)
    fig.savefig(path, dpi=DPI, metadata=PNG_META)
    _close(fig)


def png_bytes(fig) -> bytes:
    """The PNG file :func:`save_figure` would write, as bytes (for an atomic write); ``fig`` is closed.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure of :func:`new_figure` or a pyplot figure.

    Returns
    -------
    bytes
    """
    buf = io.BytesIO()
    fit_margins(fig)
    fig.savefig(buf, format="png", dpi=DPI, metadata=PNG_META)
    _close(fig)
    return buf.getvalue()
