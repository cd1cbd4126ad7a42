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
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Mapping

import math

import numpy as np
from scipy.spatial import cKDTree

from vehicle_models.lti import DeadTime

from .errors import ConfigError
from .schema import Field, read_mapping

__all__ = ["ReferencePath", "DriverParams", "DRIVER_FIELDS", "PathFollower", "DS"]

#: Arc-length spacing of the sampled reference paths [m].
DS = 0.1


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
        over = np.maximum(s - self.s[-1], 0.0)
        h = np.interp(s, self.s, self.heading)
        X = np.interp(s, self.s, self.X) + over * math.cos(self.heading[-1])
        Y = np.interp(s, self.s, self.Y) + over * math.sin(self.heading[-1])
        k = np.where(over > 0, 0.0, np.interp(s, self.s, self.curvature))
        return X, Y, h, k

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
        if hint is None:
            if self._tree is None:
                self._tree = cKDTree(np.column_stack([self.X, self.Y]))
            _, i = self._tree.query(np.column_stack([X.ravel(), Y.ravel()]))
            i = np.asarray(i).reshape(X.shape)
        else:
            back, ahead = int(2.0 / DS) + 1, int(6.0 / DS) + 1
            cand = np.clip(np.asarray(hint)[..., None] + np.arange(-back, ahead), 0, self.s.size - 1)
            d2 = (self.X[cand] - X[..., None]) ** 2 + (self.Y[cand] - Y[..., None]) ** 2
            k = np.argmin(d2, axis=-1)
            i = np.take_along_axis(cand, k[..., None], axis=-1)[..., 0]
            lost = (k == ahead + back - 1) & (i < self.s.size - 1)
            if np.any(lost):  # moved more than the window: search globally for those
                i = i.copy()
                i[lost] = self.project(X[lost], Y[lost])[2]
        s, lat = self._local(X, Y, i)
        return s, lat, i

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


class PathFollower:
    """Preview (pure-pursuit) driver for a :class:`~diagbench.maneuvers.ReferencePath`.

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
        self.reset()

    def reset(self) -> None:
        """Forget the path position and empty the delay line (zero steer)."""
        self._delay.reset(0.0)
        self._hint = None
        self.s, self.lateral_error, self.preview_curvature = (np.zeros(self.n_batch) for _ in range(3))

    def _b(self, a) -> np.ndarray:
        return np.broadcast_to(np.asarray(a, dtype=float), (self.n_batch,))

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
        """
        X, Y, yaw, v = self._b(X), self._b(Y), self._b(yaw), self._b(speed)
        s, lat, self._hint = self.path.project(X, Y, self._hint)
        p = self.params
        Xp, Yp, _, _ = self.path.at(s + np.maximum(p.preview_time * np.abs(v), p.min_preview))
        kappa = _arc_curvature(Xp - X, Yp - Y, yaw)
        if p.anticipation:
            Xs, Ys, hs, _ = self.path.at(s)
            kappa = kappa - _arc_curvature(Xp - Xs, Yp - Ys, hs) + self.path.at(s + np.abs(v) * p.delay)[3]
        self.s, self.lateral_error, self.preview_curvature = s, lat, kappa
        return self._delay.step((self.wheelbase + self.understeer_gradient * v**2) * kappa)
