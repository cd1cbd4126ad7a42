"""The numba kernel of :func:`~.rolling.rolling_base_mad` (imported only for long signals: importing numba
costs a few tenths of a second).  ``median`` takes NaN-free values as numpy does: the middle one, or the mean
of the two middle ones."""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["base_mad"]


@numba.njit(cache=True, nogil=True)
def median(buf, n):
    """Median of ``buf[:n]`` (sorted in place); NaN when ``n`` is 0."""
    for i in range(1, n):  # insertion sort of the n values kept
        v, j = buf[i], i - 1
        while j >= 0 and buf[j] > v:
            buf[j + 1] = buf[j]
            j -= 1
        buf[j + 1] = v
    if n == 0:
        return np.nan
    k = n // 2
    return buf[k] if n % 2 else (buf[k - 1] + buf[k]) / 2.0


@numba.njit(cache=True, nogil=True)
def window(xp, a, m, slope, off0, centre, buf):
    """``buf`` <- the non-NaN of ``xp[a:a+m] - slope * (off0 + j)`` (``|... - centre|`` unless centre is NaN);
    returns how many."""
    n = 0
    for j in range(m):
        d = xp[a + j] - slope * (off0 + j)
        if centre == centre:
            d = abs(d - centre)
        if d == d:
            buf[n] = d
            n += 1
    return n


@numba.njit(cache=True, nogil=True)
def base_mad(xp, half, base, mad):
    """Fill ``base`` and ``mad`` (T,) from the edge-padded signal ``xp`` (T + 2 half,)."""
    w, nan = 2 * half + 1, np.nan
    buf = np.empty(w)
    big = np.finfo(np.float64).max
    for i in range(xp.size - 2 * half):
        hi = median(buf, window(xp, i + half + 1, half, 0.0, 0.0, nan, buf))
        lo = median(buf, window(xp, i, half, 0.0, 0.0, nan, buf))
        s = (hi - lo) / (half + 1)
        s = 0.0 if s != s else min(max(s, -big), big)  # np.nan_to_num
        b = median(buf, window(xp, i, w, s, -half, nan, buf))
        base[i] = b
        mad[i] = median(buf, window(xp, i, w, s, -half, b, buf)) if b == b else nan
    return 0

