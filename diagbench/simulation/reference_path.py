"""Reference paths: a planar path sampled over arc length, and the projection of a vehicle onto it.

The projection is the nearest path sample within 2 m behind and 6 m ahead of the previous one
(:meth:`ReferencePath.project` with a hint).  A single run searches that window in Python
numbers; a batch looks at a few samples where each vehicle is expected and proves that no
other sample of the window is as near, or else searches the whole window
(:class:`_PathTables`, the lookup tables :class:`~diagbench.simulation.driver.PathFollower`
uses at every step).  Either way the numbers are those of ``project``, bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["ReferencePath", "DS"]

#: Arc-length spacing of the sampled reference paths [m].
DS = 0.1

#: Samples searched behind and ahead of the hint by :meth:`ReferencePath.project`
#: (the window is ``hint - _BACK`` to ``hint + _AHEAD - 1``).
_BACK, _AHEAD = int(2.0 / DS) + 1, int(6.0 / DS) + 1
#: point-sample distances computed at once by a whole-path search (bounds its memory)
_GLOBAL_BLOCK = 1 << 20


class ReferencePath:
    """A planar path sampled over arc length ``s`` (ISO axes, heading from +X, left positive).

    Beyond its last sample the path continues as a straight line along the final heading.

    Attributes
    ----------
    s, X, Y, heading, curvature : ndarray (M,)
        Arc length [m] (increasing), position [m], heading [rad] and curvature
        [1/m] (left turn positive) at each sample.
    cones : ndarray (K, 2)
        Cone positions (for plots and :meth:`cone_hits`); empty if none.
    gates : list of dict
        Coned sections ``{"name", "x_start", "x_end", "y_right", "y_left"}``.
    vehicle_width : float or None
        Body width the cones were laid out for [m].
    ds_max : float
        Largest sample spacing [m].

    Notes
    -----
    The constructor takes ``s, X, Y, heading, curvature`` (array_like (M,)) and
    optional ``cones``, ``gates`` and ``vehicle_width`` and stores them as the
    attributes above; :meth:`from_curvature` and :meth:`from_lateral` build one.
    """

    def __init__(self, s, X, Y, heading, curvature, cones=None, gates=(), vehicle_width=None):
        self.s, self.X, self.Y = (np.asarray(a, dtype=float) for a in (s, X, Y))
        self.heading, self.curvature = np.asarray(heading, float), np.asarray(curvature, float)
        self.cones = np.zeros((0, 2)) if cones is None else np.asarray(cones, dtype=float).reshape(-1, 2)
        self.gates, self.vehicle_width = list(gates), vehicle_width
        self.ds_max = float(np.max(np.diff(self.s)))
        self._fast = None  # _PathTables, built on the first PathFollower.command

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_fast"] = None  # the driver's tables: large, rebuilt on demand
        return state

    @classmethod
    def from_curvature(cls, length: float, kappa, **kw) -> "ReferencePath":
        """Integrate a curvature profile from the origin, heading 0.

        Parameters
        ----------
        length : float
            Path length [m]; sampled every :data:`DS`.
        kappa : callable
            Vectorised ``kappa(s)`` [1/m] of an arc-length array [m].
        **kw
            ``cones``, ``gates``, ``vehicle_width`` (see the class).

        Returns
        -------
        ReferencePath
        """
        s = np.linspace(0.0, length, int(math.ceil(length / DS)) + 1)
        k = kappa(s)
        h = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(s))])
        # Simpson-like midpoint heading for the position integral
        hm = 0.5 * (h[1:] + h[:-1]) + (k[:-1] - k[1:]) * np.diff(s) / 8.0
        dX, dY = np.cos(hm) * np.diff(s), np.sin(hm) * np.diff(s)
        X, Y = np.concatenate([[0.0], np.cumsum(dX)]), np.concatenate([[0.0], np.cumsum(dY)])
        return cls(s, X, Y, h, k, **kw)

    @classmethod
    def from_lateral(cls, x, y, dy, ddy, **kw) -> "ReferencePath":
        """A path ``y(x)`` given with its first and second derivatives on a fine x grid.

        Parameters
        ----------
        x : ndarray (M,)
            Increasing X positions [m] (fine enough for trapezoidal arc length).
        y, dy, ddy : ndarray (M,)
            Lateral position [m], slope ``dy/dx`` [-] and ``d2y/dx2`` [1/m].
        **kw
            ``cones``, ``gates``, ``vehicle_width`` (see the class).

        Returns
        -------
        ReferencePath
        """
        g = np.sqrt(1.0 + dy**2)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(x))])
        return cls(s, x, y, np.arctan(dy), ddy / g**3, **kw)

    @property
    def length(self) -> float:
        """Arc length of the last sample [m]."""
        return float(self.s[-1])

    def at(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pose and curvature at arc length(s) ``s``, straight extension past the end.

        Parameters
        ----------
        s : array_like
            Arc length [m].

        Returns
        -------
        X, Y : ndarray
            Position [m], shape of ``s``.
        heading : ndarray
            Heading [rad].
        curvature : ndarray
            Curvature [1/m] (0 past the end).
        """
        s = np.asarray(s, dtype=float)
        X, Y = self._position(s)
        return X, Y, np.interp(s, self.s, self.heading), self._curvature(s)

    def _position(self, s):
        """``at(s)[:2]`` for an arc-length array ``s``."""
        over = np.maximum(s - self.s[-1], 0.0)
        X = np.interp(s, self.s, self.X) + over * math.cos(self.heading[-1])
        Y = np.interp(s, self.s, self.Y) + over * math.sin(self.heading[-1])
        return X, Y

    def _curvature(self, s):
        """``at(s)[3]`` for an arc-length array ``s``."""
        return np.where(np.maximum(s - self.s[-1], 0.0) > 0, 0.0, np.interp(s, self.s, self.curvature))

    def _lookup(self) -> "_PathTables":
        """The driver's tables of this path (built on the first call)."""
        if getattr(self, "_fast", None) is None:  # (also a path pickled before the tables existed)
            self._fast = _PathTables(self)
        return self._fast

    def _local(self, X, Y, i):
        """Arc length and signed lateral offset of points relative to the tangent at sample i."""
        ex, ey = X - self.X[i], Y - self.Y[i]
        c, sn = np.cos(self.heading[i]), np.sin(self.heading[i])
        along, lat = ex * c + ey * sn, -ex * sn + ey * c
        s = self.s[i] + along
        # before the start the tangent extrapolation is fine; after the end too (straight extension)
        return s, lat

    def project(self, X, Y, hint=None):
        """Nearest point on the path.

        With ``hint`` (index array from a previous call) only a window around it is searched
        (fast, and unambiguous on paths that overlap themselves, such as repeated laps).

        Parameters
        ----------
        X, Y : array_like
            Positions [m], same shape.
        hint : ndarray of int, optional
            Sample indices from a previous call, shape of ``X``.

        Returns
        -------
        s : ndarray
            Arc length of the projection [m].
        lateral : ndarray
            Signed offset [m], > 0 = left of the path.
        index : ndarray of int
            Nearest sample (pass it as the next ``hint``).
        """
        X, Y = np.asarray(X, dtype=float), np.asarray(Y, dtype=float)
        i = self._nearest_global(X, Y) if hint is None else self._nearest_in_window(X, Y, hint)
        s, lat = self._local(X, Y, i)
        return s, lat, i

    def _nearest_global(self, X, Y):
        """Index of the nearest sample of the whole path (the first one on ties), in blocks of points.

        A search of every sample (numpy, no k-d tree: ``scipy.spatial`` would cost a run ~0.4 s of
        imports for the few points, the start poses, that are searched this way).
        """
        P = np.column_stack([np.ravel(X), np.ravel(Y)])
        out = np.empty(P.shape[0], dtype=np.intp)
        rows = max(1, _GLOBAL_BLOCK // max(self.s.size, 1))
        for a in range(0, P.shape[0], rows):
            px, py = P[a:a + rows, :1], P[a:a + rows, 1:]
            out[a:a + rows] = np.argmin((self.X - px) ** 2 + (self.Y - py) ** 2, axis=1)
        return out.reshape(np.shape(X))

    def _nearest_in_window(self, X, Y, hint):
        """Index of the nearest sample from ``hint - _BACK`` to ``hint + _AHEAD - 1`` (first one on ties).

        A point whose nearest window sample is the window's last one (it may have moved further)
        is searched over the whole path instead.
        """
        back, ahead = _BACK, _AHEAD
        cand = np.clip(np.asarray(hint)[..., None] + np.arange(-back, ahead), 0, self.s.size - 1)
        d2 = (self.X[cand] - X[..., None]) ** 2 + (self.Y[cand] - Y[..., None]) ** 2
        k = np.argmin(d2, axis=-1)
        i = np.take_along_axis(cand, k[..., None], axis=-1)[..., 0]
        lost = (k == ahead + back - 1) & (i < self.s.size - 1)
        if np.any(lost):  # moved more than the window: search globally for those
            i = i.copy()
            i[lost] = self._nearest_global(X[lost], Y[lost])
        return i

    def lateral_deviation(self, X, Y) -> np.ndarray:
        """Signed distance of trajectory points from the path.

        Parameters
        ----------
        X, Y : array_like
            Positions [m], same shape.

        Returns
        -------
        ndarray
            Offset [m], left positive, shape of ``X``.
        """
        return self.project(X, Y)[1]

    def cone_hits(self, X, Y, yaw, half_width=None, half_length=0.0) -> np.ndarray:
        """Number of cones touched by the vehicle footprint along trajectories ``(..., T)``.

        The footprint is a rectangle centred on (X, Y), aligned with ``yaw``, of half width
        ``half_width`` (default: half the layout's vehicle width) and half length ``half_length``
        (default 0: the cross-section through the reference point, swept between samples).

        Parameters
        ----------
        X, Y, yaw : array_like (..., T)
            Trajectories: position [m] and yaw angle [rad].
        half_width : float, optional
            Half width of the footprint [m].
        half_length : float
            Half length of the footprint [m].

        Returns
        -------
        ndarray of int, shape (...)
            Cones touched per trajectory.
        """
        X, Y, yaw = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (X, Y, yaw))
        hw = 0.5 * self.vehicle_width if half_width is None else float(half_width)
        step = np.hypot(np.diff(X, axis=-1), np.diff(Y, axis=-1))
        tol = half_length + 0.5 * (np.max(step, axis=-1, keepdims=True) if step.shape[-1] else 0.0)
        c, sn = np.cos(yaw), np.sin(yaw)
        hits = np.zeros(X.shape[:-1], dtype=int)
        for xc, yc in self.cones:
            ex, ey = xc - X, yc - Y
            dx, dy = ex * c + ey * sn, -ex * sn + ey * c
            hits += np.any((np.abs(dx) <= tol) & (np.abs(dy) <= hw), axis=-1)
        return hits


class _PathTables:
    """What :class:`PathFollower` looks up at every step: a path's samples, windows and bounds.

    :meth:`project` and :meth:`project_one` return what ``path.project(X, Y, hint)`` returns:
    the first nearest sample from ``hint - 21`` to ``hint + 60`` (the full window), with
    ``s`` and the lateral offset relative to its tangent.

    One run (:meth:`project_one`) searches the full window, a slice of the path.  A batch
    (:meth:`project`) searches a short window of :attr:`width` samples where each vehicle is
    expected (from ``start``, see :meth:`next_start`) and proves that no other sample of the
    full window is as near as the short window's nearest, ``m``.  With the vehicle at ``e =
    (a, l)`` from ``m`` (along and left of its tangent) and another sample at ``d`` from
    ``m``, ``|e - d|^2 - |e|^2 = |d|^2 - 2 e.d``, so the vehicle is nearer to ``m`` exactly
    when ``a alpha + l beta < 1/2``, where ``alpha + i beta = (d_a + i d_l) / |d|^2`` (``d``
    in the axes of the tangent).  Over the path (the samples ``m`` taken in so far,
    :attr:`upto`) and every lag from the short window's edges to the longest one, ``|alpha|
    <= A`` and ``|beta| <= B``: the test ``|a| A + |l| B < 1/2`` does not depend much on the
    vehicle's distance from the path (``beta`` is about half the curvature).  The runs that
    it cannot place (further than the short window from where they were expected, at the very
    ends of the path, more than about 100 m off it, or not finite) take the full window.

    Parameters
    ----------
    path : ReferencePath
    """

    #: Samples in the short search window (at most ``_BACK``, so that it stays inside the full window).
    width = 7
    #: The test's ``1/2``, less a margin far above the rounding of the distances compared.
    q_max = 0.5 - 1e-9
    #: Samples taken into the bounds beyond the furthest vehicle when it gets there (50 m of path) ...
    lead = 512
    #: ... in chunks of this many (their arrays, 128 x 80 lags, stay in the processor's cache).
    block = 128

    def __init__(self, path: ReferencePath):
        self.path, self.n = path, path.s.size
        cos, sin = np.cos(path.heading), np.sin(path.heading)
        #: per sample: X, Y, cos and sin of the heading, s
        self.pose = np.column_stack([path.X, path.Y, cos, sin, path.s])
        self.fast = self.n >= self.width  # (a shorter path: every batch takes the full window)
        self.X_win = self.Y_win = None  # X and Y of the short windows from each start (on the first extend)
        # per lag (index, 0 unused), behind (row 0) and ahead (row 1): the largest |alpha| and |beta| so far
        lags = _BACK + _AHEAD - 2  # the longest lag from a short window's sample to one of the full window
        self._alpha, self._beta = np.zeros((2, lags + 1)), np.zeros((2, lags + 1))
        self.upto = 0
        # the single run's copies (Python floats: cheaper to index one by one)
        self.s_list, self.X_list, self.Y_list = path.s.tolist(), path.X.tolist(), path.Y.tolist()
        self.cos_list, self.sin_list = cos.tolist(), sin.tolist()
        self.s_end = float(path.s[-1])
        self.cos_end, self.sin_end = math.cos(path.heading[-1]), math.sin(path.heading[-1])

    def extend(self, upto: int) -> None:
        """Take the pairs of samples ``m < upto`` (and any sample within the longest lag of it) into the bounds.

        By blocks of :attr:`block` samples ``q`` and all lags at once: the pair ``(q, q + lag)``
        is an ``ahead`` pair of ``m = q`` (the tangent at ``q``) and a ``behind`` pair of ``m =
        q + lag`` (the tangent there), so the blocks below ``upto`` hold every pair of every
        ``m < upto``.
        """
        lags, w = self._alpha.shape[1] - 1, self.width
        if self.X_win is None:  # (copies: taking rows of a contiguous array is several times faster)
            self.X_win, self.Y_win = (np.ascontiguousarray(sliding_window_view(x, w)) for x in (self.path.X,
                                                                                               self.path.Y))
        far = np.full(lags, self.pose[-1, 0] + 1e100)  # (pairs with no second sample: alpha, beta ~ 0)
        z = np.concatenate([self.pose[:, 0] + 1j * self.pose[:, 1], far])
        t = np.concatenate([self.pose[:, 2] + 1j * self.pose[:, 3], np.zeros(lags)])
        z_lag, t_lag = sliding_window_view(z, lags + 1)[:, 1:], sliding_window_view(t, lags + 1)[:, 1:]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # (coincident samples: never sure)
            for q0 in range(self.upto, min(upto, self.n), self.block):
                q1 = min(q0 + self.block, self.n)
                inv = 1.0 / (z_lag[q0:q1] - z[q0:q1, None])  # (block, lag - 1)
                for side, tangent in enumerate((t_lag[q0:q1], t[q0:q1, None])):  # behind (sign aside), ahead
                    r = np.abs((tangent * inv).view(float)).reshape(q1 - q0, lags, 2).max(axis=0)
                    self._alpha[side, 1:] = np.maximum(self._alpha[side, 1:], r[:, 0])  # (NaN stays NaN)
                    self._beta[side, 1:] = np.maximum(self._beta[side, 1:], r[:, 1])
                self.upto = q1
        # over this lag and all longer ones, then at each window position k of the nearest sample (the
        # first sample before the window is k + 1 behind, the first after it w - k ahead)
        alpha, beta = (np.maximum.accumulate(x[:, ::-1], axis=1)[:, ::-1] for x in (self._alpha, self._beta))
        k = np.arange(w)
        self.A, self.B = (np.maximum(x[0, k + 1], x[1, w - k]) for x in (alpha, beta))
        # |d|^2 >= 1 / (alpha^2 + beta^2): the vehicle's distance^2 must stay 1e6 times below it (rounding)
        d2_max = 1e6 / max(np.max(alpha[:, 1] ** 2 + beta[:, 1] ** 2), 1e-300)
        self.d2_max = float(d2_max) if np.isfinite(d2_max) else 0.0

    def next_start(self, i, hint):
        """Start of the next short windows (arrays): centred one more step of ``i - hint`` ahead of ``i``.

        Within the full window around ``i`` and within the path.
        """
        start = i - hint
        start -= self.width // 2
        np.minimum(np.maximum(start, 1 - _BACK, out=start), _AHEAD - 1 - self.width, out=start)
        start += i
        return np.minimum(np.maximum(start, 0, out=start), self.n - self.width, out=start)

    def next_start_one(self, i, hint) -> int:
        """:meth:`next_start` for one run (ints)."""
        w = self.width
        return min(max(i + min(max(i - hint - w // 2, 1 - _BACK), _AHEAD - 1 - w), 0), self.n - w)

    def project(self, X, Y, hint, start, rows):
        """``path.project(X, Y, hint)`` for arrays (n,), the short windows from ``start`` (``rows = arange(n)``)."""
        if not (self.fast and X.size):
            return self.path.project(X, Y, hint)
        if start.max() + self.width > self.upto:
            self.extend(start.max() + self.width + self.lead)
        # (``take`` rather than fancy indexing: several times faster on rows)
        dX, dY = self.X_win.take(start, axis=0), self.Y_win.take(start, axis=0)  # (n, width)
        dX -= X[:, None]
        dY -= Y[:, None]
        d2 = dX * dX + dY * dY
        k = np.argmin(d2, axis=1)
        i = start + k
        pose = self.pose.take(i, axis=0)
        ex, ey = X - pose[:, 0], Y - pose[:, 1]
        c, sn = pose[:, 2], pose[:, 3]
        along, lat = ex * c + ey * sn, -ex * sn + ey * c
        s = pose[:, 4] + along
        sure = ((np.abs(along) * self.A.take(k) + np.abs(lat) * self.B.take(k) < self.q_max)
                & (d2[rows, k] < self.d2_max))
        if not sure.all():
            j = ~sure
            s[j], lat[j], i[j] = self.path.project(X[j], Y[j], hint[j])
        return s, lat, i

    def project_one(self, x, y, hint):
        """``path.project(x, y, hint)`` for one run, in Python numbers: ``(s, lateral, index)``.

        The same candidates as ``path.project`` (``np.argmin`` takes the first nearest), as a
        slice of the path instead of an array of indices.
        """
        lo, hi = max(hint - _BACK, 0), min(hint + _AHEAD - 1, self.n - 1)
        dX, dY = self.path.X[lo:hi + 1] - x, self.path.Y[lo:hi + 1] - y
        i = lo + int(np.argmin(dX * dX + dY * dY))
        if i == hint + _AHEAD - 1 and i < self.n - 1:  # the window's last: it may have moved further
            i = int(self.path._nearest_global(np.array([x]), np.array([y]))[0])
        ex, ey, c, sn = x - self.X_list[i], y - self.Y_list[i], self.cos_list[i], self.sin_list[i]
        return self.s_list[i] + (ex * c + ey * sn), -ex * sn + ey * c, i
