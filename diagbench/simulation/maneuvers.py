"""Maneuvers: prescribed speed plus an open-loop steer or a reference path; the registry of kinds.

``make_maneuver(cfg, where, vehicle, base_dir)`` reads a scenario's
``maneuver:`` mapping (``kind`` plus parameters, units allowed) into one of
:data:`MANEUVERS`.  Every maneuver has ``speed(t)`` [m/s] and ``acceleration(t)``
[m/s^2] (the prescribed longitudinal profile) and either ``steer(t)`` (open
loop, front road-wheel angle [rad], positive left) or ``path`` (closed loop, a
:class:`~diagbench.simulation.reference_path.ReferencePath` for
:class:`diagbench.simulation.driver.PathFollower`).  Every path
starts at X = Y = 0 heading along +X: the plant starts there, at ``speed(0)``.
This module holds the short manoeuvres; the base class is in
:mod:`diagbench.simulation.maneuver_base`, the double lane change in
:mod:`diagbench.simulation.lane_change` and the replay of a recorded steer in
:mod:`diagbench.simulation.replay`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from diagbench.simulation.lane_change import DoubleLaneChange
from diagbench.simulation.maneuver_base import SPEED_FIELD, Maneuver
from diagbench.simulation.reference_path import ReferencePath
from diagbench.simulation.replay import Replay
from diagbench.core.errors import ConfigError, closest
from diagbench.core.schema import Field, choice

__all__ = ["MANEUVERS", "make_maneuver", "steady_state_ay"]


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


class StepSteer(Maneuver):
    """Ramp step of the road-wheel angle: 0 until ``start``, ``amplitude`` after ``start + rise_time``."""

    kind = "step_steer"
    FIELDS = {
        "speed": SPEED_FIELD,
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
        "speed": SPEED_FIELD,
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
        "speed": SPEED_FIELD,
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
    FIELDS = {"speed": SPEED_FIELD, "duration": Field("time", default=10.0, positive=True, doc="default duration [s]")}

    def steer(self, t):
        return np.zeros(np.shape(t))

    @property
    def default_duration(self):
        return self.params["duration"]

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

