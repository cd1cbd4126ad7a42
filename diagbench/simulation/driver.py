"""Reference paths and the closed-loop driver: preview path follower with understeer compensation and a response delay.

At every plant step the driver projects the vehicle reference point onto the path (arc length
``s``), takes the preview point P at ``s + max(preview_time * v, min_preview)`` and computes the
curvature of the arc that joins the vehicle, tangent to its heading, to P (pure pursuit)::

    kappa_pp(pose) = 2 y_P / (x_P^2 + y_P^2)          (P in the axes of that pose)
    delta = (L + K v^2) * kappa                        (road-wheel angle; K = understeer gradient)

With ``anticipation`` (default) the driver also knows the road ahead: ``kappa = kappa_path(s +
v * delay) + kappa_pp(vehicle) - kappa_pp(path pose at s)``, i.e. the path curvature one delay
ahead plus the pure-pursuit correction of the vehicle's offset and heading error (zero when the
vehicle is on the path).  Plain pure pursuit (``anticipation: false``) cuts corners by an
amount that grows with the preview distance (about 0.6-0.8 m in the ISO lane change with a 1 s
preview).  The command reaches the road wheels through a pure delay of ``round(delay / dt)``
samples (the driver response time the paper measured).  Everything is batched over ``n``
independent runs; there is no loop over the batch.

The projection is the nearest path sample within 2 m behind and 6 m ahead of the previous one
(:meth:`ReferencePath.project` with a hint).  A single run searches that window in Python
numbers; a batch looks at a few samples where each vehicle is expected and proves that no
other sample of the window is as near, or else searches the whole window
(:class:`_PathTables`).  Either way the numbers are those of ``project``, bit for bit.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Mapping

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.spatial import cKDTree

from vehicle_models.kernel.steer import delay_step

try:  # what np.interp calls once it has checked its arguments (a single run makes thousands of calls)
    from numpy._core.multiarray import interp as _interp
except ImportError:  # pragma: no cover - another numpy layout
    _interp = np.interp
from vehicle_models.lti import DeadTime

from diagbench.core.errors import ConfigError
from diagbench.core.schema import Field, read_mapping

__all__ = ["ReferencePath", "DriverParams", "DRIVER_FIELDS", "PathFollower", "DS"]

#: Arc-length spacing of the sampled reference paths [m].
DS = 0.1

#: Samples searched behind and ahead of the hint by :meth:`ReferencePath.project`
#: (the window is ``hint - _BACK`` to ``hint + _AHEAD - 1``).
_BACK, _AHEAD = int(2.0 / DS) + 1, int(6.0 / DS) + 1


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
        self._tree = None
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
        """Index of the nearest sample of the whole path (k-d tree)."""
        if self._tree is None:
            self._tree = cKDTree(np.column_stack([self.X, self.Y]))
        _, i = self._tree.query(np.column_stack([X.ravel(), Y.ravel()]))
        return np.asarray(i).reshape(X.shape)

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


def _bool(value, at):
    if not isinstance(value, bool):
        raise ConfigError(f"{at}: expected true or false, got {value!r}")
    return value


DRIVER_FIELDS: dict[str, Field] = {
    "delay": Field("time", default=0.15, minimum=0.0, maximum=2.0, doc="driver response delay [s]"),
    "preview_time": Field("time", default=1.0, positive=True, maximum=10.0, doc="preview distance / speed [s]"),
    "min_preview": Field("length", default=5.0, positive=True, doc="shortest preview distance [m]"),
    "anticipation": Field(None, default=True, convert=_bool,
                          doc="add the path curvature one delay ahead (false: plain pure pursuit)"),
    "rate": Field("frequency", default=100.0, minimum=10.0, maximum=20000.0,
                  doc="driver update rate [Hz]; the command is held between updates"),
}


@dataclass(frozen=True)
class DriverParams:
    """Driver model parameters (SI); see :data:`DRIVER_FIELDS`.

    Parameters
    ----------
    delay : float
        Driver response delay [s].
    preview_time : float
        Preview distance divided by speed [s].
    min_preview : float
        Shortest preview distance [m].
    anticipation : bool
        Add the path curvature one delay ahead (False: plain pure pursuit).
    rate : float
        Driver update rate [Hz]; the command is held between updates.
    """

    delay: float = 0.15
    preview_time: float = 1.0
    min_preview: float = 5.0
    anticipation: bool = True
    rate: float = 100.0

    @classmethod
    def from_config(cls, data: Mapping | None, where: str = "driver") -> "DriverParams":
        """Strictly read a ``driver:`` mapping (units allowed).

        Parameters
        ----------
        data : mapping or None
            Keys of :data:`DRIVER_FIELDS`; ``None`` = defaults.
        where : str
            Location for error messages.

        Returns
        -------
        DriverParams

        Raises
        ------
        ConfigError
            Unknown key, bad unit or value out of bounds.
        """
        return cls(**read_mapping(data, DRIVER_FIELDS, where))

    def to_dict(self) -> dict:
        """The parameters as a plain mapping.

        Returns
        -------
        dict
            Field -> value, SI floats (``anticipation`` a bool).
        """
        return {k: (v if isinstance(v, bool) else float(v)) for k, v in asdict(self).items()}


def _arc_curvature(ex, ey, yaw):
    """Curvature of the arc tangent to ``yaw`` at the origin through the point (ex, ey)."""
    c, sn = np.cos(yaw), np.sin(yaw)
    xp, yp = ex * c + ey * sn, -ex * sn + ey * c
    return 2.0 * yp / np.maximum(xp**2 + yp**2, 1e-9)


def _same_runs(*arrays) -> bool:
    """Whether each array (n,) holds one value, bit for bit (so -0.0 differs from 0.0)."""
    for a in arrays:
        bits = a.view(np.int64) if a.dtype.kind == "f" else a
        if bits[0] != bits[-1] or not (bits == bits[0]).all():
            return False
    return True


def _arc_curvature_one(ex, ey, yaw):
    """:func:`_arc_curvature` of Python floats (numpy's cosine and sine, as for arrays)."""
    c, sn = float(np.cos(yaw)), float(np.sin(yaw))
    xp, yp = ex * c + ey * sn, -ex * sn + ey * c
    return 2.0 * yp / max(xp * xp + yp * yp, 1e-9)


class PathFollower:
    """Preview (pure-pursuit) driver for a :class:`~diagbench.simulation.maneuvers.ReferencePath`.

    Parameters
    ----------
    path : ReferencePath
        The path to follow.
    params : DriverParams or None
        ``None`` = defaults.
    wheelbase : float
        L [m].
    understeer_gradient : float
        K [rad/(m/s^2)], e.g. ``VehicleParams.understeer_gradient``.
    dt : float
        Plant step [s]; :meth:`command` must be called exactly once per step.
    n_batch : int
        Number of runs.

    Attributes
    ----------
    n_delay : int
        Delay in samples, ``round(delay / dt)``.
    s, lateral_error, preview_curvature : ndarray (n,)
        From the last :meth:`command`: path position, signed offset left of the path and the
        curvature command before the delay line.
    """

    def __init__(self, path, params: DriverParams | None, wheelbase: float, understeer_gradient: float,
                 dt: float, n_batch: int = 1):
        if not dt > 0:
            raise ValueError("dt must be > 0")
        self.path, self.params = path, params or DriverParams()
        self.wheelbase, self.understeer_gradient = float(wheelbase), float(understeer_gradient)
        self.dt, self.n_batch = float(dt), int(n_batch)
        self.n_delay = int(round(self.params.delay / self.dt))
        self._delay = DeadTime(self.n_delay * self.dt, self.dt, self.n_batch, fill=0.0)
        self._tables, self._rows = None, np.arange(self.n_batch)  # the path's tables: fetched at the first step
        self.reset()

    def reset(self) -> None:
        """Forget the path position and empty the delay line (zero steer)."""
        self._delay.reset(0.0)
        # nearest path sample (an int for one run) and, for a batch, the next short search windows' start
        self._hint = self._start = None
        self._same = False  # whether the runs' path positions are known to be the same
        self.s, self.lateral_error, self.preview_curvature = (np.zeros(self.n_batch) for _ in range(3))

    def _b(self, a) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        return a if a.shape == (self.n_batch,) else np.broadcast_to(a, (self.n_batch,))

    def command(self, t, X, Y, yaw, speed) -> np.ndarray:
        """Road-wheel steer command for the current poses.

        ``t`` is not used (the update rate is one call per plant step); it is accepted so that
        time-aware drivers can share the signature.

        Parameters
        ----------
        t : float
            Plant time [s] (unused).
        X, Y : float or array_like (n,)
            Position of the vehicle reference point [m].
        yaw : float or array_like (n,)
            Yaw angle [rad].
        speed : float or array_like (n,)
            Speed [m/s].

        Returns
        -------
        ndarray (n,)
            Road-wheel angle [rad], delayed by ``n_delay`` steps.

        Notes
        -----
        A single run (``n_batch == 1``) is computed in Python floats, and so is a batch whose
        runs are all the same run (same poses, speed and path position, bit for bit:
        ``simulate``'s runs differ only in their sensor noise), once for all; any other batch
        in arrays.  Both take the same operations in the same order as ``ReferencePath.project``
        and ``ReferencePath.at``, so the numbers are the same.
        """
        X, Y, yaw, v = self._b(X), self._b(Y), self._b(yaw), self._b(speed)
        n = self.n_batch
        if n == 1:
            s, lat, self._hint, kappa, u = self._follow_one(X.item(), Y.item(), yaw.item(), v.item(), self._hint)
            self.s, self.lateral_error, self.preview_curvature = np.array([s]), np.array([lat]), np.array([kappa])
            return self._delayed(u)
        same = (n > 1 and self._hint is not None and _same_runs(X, Y, yaw, v)
                and (self._same or _same_runs(self._hint, self._start)))
        if same:  # (the next short windows' start kept for the batch, should its runs part)
            h = self._hint[0].item()
            s, lat, i, kappa, u = self._follow_one(X[0].item(), Y[0].item(), yaw[0].item(), v[0].item(), h)
            self._hint, self._start = np.full(n, i), np.full(n, self._tables.next_start_one(i, h))
            self.s, self.lateral_error, self.preview_curvature = np.full(n, s), np.full(n, lat), np.full(n, kappa)
            self._same = True
            return self._delayed(u)
        self._same = False
        path, p = self.path, self.params
        if self._hint is None:
            self._tables = path._lookup()
            s, lat, i = path.project(X, Y)
        else:
            s, lat, i = self._tables.project(X, Y, self._hint, self._start, self._rows)
        self._start = self._tables.next_start(i, i if self._hint is None else self._hint)
        self._hint, speed = i, np.abs(v)
        PX, PY = path._position(np.concatenate((s + np.maximum(p.preview_time * speed, p.min_preview), s)))
        Xp, Yp = PX[:n], PY[:n]  # the preview point (then the path at s)
        if p.anticipation:
            hs = np.interp(s, path.s, path.heading)
            k2 = _arc_curvature(Xp - np.array((X, PX[n:])), Yp - np.array((Y, PY[n:])), np.array((yaw, hs)))
            kappa = k2[0] - k2[1] + path._curvature(s + speed * p.delay)
        else:
            kappa = _arc_curvature(Xp - X, Yp - Y, yaw)
        self.s, self.lateral_error, self.preview_curvature = s, lat, kappa
        return self._delayed((self.wheelbase + self.understeer_gradient * v**2) * kappa)

    def _follow_one(self, x, y, yaw, v, hint):
        """One run's step in Python numbers, from its nearest sample ``hint`` (None: none yet).

        Returns
        -------
        s, lateral, index, kappa, u
            Path position, offset and nearest sample, the curvature command and the steer
            command before the delay line.
        """
        path, p = self.path, self.params
        if hint is None:
            self._tables = path._lookup()
            s, lat, i = (a.item() for a in path.project(np.array([x]), np.array([y])))
        else:
            s, lat, i = self._tables.project_one(x, y, hint)
        tab = self._tables
        speed, end = abs(v), tab.s_end
        sp = s + max(p.preview_time * speed, p.min_preview)
        Xp, Xs = _interp((sp, s), path.s, path.X).tolist()
        Yp, Ys = _interp((sp, s), path.s, path.Y).tolist()
        over = max(sp - end, 0.0)
        Xp, Yp = Xp + over * tab.cos_end, Yp + over * tab.sin_end
        kappa = _arc_curvature_one(Xp - x, Yp - y, yaw)
        if p.anticipation:
            over = max(s - end, 0.0)
            Xs, Ys = Xs + over * tab.cos_end, Ys + over * tab.sin_end
            hs = float(_interp(s, path.s, path.heading))
            sd = s + speed * p.delay
            kd = 0.0 if max(sd - end, 0.0) > 0 else float(_interp(sd, path.s, path.curvature))
            kappa = kappa - _arc_curvature_one(Xp - Xs, Yp - Ys, hs) + kd
        u = (self.wheelbase + self.understeer_gradient * (v * v)) * kappa
        return s, lat, i, kappa, u

    def _delayed(self, u) -> np.ndarray:
        """``self._delay.step(u)`` (the same dead-time step, without its input checks)."""
        d = self._delay
        out = delay_step(d.buf, d.k, d.whole, d.frac, d.hold_first, u)
        d.k += 1
        return np.array(out)
