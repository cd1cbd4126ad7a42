"""Sensor faults injected into whole sampled time series.

A fault acts on one sensor during the window ``start <= t < end`` (``end``
``None`` = until the end of the run).  Kinds (registry :data:`FAULT_KINDS`)::

    bias     y + m                      m in the sensor's unit
    drift    y + m (t - start)          m in the sensor's unit per second
    stuck    y(t_start) or m            output frozen at the first active sample
    scale    y * m                      m dimensionless ("1.3", "130 %")
    noise    y + m e,  e ~ N(0, 1)      m = std, drawn from the run's generator
    dropout  m (default 0)              the ECU substitutes an invalid signal

Outside its window a fault has no effect (a drift that ends returns to the
healthy signal).  Times are compared with a tolerance of :data:`TIME_TOL` so
that an ECU tick computed as ``k * dt`` in floating point counts as its nominal
time: a fault at ``start: 3 s`` is visible at the 100 Hz sample ``t = 3.00``.

Arrays: ``t`` is ``(T,)``, signals are ``(n_runs, T)``.  ``apply`` never
modifies its input.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from vehicle_models.component_params import SENSOR_FIELDS, SENSOR_NAMES

from diagbench.core.errors import ConfigError, closest
from diagbench.core.schema import REQUIRED, Field, check_keys, read_mapping

__all__ = [
    "Fault",
    "FAULT_KINDS",
    "FAULT_KEYS",
    "SENSOR_DIMENSIONS",
    "TIME_TOL",
    "parse_faults",
    "fault_from_config",
    "apply_faults",
    "fault_active_mask",
]

#: tolerance [s] of the window comparisons start <= t < end
TIME_TOL = 1e-9
FAULT_KEYS = ("sensor", "kind", "start", "end", "magnitude")
#: sensor -> dimension of its signal (from the vehicle sensor schema)
SENSOR_DIMENSIONS: dict[str, str] = {s: f["bias"].dimension for s, f in SENSOR_FIELDS.items()}
_PER_SECOND = {"acceleration": "jerk", "angular_rate": "angular_acceleration"}

FAULT_KINDS: dict[str, type["Fault"]] = {}


def _register(cls):
    FAULT_KINDS[cls.kind] = cls
    return cls


@dataclass(frozen=True)
class Fault:
    """Base class: one fault on one sensor.

    Parameters
    ----------
    sensor : str
        One of ``ay``, ``yaw_rate``, ``roll_rate``.
    start : float
        Injection time [s], ``>= 0``.
    end : float or None
        End of the fault [s] (exclusive), ``None`` = until the end.
    magnitude : float or None
        SI magnitude; its meaning depends on the kind (module docstring).
        ``None`` only for kinds with a default (``stuck``, ``dropout``).

    Raises
    ------
    ConfigError
        Unknown sensor, negative ``start``, ``end <= start`` or a missing
        required magnitude.
    """

    sensor: str
    start: float
    end: float | None = None
    magnitude: float | None = None

    kind: ClassVar[str] = ""
    #: "signal" (sensor unit), "rate" (sensor unit per second) or "dimensionless"
    magnitude_unit: ClassVar[str] = "signal"
    #: REQUIRED, or the default magnitude
    magnitude_default: ClassVar[Any] = REQUIRED
    magnitude_min: ClassVar[float | None] = None
    #: the magnitude that changes nothing (a fault of that size is refused), or None
    null_magnitude: ClassVar[float | None] = None
    magnitude_doc: ClassVar[str] = ""

    def __post_init__(self):
        if self.sensor not in SENSOR_NAMES:
            raise ConfigError(f"fault: unknown sensor '{self.sensor}'{closest(self.sensor, SENSOR_NAMES)}")
        if self.start < 0:
            raise ConfigError(f"fault: start must be >= 0 s, got {self.start!r}")
        if self.end is not None and not self.end > self.start:
            raise ConfigError(f"fault: end ({self.end:g} s) must be after start ({self.start:g} s)")
        if self.magnitude is None and self.magnitude_default is REQUIRED:
            raise ConfigError(f"fault: a {self.kind} fault needs a magnitude ({self.magnitude_doc})")
        if self.null_magnitude is not None and self.magnitude is not None and self.magnitude == self.null_magnitude:
            raise ConfigError(f"fault: a {self.kind} fault on {self.sensor} of magnitude {self.magnitude:g} changes "
                              f"nothing (no fault to detect); give a {self.magnitude_doc}, or remove the fault")

    # ----------------------------------------------------------------- schema
    @classmethod
    def magnitude_dimension(cls, sensor: str) -> str:
        """Unit dimension of the magnitude for ``sensor``.

        Parameters
        ----------
        sensor : str
            One of :data:`SENSOR_NAMES`.

        Returns
        -------
        str
            A key of :data:`~diagbench.core.units.DIMENSIONS`, e.g.
            ``"angular_rate"`` for a bias on ``yaw_rate``, ``"jerk"`` for a
            drift on ``ay``.
        """
        dim = SENSOR_DIMENSIONS[sensor]
        if cls.magnitude_unit == "rate":
            return _PER_SECOND[dim]
        if cls.magnitude_unit == "dimensionless":
            return "dimensionless"
        return dim

    @classmethod
    def fields(cls, sensor: str) -> dict[str, Field]:
        """Parameter schema of this kind for ``sensor`` (besides ``sensor`` and ``kind``).

        Parameters
        ----------
        sensor : str
            One of :data:`SENSOR_NAMES`; sets the magnitude's dimension.

        Returns
        -------
        dict name -> Field
            ``start``, ``end`` and ``magnitude``.
        """
        return {
            "start": Field("time", minimum=0.0, doc="injection time [s]"),
            "end": Field("time", default=None, doc="end time [s] (exclusive); omit = until the end"),
            "magnitude": Field(cls.magnitude_dimension(sensor), default=cls.magnitude_default,
                               minimum=cls.magnitude_min, doc=cls.magnitude_doc),
        }

    @classmethod
    def from_config(cls, cfg: Mapping, where: str) -> "Fault":
        """Build from a mapping with ``sensor``, ``start``, ``end``, ``magnitude`` (``kind`` ignored).

        Parameters
        ----------
        cfg : mapping
            Values may carry units, e.g. ``start: 3 s``, ``magnitude: 12 deg/s``.
        where : str
            Location for error messages, e.g. ``"scenario.yaml.faults[0]"``.

        Returns
        -------
        Fault
            An instance of this class, SI values.

        Raises
        ------
        ConfigError
            Unknown key, bad unit or value, or ``end <= start``.
        """
        sensor = cfg["sensor"]
        vals = read_mapping({k: v for k, v in cfg.items() if k not in ("sensor", "kind")}, cls.fields(sensor), where)
        if vals["end"] is not None and not vals["end"] > vals["start"]:
            raise ConfigError(
                f"{where}.end: end ({vals['end']:g} s) must be after start ({vals['start']:g} s)"
            )
        return cls(sensor=sensor, **vals)

    def to_dict(self) -> dict:
        """The fault as a plain mapping.

        Returns
        -------
        dict
            ``{sensor, kind, start, end, magnitude}`` in SI (``end`` None if
            open, ``magnitude`` None if not set).
        """
        return {
            "sensor": self.sensor,
            "kind": self.kind,
            "start": float(self.start),
            "end": None if self.end is None else float(self.end),
            "magnitude": None if self.magnitude is None else float(self.magnitude),
        }

    # ---------------------------------------------------------------- effect
    def active(self, t) -> np.ndarray:
        """Where the fault is active.

        Parameters
        ----------
        t : array_like
            Times [s].

        Returns
        -------
        ndarray of bool
            ``start <= t < end`` (within :data:`TIME_TOL`), shape of ``t``.
        """
        t = np.asarray(t, dtype=float)
        mask = t >= self.start - TIME_TOL
        if self.end is not None:
            mask &= t < self.end - TIME_TOL
        return mask

    def apply(self, t, y, rng_per_run: Sequence[np.random.Generator] | None = None) -> np.ndarray:
        """A faulty copy of ``y``.

        Parameters
        ----------
        t : array_like (T,)
            Sample times [s].
        y : array_like (n, T)
            Signal of ``n`` runs, in SI.
        rng_per_run : sequence of n numpy.random.Generator, optional
            Needed by ``noise`` faults only; advanced by the call.

        Returns
        -------
        ndarray (n, T)
            A new array; ``y`` is not modified.

        Raises
        ------
        ValueError
            Shapes do not match, or a ``noise`` fault has no generator per run.
        """
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if t.ndim != 1 or y.ndim != 2 or y.shape[1] != t.shape[0]:
            raise ValueError(f"{self.kind} fault on {self.sensor}: expected t (T,) and y (n, T), "
                             f"got {t.shape} and {y.shape}")
        out = y.copy()
        mask = self.active(t)
        if mask.any():
            self._effect(t, out, mask, rng_per_run)
        return out

    def _effect(self, t, out, mask, rngs) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


@_register
@dataclass(frozen=True)
class BiasFault(Fault):
    """Step offset: ``y + m``."""

    kind: ClassVar[str] = "bias"
    null_magnitude: ClassVar[float | None] = 0.0
    magnitude_doc: ClassVar[str] = "offset in the sensor's unit, e.g. '12 deg/s'"

    def _effect(self, t, out, mask, rngs):
        out[:, mask] += self.magnitude


@_register
@dataclass(frozen=True)
class DriftFault(Fault):
    """Ramp: ``y + m (t - start)``, ``m`` a rate (e.g. ``"0.5 deg/s/s"``, ``"0.2 m/s^3"``)."""

    kind: ClassVar[str] = "drift"
    null_magnitude: ClassVar[float | None] = 0.0
    magnitude_unit: ClassVar[str] = "rate"
    magnitude_doc: ClassVar[str] = "drift rate in the sensor's unit per second, e.g. '0.5 deg/s/s'"

    def _effect(self, t, out, mask, rngs):
        out[:, mask] += self.magnitude * (t[mask] - self.start)


@_register
@dataclass(frozen=True)
class StuckFault(Fault):
    """Output frozen at its value at the first active sample, or at ``magnitude``."""

    kind: ClassVar[str] = "stuck"
    magnitude_default: ClassVar[Any] = None
    magnitude_doc: ClassVar[str] = "frozen value; omit = the value at the start sample"

    def _effect(self, t, out, mask, rngs):
        if self.magnitude is None:
            k0 = int(np.argmax(mask))
            out[:, mask] = out[:, k0:k0 + 1]
        else:
            out[:, mask] = self.magnitude


@_register
@dataclass(frozen=True)
class ScaleFault(Fault):
    """Gain error: ``y * m`` (``m`` dimensionless, e.g. ``1.3`` or ``"130 %"``)."""

    kind: ClassVar[str] = "scale"
    null_magnitude: ClassVar[float | None] = 1.0
    magnitude_unit: ClassVar[str] = "dimensionless"
    magnitude_doc: ClassVar[str] = "dimensionless gain, e.g. 1.3"

    def _effect(self, t, out, mask, rngs):
        out[:, mask] *= self.magnitude


@_register
@dataclass(frozen=True)
class NoiseFault(Fault):
    """Extra white noise of standard deviation ``m``.

    Each run draws ``T`` standard normals from its own generator (the whole
    series, whatever the window), so run ``i`` does not depend on the batch.
    """

    kind: ClassVar[str] = "noise"
    null_magnitude: ClassVar[float | None] = 0.0
    magnitude_min: ClassVar[float | None] = 0.0
    magnitude_doc: ClassVar[str] = "standard deviation in the sensor's unit, e.g. '0.5 deg/s'"

    def _effect(self, t, out, mask, rngs):
        if rngs is None or len(rngs) != out.shape[0]:
            got = "none" if rngs is None else len(rngs)
            raise ValueError(f"noise fault on {self.sensor}: need one generator per run ({out.shape[0]}), got {got}")
        for i, rng in enumerate(rngs):
            e = rng.standard_normal(out.shape[1])
            out[i, mask] += self.magnitude * e[mask]


@_register
@dataclass(frozen=True)
class DropoutFault(Fault):
    """Signal lost: the output reads ``m`` (default 0), the ECU's substitute value."""

    kind: ClassVar[str] = "dropout"
    magnitude_default: ClassVar[Any] = 0.0
    magnitude_doc: ClassVar[str] = "substitute value, default 0"

    def _effect(self, t, out, mask, rngs):
        out[:, mask] = self.magnitude


def fault_from_config(cfg: Any, where: str) -> Fault:
    """One fault from a mapping with keys :data:`FAULT_KEYS` (strict).

    Parameters
    ----------
    cfg : mapping
        ``sensor``, ``kind`` (a key of :data:`FAULT_KINDS`), ``start``,
        optional ``end`` and ``magnitude``; values may carry units.
    where : str
        Location for error messages, e.g. ``"scenario.yaml.faults[0]"``.

    Returns
    -------
    Fault
        An instance of the kind's class, SI values.

    Raises
    ------
    ConfigError
        Not a mapping, unknown or missing key, unknown sensor or kind, bad
        value or unit.
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"{where}: expected a mapping with keys {', '.join(FAULT_KEYS)}, "
                          f"got {type(cfg).__name__}")
    check_keys(cfg, FAULT_KEYS, where)
    for key in ("sensor", "kind"):
        if cfg.get(key) is None:
            raise ConfigError(f"{where}.{key}: missing required key")
    sensor, kind = cfg["sensor"], cfg["kind"]
    if not isinstance(sensor, str) or sensor not in SENSOR_NAMES:
        raise ConfigError(f"{where}.sensor: unknown sensor '{sensor}'{closest(sensor, SENSOR_NAMES)}; "
                          f"expected one of {', '.join(SENSOR_NAMES)}")
    if not isinstance(kind, str) or kind not in FAULT_KINDS:
        raise ConfigError(f"{where}.kind: unknown fault kind '{kind}'{closest(kind, FAULT_KINDS)}; "
                          f"expected one of {', '.join(FAULT_KINDS)}")
    return FAULT_KINDS[kind].from_config(cfg, where)


def parse_faults(list_cfg: Any, where: str = "faults") -> list[Fault]:
    """Parse a YAML list of faults; ``None`` gives an empty list.

    Errors name the entry, e.g. ``scenario.yaml.faults[1].magnitude: ...``.

    Parameters
    ----------
    list_cfg : list of mapping or None
        Entries as for :func:`fault_from_config`.
    where : str
        Location for error messages.

    Returns
    -------
    list of Fault

    Raises
    ------
    ConfigError
        ``list_cfg`` is not a list, or an entry is invalid.

    Examples
    --------
    >>> parse_faults([{"sensor": "yaw_rate", "kind": "bias", "start": "3 s", "magnitude": "12 deg/s"}])
    [BiasFault(sensor='yaw_rate', start=3.0, end=None, magnitude=0.20943951023931956)]
    """
    if list_cfg is None:
        return []
    if not isinstance(list_cfg, (list, tuple)):
        raise ConfigError(f"{where}: expected a list of faults, got {type(list_cfg).__name__}")
    return [fault_from_config(c, f"{where}[{i}]") for i, c in enumerate(list_cfg)]


def apply_faults(faults: Sequence[Fault], t, measured: Mapping[str, np.ndarray],
                 rng_per_run: Sequence[np.random.Generator] | None = None) -> dict[str, np.ndarray]:
    """Apply ``faults`` in list order.

    Faulty signals are new arrays; signals without a fault are passed through
    (the same objects).  Inputs are never modified.

    Parameters
    ----------
    faults : sequence of Fault
    t : array_like (T,)
        Sample times [s].
    measured : mapping name -> array_like (n, T)
        Signals in SI; every fault's sensor must be among them.
    rng_per_run : sequence of n numpy.random.Generator, optional
        Needed by ``noise`` faults only; advanced by the call.

    Returns
    -------
    dict name -> ndarray (n, T)
        A new dict with every signal of ``measured``.

    Raises
    ------
    ConfigError
        A fault is on a sensor that is not in ``measured``.
    """
    out = dict(measured)
    for f in faults:
        if f.sensor not in out:
            raise ConfigError(f"{f.kind} fault on '{f.sensor}': no such measured signal "
                              f"(have {', '.join(measured)})")
        out[f.sensor] = f.apply(t, out[f.sensor], rng_per_run)
    return out


def fault_active_mask(faults: Sequence[Fault], t, sensor: str | None = None) -> np.ndarray:
    """Where any fault (on ``sensor``, if given) is active.

    Parameters
    ----------
    faults : sequence of Fault
    t : array_like (T,)
        Times [s].
    sensor : str, optional
        Only the faults on this sensor; ``None`` = all.

    Returns
    -------
    ndarray (T,) of bool
    """
    t = np.asarray(t, dtype=float)
    mask = np.zeros(t.shape, dtype=bool)
    for f in faults:
        if sensor is None or f.sensor == sensor:
            mask |= f.active(t)
    return mask
