"""The manoeuvre base class every manoeuvre derives from, and the speed parameter they share.

A :class:`Maneuver` has a prescribed speed profile and either an open-loop steer or a
reference path for the driver; the registry of kinds is :data:`diagbench.simulation.maneuvers.MANEUVERS`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vehicle_models.linear import MIN_SPEED
from diagbench.simulation.reference_path import ReferencePath
from diagbench.core.errors import ConfigError
from diagbench.core.schema import REQUIRED, Field, read_mapping

__all__ = ["Maneuver", "SPEED_FIELD"]

#: The ``speed`` parameter of every manoeuvre (entry or constant speed).
SPEED_FIELD = Field("speed", default=REQUIRED, maximum=100.0, doc="entry / constant speed [m/s], 1 to 100 m/s")


class Maneuver:
    """Base class: subclasses set ``kind``, ``FIELDS``, ``closed_loop`` and the profiles.

    Build one with :func:`~diagbench.simulation.maneuvers.make_maneuver` or :meth:`from_config`, which validate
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
        Key of the class in :data:`~diagbench.simulation.maneuvers.MANEUVERS` (class attribute).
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
        """SI mapping (with ``kind``) that :func:`~diagbench.simulation.maneuvers.make_maneuver` reads back.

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
