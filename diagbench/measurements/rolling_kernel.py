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
def spread(buf, n, b):
    """Median of ``|buf[:n] - b|`` for ``buf[:n]`` sorted and ``b`` its median: the two runs of distances
    (below ``b``, above it) are each sorted, so merging them up to the middle gives it without a sort."""
    k = n // 2  # buf[:k] <= b <= buf[k:]  (b is the middle value or the mean of the two middle ones)
    i, j = k - 1, k
    prev = cur = 0.0
    for _ in range(k + 1):
        left = abs(buf[i] - b) if i >= 0 else np.inf
        right = abs(buf[j] - b) if j < n else np.inf
        prev = cur
        if left <= right:
            cur, i = left, i - 1
        else:
            cur, j = right, j + 1
    return cur if n % 2 else (prev + cur) / 2.0


@numba.njit(cache=True, nogil=True)
def base_mad(xp, half, base, mad):
    """Fill ``base`` and ``mad`` (T,) from the edge-padded signal ``xp`` (T + 2 half,)."""
    w, nan = 2 * half + 1, np.nan
    buf = np.empty(w)
    big = np.finfo(np.float64).max
    halves = np.empty(xp.size - half + 1)  # median of xp[j:j+half]: the left half of row j, the right of j-half-1
    for j in range(halves.size):
        halves[j] = median(buf, window(xp, j, half, 0.0, 0.0, nan, buf))
    for i in range(xp.size - 2 * half):
        s = (halves[i + half + 1] - halves[i]) / (half + 1)
        s = 0.0 if s != s else min(max(s, -big), big)  # np.nan_to_num
        n = window(xp, i, w, s, -half, nan, buf)
        b = median(buf, n)
        base[i] = b
        mad[i] = spread(buf, n, b) if n else nan
    return 0
