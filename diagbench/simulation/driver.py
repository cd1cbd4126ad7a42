"""The closed-loop driver: preview path follower with understeer compensation and a response delay.

At every plant step the driver projects the vehicle reference point onto the path (arc length
``s``, :meth:`~diagbench.simulation.reference_path.ReferencePath.project`), takes the preview
point P at ``s + max(preview_time * v, min_preview)`` and computes the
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

import numpy as np

from vehicle_models.kernel.steer import delay_step

try:  # what np.interp calls once it has checked its arguments (a single run makes thousands of calls)
    from numpy._core.multiarray import interp as _interp
except ImportError:  # pragma: no cover - another numpy layout
    _interp = np.interp
from vehicle_models.lti import DeadTime

from diagbench.core.errors import ConfigError
from diagbench.core.schema import Field, read_mapping

__all__ = ["DriverParams", "DRIVER_FIELDS", "PathFollower"]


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
    """Preview (pure-pursuit) driver for a :class:`~diagbench.simulation.reference_path.ReferencePath`.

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
