"""The detrended rolling median and MAD of :func:`~.quality.find_spikes`, one pass and no window copies.

:func:`rolling_base_mad` gives, for each sample ``i`` and its window ``w`` (``2 h + 1`` samples of the
signal padded with its edge values, NaN for a non-finite value)::

    s_i    = (median(w[h+1:]) - median(w[:h])) / (h + 1)        robust slope of the window
    d_ij   = w_j - s_i * (j - h)                                  the window detrended
    base_i = median_j d_ij,    mad_i = median_j |d_ij - base_i|

exactly as numpy computes them over a ``(T, 2h+1)`` sliding view: the same operations in the same order,
the median of an even count the mean of the two middle values, NaNs ignored when the signal has any
(``np.nanmedian``), else not (``np.median``).  Compiled with numba (cached) for long signals; numpy over
blocks of rows otherwise, so that memory stays a few times the signal's, not ``2h + 1`` times.
"""
from __future__ import annotations

import warnings

import numpy as np

__all__ = ["rolling_base_mad", "COMPILED_FROM"]

#: signals at least this long use the compiled kernel (shorter ones do not pay for importing numba)
COMPILED_FROM = 50_000
_BLOCK = 65_536  #: rows of the sliding view at a time in the numpy path
_kernel = None


def _median(a: np.ndarray) -> np.ndarray:
    if np.isnan(a).any():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmedian(a, axis=1)
    return np.median(a, axis=1)


def _numpy(xp: np.ndarray, half: int, block: int) -> tuple[np.ndarray, np.ndarray]:
    """The numpy computation, ``block`` rows of the sliding view at a time."""
    n = xp.size - 2 * half
    base, mad = np.empty(n), np.empty(n)
    offs = np.arange(-half, half + 1, dtype=float)
    view = np.lib.stride_tricks.sliding_window_view(xp, 2 * half + 1)
    for a in range(0, n, block):
        v = view[a:a + block]
        slope = (_median(v[:, half + 1:]) - _median(v[:, :half])) / (half + 1)
        det = v - np.nan_to_num(slope)[:, None] * offs
        base[a:a + block] = b = _median(det)
        mad[a:a + block] = _median(np.abs(det - b[:, None]))
    return base, mad


def _compile():
    """The numba kernel (:mod:`.rolling_kernel`, compiled on first use and cached on disk), or None without numba."""
    global _kernel
    if _kernel is None:
        try:
            from diagbench.measurements.rolling_kernel import base_mad
        except ImportError:  # pragma: no cover - numba is a dependency; numpy then does it
            _kernel = False
        else:
            _kernel = base_mad
    return _kernel or None


def rolling_base_mad(x: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray]:
    """Detrended rolling median and MAD of each sample's window (the module docstring's ``base`` and ``mad``).

    Parameters
    ----------
    x : ndarray (T,)
        The signal, NaN where it is not finite.
    half : int
        Half window [samples]; the window is ``2 half + 1`` samples, the signal padded with its edge values.

    Returns
    -------
    base, mad : ndarray (T,)
        NaN where a window holds no number.
    """
    x = np.asarray(x, dtype=float)
    xp = np.pad(x, half, mode="edge")
    big = x.size and max(float(np.nanmax(xp)), -float(np.nanmin(xp))) > 1e300
    kernel = _compile() if x.size >= COMPILED_FROM and not big else None
    if kernel is None:  # short (one block: numpy exactly as it always did), or beyond where the two agree
        return _numpy(xp, half, x.size if x.size < COMPILED_FROM else _BLOCK)
    base, mad = np.empty(x.size), np.empty(x.size)
    kernel(xp, half, base, mad)
    return base, mad
