"""Study axes: grid values or random distributions, parsed strictly, drawn per run.

An axis spec in a study file is either a list (grid values, every value is a
grid point) or a mapping with exactly one distribution key::

    speed: [70 km/h, 85 km/h, 100 km/h]          # grid
    fault.start: {uniform: [2 s, 7 s]}           # uniform on [low, high)
    fault.magnitude: {loguniform: [1 deg/s, 12 deg/s]}
    vehicle.mass: {normal: [0 %, 5 %]}           # mean, standard deviation
    seed: {integers: [0, 1000]}                  # inclusive bounds
    fault.sensor: {choice: [none, ay, yaw_rate, roll_rate], weights: [3, 1, 1, 1]}

Values keep their units until they are drawn: the dimension can depend on
other axes of the run (a fault magnitude is in the faulty sensor's unit).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.schema import check_keys, quantity

__all__ = ["Axis", "DISTRIBUTIONS", "parse_axis_spec"]

#: distribution key -> number of parameters (None = a list of values)
DISTRIBUTIONS = {"uniform": 2, "loguniform": 2, "normal": 2, "integers": 2, "choice": None}


@dataclass(frozen=True)
class Axis:
    """One parsed axis.

    Parameters
    ----------
    name : str
        Axis name as written (``speed``, ``fault.magnitude``, ``vehicle.mass``).
    kind : str
        ``grid`` or a key of :data:`DISTRIBUTIONS`.
    values : tuple
        Grid values or distribution parameters, as written (units kept).
    weights : tuple or None
        Normalised ``choice`` weights.
    where : str
        ``file.axes.name``, for messages.
    """

    name: str
    kind: str
    values: tuple
    weights: tuple | None = None
    where: str = ""

    @property
    def is_grid(self) -> bool:
        """True for a grid axis (a list of values)."""
        return self.kind == "grid"

    def draw(self, rng: np.random.Generator, dimension: str | None, at: str = "") -> Any:
        """One value of a random axis (SI), or a grid value converted (use :meth:`grid_value`).

        Parameters
        ----------
        rng : numpy.random.Generator
            The run's generator for this axis.
        dimension : str or None
            Unit dimension of the value (:data:`diagbench.core.units.DIMENSIONS`);
            ``None`` for values that are not quantities (names, mappings).
        at : str
            Location for messages; default :attr:`where`.

        Returns
        -------
        object
            A float (SI) for quantities, an int for ``integers``, the chosen
            value for ``choice``.

        Raises
        ------
        ConfigError
            A parameter with a bad unit, or ``low > high``.
        """
        at = at or self.where
        if self.kind == "choice":
            k = int(rng.choice(len(self.values), p=self.weights))
            return convert(self.values[k], dimension, f"{at}.choice[{k}]")
        if self.kind == "integers":
            lo, hi = (_integer(v, f"{at}.integers") for v in self.values)
            _ordered(lo, hi, f"{at}.integers")
            return int(rng.integers(lo, hi, endpoint=True))
        dim = dimension or "dimensionless"
        a, b = (quantity(v, dim, f"{at}.{self.kind}") for v in self.values)
        if self.kind == "normal":
            if b < 0:
                raise ConfigError(f"{at}.normal: the standard deviation must be >= 0, got {self.values[1]!r}")
            return float(rng.normal(a, b))
        _ordered(a, b, f"{at}.{self.kind}")
        if self.kind == "loguniform":
            if a <= 0:
                raise ConfigError(f"{at}.loguniform: bounds must be > 0, got {self.values[0]!r}")
            return float(np.exp(rng.uniform(np.log(a), np.log(b))))
        return float(rng.uniform(a, b))

    def grid_value(self, k: int, dimension: str | None, at: str = "") -> Any:
        """Grid value ``k``, converted to SI.

        Parameters
        ----------
        k : int
            Index into :attr:`values`.
        dimension : str or None
            As for :meth:`draw`.
        at : str
            Location for messages; default :attr:`where`.

        Returns
        -------
        object
        """
        return convert(self.values[k], dimension, f"{at or self.where}[{k}]")


def convert(value, dimension: str | None, at: str):
    """A value as SI (``dimension`` given) or unchanged (``None``); ``none`` stays ``None``.

    Parameters
    ----------
    value : object
        As written in the study file.
    dimension : str or None
        Unit dimension, or ``None`` for names and mappings.
    at : str
        Location for messages.

    Returns
    -------
    object
    """
    if dimension is None or value is None or value == "none":
        return None if value == "none" else value
    return quantity(value, dimension, at)


def _integer(v, at):
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{at}: expected integers, got {v!r}")
    return v


def _ordered(lo, hi, at):
    if lo > hi:
        raise ConfigError(f"{at}: expected [low, high] with low <= high")


def parse_axis_spec(name: str, spec, where: str) -> Axis:
    """Parse one axis spec (a list of grid values or a one-key distribution mapping).

    Parameters
    ----------
    name : str
        Axis name.
    spec : list or mapping
        As written in the study file.
    where : str
        ``file.axes.name``, for messages.

    Returns
    -------
    Axis

    Raises
    ------
    ConfigError
        An empty grid, a mapping without exactly one distribution key, a wrong
        number of parameters, bad weights.
    """
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(f"{where}: an empty list of grid values")
        return Axis(name, "grid", tuple(spec), where=where)
    if not isinstance(spec, dict):
        raise ConfigError(f"{where}: expected a list of grid values or a distribution mapping such as "
                          f"{{uniform: [low, high]}}, got {spec!r}")
    check_keys(spec, (*DISTRIBUTIONS, "weights"), where)
    keys = [k for k in spec if k in DISTRIBUTIONS]
    if len(keys) != 1:
        raise ConfigError(f"{where}: give exactly one distribution of {list(DISTRIBUTIONS)}, got {keys or 'none'}")
    kind = keys[0]
    params = spec[kind]
    n = DISTRIBUTIONS[kind]
    if not isinstance(params, list) or (n is not None and len(params) != n) or not params:
        want = "a non-empty list of values" if n is None else f"a list of {n} values"
        raise ConfigError(f"{where}.{kind}: expected {want}, got {params!r}")
    weights = None
    if "weights" in spec:
        if kind != "choice":
            raise ConfigError(f"{where}.weights: only a choice takes weights")
        w = spec["weights"]
        if (not isinstance(w, list) or len(w) != len(params)
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and x >= 0 for x in w)
                or not sum(w) > 0):
            raise ConfigError(f"{where}.weights: expected {len(params)} non-negative numbers, not all 0, got {w!r}")
        weights = tuple(float(x) / sum(w) for x in w)
    elif kind == "choice":
        weights = tuple(1.0 / len(params) for _ in params)
    return Axis(name, kind, tuple(params), weights, where)
