"""Maneuvers: prescribed speed plus an open-loop steer or a reference path.

``make_maneuver(cfg, where, vehicle, base_dir)`` reads a scenario's
``maneuver:`` mapping (``kind`` plus parameters, units allowed) into one of
:data:`MANEUVERS`.  Every maneuver has ``speed(t)`` [m/s] and ``acceleration(t)``
[m/s^2] (the prescribed longitudinal profile) and either ``steer(t)`` (open
loop, front road-wheel angle [rad], positive left) or ``path`` (closed loop, a
:class:`ReferencePath` for :class:`diagbench.simulation.driver.PathFollower`).  Every path
starts at X = Y = 0 heading along +X: the plant starts there, at ``speed(0)``.
"""
from __future__ import annotations

import csv
import math
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vehicle_models.linear import MIN_SPEED
from diagbench.simulation.reference_path import DS, ReferencePath
from diagbench.core.errors import ConfigError, DataError, DiagbenchError, closest
from diagbench.core.schema import REQUIRED, Field, choice, read_mapping
from diagbench.core.units import convert_to_si

__all__ = ["ReferencePath", "Maneuver", "MANEUVERS", "make_maneuver", "steady_state_ay", "DS"]

_SPEED = Field("speed", default=REQUIRED, maximum=100.0, doc="entry / constant speed [m/s], 1 to 100 m/s")


def steady_state_ay(speed, radius):
    """Steady-state lateral acceleration ``v^2 / R`` on a circle.

    Parameters
    ----------
    speed : float or array_like
        Speed ``v`` [m/s].
    radius : float or array_like
        Circle radius ``R`` [m], broadcasting with ``speed``.

    Returns
    -------
    ndarray
        ``v^2 / R`` [m/s^2] (0-d for scalar inputs).

    Examples
    --------
    >>> float(steady_state_ay(20.0, 100.0))
    4.0
    """
    return np.asarray(speed, dtype=float) ** 2 / np.asarray(radius, dtype=float)


class Maneuver:
    """Base class: subclasses set ``kind``, ``FIELDS``, ``closed_loop`` and the profiles.

    Build one with :func:`make_maneuver` or :meth:`from_config`, which validate
    the parameters; the constructor takes them as they are.

    Parameters
    ----------
    params : mapping
        Parameters in SI, as returned by :func:`~diagbench.core.schema.read_mapping`
        for ``FIELDS`` (copied; ``_setup`` may fill in defaults).
    vehicle : VehicleParams, optional
        The vehicle; needed by ``double_lane_change`` (its body width sets the cones).
    base_dir : path-like, optional
        Folder that relative file names (``replay``'s ``file``) are resolved against.
    where : str
        Location for error messages; default ``"maneuver (<kind>)"``.

    Attributes
    ----------
    kind : str
        Key of the class in :data:`MANEUVERS` (class attribute).
    closed_loop : bool
        True if the maneuver gives a ``path`` to follow instead of ``steer(t)``.
    FIELDS : dict name -> Field
        Parameter schema (class attribute).
    path : ReferencePath or None
        Reference path of a closed-loop maneuver, else None.
    """

    kind = ""
    closed_loop = False
    FIELDS: dict[str, Field] = {}
    path: ReferencePath | None = None

    def __init__(self, params: Mapping[str, Any], vehicle=None, base_dir: Path | None = None, where: str = ""):
        self.params = dict(params)
        self.vehicle, self.base_dir, self.where = vehicle, base_dir, where or f"maneuver ({self.kind})"
        self._setup()

    def _setup(self) -> None:
        """Resolve defaults and build profiles (subclass hook)."""

    @classmethod
    def from_config(cls, cfg: Mapping | None, where: str, vehicle=None, base_dir: Path | None = None):
        """Validate ``cfg`` (without ``kind``) against ``FIELDS`` and build the maneuver.

        Parameters
        ----------
        cfg : mapping or None
            Parameters, values may carry units (``speed: 80 km/h``).
        where : str
            Location for error messages, e.g. ``"scenario.yaml.maneuver"``.
        vehicle : VehicleParams, optional
            As for the class.
        base_dir : path-like, optional
            As for the class.

        Returns
        -------
        Maneuver
            An instance of this class.

        Raises
        ------
        ConfigError
            Unknown key, bad unit or value, or a speed below
            :data:`~vehicle_models.linear.MIN_SPEED`.
        """
        p = read_mapping(cfg, cls.FIELDS, where)
        v = p.get("speed")
        if v is not None and v < MIN_SPEED:
            raise ConfigError(
                f"{where}.speed: must be at least {MIN_SPEED:g} m/s (the handling model divides by v_x), "
                f"got {cfg.get('speed')!r}"
            )
        return cls(p, vehicle, base_dir, where)

    def to_dict(self) -> dict:
        """SI mapping (with ``kind``) that :func:`make_maneuver` reads back.

        Returns
        -------
        dict
            ``kind`` and every parameter that is not None.
        """
        return {"kind": self.kind, **{k: v for k, v in self.params.items() if v is not None}}

    @property
    def v0(self) -> float:
        """Initial speed ``speed(0)`` [m/s]."""
        return float(self.params["speed"])

    @property
    def default_duration(self) -> float:
        """Run length [s] used when the scenario gives none (10 s in the base class)."""
        return 10.0

    def speed(self, t) -> np.ndarray:
        """Prescribed longitudinal speed [m/s] at time(s) ``t`` [s] (array of the shape of ``t``)."""
        return np.full(np.shape(t), self.v0)

    def acceleration(self, t) -> np.ndarray:
        """Time derivative of :meth:`speed` [m/s^2]."""
        return np.zeros(np.shape(t))

    def steer(self, t) -> np.ndarray:
        """Open-loop front road-wheel angle [rad], positive left, at time(s) ``t`` [s].

        Raises
        ------
        TypeError
            For a closed-loop maneuver (steer with a
            :class:`~diagbench.simulation.driver.PathFollower` on :attr:`path`).
        """
        raise TypeError(f"{self.kind} is a closed-loop maneuver: steer with a PathFollower on .path")


def _smoothstep5(u):
    """Quintic 0 -> 1 with zero slope and curvature at both ends: values, d/du, d2/du2."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2), 30 * u**2 * (1 - u) ** 2, 60 * u * (1 - u) * (1 - 2 * u)


#: the lane-change coast-down stops at this share of the entry speed (the driver keeps the car rolling)
COAST_FLOOR = 0.5


class DoubleLaneChange(Maneuver):
    """ISO 3888-1:1999 double lane change, to the LEFT first.

    Cone lanes from the body width w: section 1 (15 m, width 1.1 w + 0.25), section 2 (30 m),
    section 3 (25 m, width 1.2 w + 0.25), section 4 (25 m), section 5 (15 m, width 1.3 w + 0.25),
    then 15 m more.  ``lateral_offset`` is the distance between the right-hand cone lines of
    sections 1 and 3 (section 3 lies to the left, +Y); the right-hand lines of sections 1 and 5
    coincide (Y = -(1.1 w + 0.25)/2; section 1 is centred on Y = 0).  The entry gate is at
    X = ``run_up``.  Speed is constant up to the entry gate and then falls at ``decel`` (throttle
    released, as ISO 3888-1 prescribes) down to :data:`COAST_FLOOR` times the entry speed, where
    the driver keeps the car rolling (a long run or a low entry speed never coasts to a stop).  The reference path is the lane centreline; each lane
    change is a quintic (curvature-continuous, zero curvature at its ends) across section 2
    (resp. 4), started before and ended after it so that at the gate edges the path is off the
    lane centre by ``cut`` times the lane's clearance ``(lane width - w)/2`` (``cut = 0``: the
    transitions span exactly sections 2 and 4; inside the coned sections the path is closer to
    the centre than at their edges).  With w = 1.84 m and the defaults the path needs peaks of 5.6 and
    6.6 m/s^2 at a constant 85 km/h (7.8 and 9.2 m/s^2 at 100 km/h) in the two lane changes
    (``v^2 kappa``; with the default ``decel`` the speed, and so these, are lower).
    """

    kind = "double_lane_change"
    closed_loop = True
    SECTIONS = (15.0, 30.0, 25.0, 25.0, 15.0, 15.0)
    FIELDS = {
        "speed": _SPEED,
        "lateral_offset": Field("length", default=3.5, positive=True,
                                doc="right cone line of section 3 left of that of section 1 [m]"),
        "run_up": Field("length", default=None, minimum=0.0, maximum=1000.0,
                        doc="straight before the entry gate [m]; 1 s of travel"),
        "decel": Field("acceleration", default=0.5, minimum=0.0, maximum=10.0,
                       doc="speed drop after the entry gate [m/s^2]"),
        "cut": Field("dimensionless", default=0.5, minimum=0.0, maximum=1.0,
                     doc="share of each lane's clearance (width - w)/2 the path uses at the gate edges"),
    }

    def _setup(self):
        if self.vehicle is None:
            raise ConfigError(f"{self.where}: double_lane_change needs the vehicle (its body width sets the cones)")
        p = self.params
        if p["run_up"] is None:
            p["run_up"] = self.v0 * 1.0
        w = float(self.vehicle.body_width)
        x0 = p["run_up"]
        edges = x0 + np.concatenate([[0.0], np.cumsum(self.SECTIONS)])
        widths = (1.1 * w + 0.25, 1.2 * w + 0.25, 1.3 * w + 0.25)
        y_r1 = -0.5 * widths[0]
        rights = (y_r1, y_r1 + p["lateral_offset"], y_r1)
        centres = [r + 0.5 * wd for r, wd in zip(rights, widths)]
        self.gate_x = edges
        gates, cones = [], []
        for j, (sec, wd, yr) in enumerate(zip((0, 2, 4), widths, rights)):
            xa, xb = edges[sec], edges[sec + 1]
            gates.append({"name": f"section {sec + 1}", "x_start": float(xa), "x_end": float(xb),
                          "y_right": float(yr), "y_left": float(yr + wd)})
            xs = np.linspace(xa, xb, int(math.ceil((xb - xa) / 3.0)) + 1)
            cones += [(x, yr) for x in xs] + [(x, yr + wd) for x in xs]
        self.exit_x = edges[-1]
        length = edges[-1] + 200.0  # then the path continues straight (ReferencePath.at)
        x = np.arange(0.0, length + DS / 2, DS)
        y, dy, ddy = np.full_like(x, centres[0]), np.zeros_like(x), np.zeros_like(x)
        clear = [0.5 * (wd - w) * p["cut"] for wd in widths]
        table_u = np.linspace(0.0, 0.5, 2001)
        table_f = _smoothstep5(table_u)[0]
        self.transitions = []
        for j, (xa, xb) in enumerate(((edges[1], edges[2]), (edges[3], edges[4]))):
            ya, yb = centres[j], centres[j + 1]
            u1, u2 = (np.interp(c / abs(yb - ya), table_f, table_u) for c in clear[j:j + 2])
            span = (xb - xa) / (1.0 - u1 - u2)
            xa, xb = xa - u1 * span, xb + u2 * span
            self.transitions.append((float(xa), float(xb)))
            f, df, ddf = _smoothstep5((x - xa) / span)
            mask = x >= xa
            y = np.where(mask, ya + (yb - ya) * f, y)
            dy = np.where(mask, dy + (yb - ya) * df / span, dy)
            ddy = np.where(mask, ddy + (yb - ya) * ddf / span**2, ddy)
        self.centres = tuple(centres)
        self.path = ReferencePath.from_lateral(x, y, dy, ddy, cones=cones, gates=gates, vehicle_width=w)

    @property
    def t_gate(self) -> float:
        """Time at which the entry gate is passed [s]."""
        return self.params["run_up"] / self.v0

    @property
    def floor(self) -> float:
        """Lowest speed of the coast-down [m/s]: :data:`COAST_FLOOR` of the entry speed."""
        return max(MIN_SPEED, COAST_FLOOR * self.v0)

    def speed(self, t):
        t = np.asarray(t, dtype=float)
        return np.maximum(self.v0 - self.params["decel"] * np.maximum(t - self.t_gate, 0.0), self.floor)

    def acceleration(self, t):
        t = np.asarray(t, dtype=float)
        on = (t > self.t_gate) & (self.speed(t) > self.floor)
        return np.where(on, -self.params["decel"], 0.0)

    @property
    def default_duration(self) -> float:
        """Time to pass the end of the layout (exit + 15 m), plus 1 s."""
        d, a, v, vf = self.exit_x - self.params["run_up"], self.params["decel"], self.v0, self.floor
        if a == 0:
            tau = d / v
        elif v**2 - 2 * a * d >= vf**2:
            tau = (v - math.sqrt(v**2 - 2 * a * d)) / a
        else:  # reaches the speed floor first
            t1 = (v - vf) / a
            tau = t1 + (d - (v * t1 - 0.5 * a * t1**2)) / vf
        return self.t_gate + tau + 1.0


class StepSteer(Maneuver):
    """Ramp step of the road-wheel angle: 0 until ``start``, ``amplitude`` after ``start + rise_time``."""

    kind = "step_steer"
    FIELDS = {
        "speed": _SPEED,
        "amplitude": Field("angle", default=math.radians(1.5), doc="road-wheel angle, positive left [rad]"),
        "start": Field("time", default=1.0, minimum=0.0, doc="ramp start [s]"),
        "rise_time": Field("time", default=0.15, minimum=0.0, doc="ramp duration [s] (0 = ideal step)"),
    }

    def steer(self, t):
        p, t = self.params, np.asarray(t, dtype=float)
        if p["rise_time"] == 0:
            return np.where(t >= p["start"], p["amplitude"], 0.0)
        return p["amplitude"] * np.clip((t - p["start"]) / p["rise_time"], 0.0, 1.0)

    @property
    def default_duration(self):
        return self.params["start"] + self.params["rise_time"] + 5.0


class SineWithDwell(Maneuver):
    """NHTSA FMVSS 126 sine with dwell (road-wheel angle).

    ``A sin(2 pi f (t - start))`` up to its second (negative) peak at ``start + 3/(4f)``, held there
    for ``dwell``, then the last quarter period back to zero at ``start + 1/f + dwell``.
    A positive amplitude steers left first.
    """

    kind = "sine_with_dwell"
    FIELDS = {
        "speed": _SPEED,
        "amplitude": Field("angle", default=math.radians(3.0), doc="road-wheel angle, positive = left first [rad]"),
        "frequency": Field("frequency", default=0.7, positive=True, doc="sine frequency [Hz]"),
        "dwell": Field("time", default=0.5, minimum=0.0, doc="hold at the second peak [s]"),
        "start": Field("time", default=1.0, minimum=0.0, doc="steer start [s]"),
    }

    @property
    def t_end(self) -> float:
        """Completion of steer [s]."""
        return self.params["start"] + 1.0 / self.params["frequency"] + self.params["dwell"]

    def steer(self, t):
        p, t = self.params, np.asarray(t, dtype=float)
        A, f, tau = p["amplitude"], p["frequency"], t - p["start"]
        t_peak = 0.75 / f
        phase = np.where(tau < t_peak, tau, np.maximum(tau - p["dwell"], t_peak))
        out = A * np.sin(2 * np.pi * f * phase)
        return np.where((tau < 0) | (tau >= 1.0 / f + p["dwell"]), 0.0, out)

    @property
    def default_duration(self):
        return self.t_end + 3.0


class SteadyState(Maneuver):
    """Constant-radius circle entered from a straight through a clothoid (linear curvature ramp)."""

    kind = "steady_state"
    closed_loop = True
    FIELDS = {
        "speed": _SPEED,
        "radius": Field("length", default=100.0, minimum=5.0, doc="circle radius [m]"),
        "direction": Field(None, default="left", convert=lambda v, at: choice(v, ("left", "right"), at),
                           doc="turn direction: left or right"),
        "straight": Field("length", default=None, minimum=0.0, doc="entry straight [m]; default 1 s of travel"),
        "ramp": Field("length", default=None, minimum=0.0, doc="clothoid length [m]; default 2 s of travel"),
        "hold": Field("time", default=8.0, positive=True, doc="time on the circle in default_duration [s]"),
    }

    def _setup(self):
        p, v = self.params, self.v0
        p["straight"] = v * 1.0 if p["straight"] is None else p["straight"]
        p["ramp"] = v * 2.0 if p["ramp"] is None else p["ramp"]
        k_end = (1.0 if p["direction"] == "left" else -1.0) / p["radius"]
        a, b = p["straight"], p["straight"] + p["ramp"]
        ramp = max(p["ramp"], 1e-9)
        length = b + v * (p["hold"] + 120.0)

        def kappa(s):
            return k_end * np.clip((s - a) / ramp, 0.0, 1.0)

        self.path = ReferencePath.from_curvature(length, kappa)

    @property
    def lateral_acceleration(self) -> float:
        """Steady-state ``v^2 / R`` on the circle [m/s^2]."""
        return float(steady_state_ay(self.v0, self.params["radius"]))

    @property
    def default_duration(self):
        return (self.params["straight"] + self.params["ramp"]) / self.v0 + self.params["hold"]


class Straight(Maneuver):
    """Straight-line driving at constant speed, zero steer."""

    kind = "straight"
    FIELDS = {"speed": _SPEED, "duration": Field("time", default=10.0, positive=True, doc="default duration [s]")}

    def steer(self, t):
        return np.zeros(np.shape(t))

    @property
    def default_duration(self):
        return self.params["duration"]


_HEADER = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:[\[(]\s*(.*?)\s*[\])])?\s*$")
_COLUMNS = {"time": "time", "steer": "angle", "speed": "speed"}


class Replay(Maneuver):
    """Replay a recorded steer (and speed) from a CSV file, linearly interpolated.

    Columns ``time``, ``steer`` (front road-wheel angle), ``speed`` (optional if the ``speed``
    key is given, which overrides it); header units such as ``steer [deg]`` or ``speed [km/h]``
    are converted to SI (no unit = SI).  Time is shifted to start at 0; outside the record the
    end values are held.
    """

    kind = "replay"
    FIELDS = {
        "file": Field(None, default=REQUIRED, convert=lambda v, at: _string(v, at), doc="CSV path (relative to the scenario)"),
        "speed": Field("speed", default=None, doc="constant speed overriding the file's speed column [m/s]"),
    }

    def _setup(self):
        path = Path(self.params["file"])
        if not path.is_absolute() and self.base_dir is not None:
            path = Path(self.base_dir) / path
        self.file = path
        cols = _read_csv(path, need_speed=self.params["speed"] is None)
        t = cols["time"]
        if t.size < 2 or np.any(np.diff(t) <= 0):
            bad = int(np.argmax(np.diff(t) <= 0)) + 2 if t.size >= 2 else 1
            raise DataError(f"{path}: column 'time' must increase strictly (row {bad} does not)"
                            if t.size >= 2 else f"{path}: needs at least two rows of data")
        self._t, self._steer = t - t[0], cols["steer"]
        self._v = cols.get("speed")
        if self.params["speed"] is None and np.min(self._v) < MIN_SPEED:
            raise DataError(f"{path}: column 'speed' falls to {np.min(self._v):.3g} m/s; the handling model "
                            f"needs at least {MIN_SPEED:g} m/s (or give a constant `speed`)")

    def steer(self, t):
        return np.interp(np.asarray(t, dtype=float), self._t, self._steer)

    def speed(self, t):
        if self.params["speed"] is not None:
            return np.full(np.shape(t), self.params["speed"])
        return np.interp(np.asarray(t, dtype=float), self._t, self._v)

    def acceleration(self, t):
        if self.params["speed"] is not None:
            return np.zeros(np.shape(t))
        i = np.clip(np.searchsorted(self._t, np.asarray(t, dtype=float), side="right") - 1, 0, self._t.size - 2)
        slope = np.diff(self._v) / np.diff(self._t)
        t = np.asarray(t, dtype=float)
        return np.where((t < 0) | (t >= self._t[-1]), 0.0, slope[i])

    @property
    def v0(self) -> float:
        return float(self.speed(0.0))

    @property
    def default_duration(self):
        return float(self._t[-1])


def _string(value, at):
    if not isinstance(value, (str, Path)) or not str(value).strip():
        raise ConfigError(f"{at}: expected a file path (string), got {value!r}")
    return str(value)


def _read_csv(path: Path, need_speed: bool) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise DataError(f"{path}: replay file not found")
    with path.open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise DataError(f"{path}: empty file (expected a header with time, steer, speed)")
    found = {}
    for j, head in enumerate(rows[0]):
        m = _HEADER.match(head)
        if m and m.group(1) in _COLUMNS:
            found[m.group(1)] = (j, m.group(2) or "")
    want = ["time", "steer"] + (["speed"] if need_speed else [])
    for name in want:
        if name not in found:
            raise DataError(f"{path}: missing column '{name}' (header: {rows[0]}){closest(name, rows[0])}")
    out = {}
    for name, (j, unit) in found.items():
        try:
            vals = np.array([float(r[j]) for r in rows[1:]])
        except (ValueError, IndexError):
            raise DataError(f"{path}: column '{name}' has a non-numeric or missing value") from None
        if not np.all(np.isfinite(vals)):
            raise DataError(f"{path}: column '{name}' has a non-finite value")
        if not unit:  # no unit: already SI
            out[name] = vals
            continue
        try:
            out[name] = vals * convert_to_si(1.0, unit, _COLUMNS[name], f"{path}: column '{rows[0][j].strip()}'")
        except DiagbenchError as err:
            raise DataError(str(err)) from None
    return out


MANEUVERS: dict[str, type[Maneuver]] = {
    c.kind: c for c in (DoubleLaneChange, StepSteer, SineWithDwell, SteadyState, Straight, Replay)
}


def make_maneuver(cfg: Mapping, where: str = "maneuver", vehicle=None, base_dir: Path | None = None) -> Maneuver:
    """Build a maneuver from a scenario's ``maneuver:`` mapping (``kind`` plus parameters).

    Parameters
    ----------
    cfg : mapping
        ``kind`` (a key of :data:`MANEUVERS`) and that kind's parameters;
        values may carry units (``speed: 80 km/h``, ``amplitude: 2 deg``).
    where : str
        Location for error messages, e.g. ``"scenario.yaml.maneuver"``.
    vehicle : VehicleParams, optional
        The vehicle; required by ``double_lane_change``.
    base_dir : path-like, optional
        Folder that a relative ``replay`` file is resolved against (the scenario's).

    Returns
    -------
    Maneuver
        An instance of ``MANEUVERS[kind]``, parameters in SI.

    Raises
    ------
    ConfigError
        Not a mapping, missing or unknown ``kind``, unknown key, bad unit or value.
    DataError
        A ``replay`` file that is missing or malformed.

    Examples
    --------
    >>> m = make_maneuver({"kind": "step_steer", "speed": "72 km/h", "amplitude": "2 deg"})
    >>> m.v0, m.closed_loop
    (20.0, False)
    >>> round(float(m.steer(5.0)), 6)  # 2 deg in rad
    0.034907
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"{where}: expected a mapping with 'kind' and parameters, got {type(cfg).__name__}")
    kinds = sorted(MANEUVERS)
    if "kind" not in cfg:
        raise ConfigError(f"{where}.kind: missing required key (one of {kinds})")
    kind = cfg["kind"]
    if not isinstance(kind, str) or kind not in MANEUVERS:
        raise ConfigError(f"{where}.kind: unknown maneuver kind {kind!r}; expected one of {kinds}{closest(kind, kinds)}")
    rest = {k: v for k, v in cfg.items() if k != "kind"}
    return MANEUVERS[kind].from_config(rest, where, vehicle, base_dir)
