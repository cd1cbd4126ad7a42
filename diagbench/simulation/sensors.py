"""Inertial sensor models applied to whole sampled time series.

The diagnosis does not feed back into the plant, so the plant's true signals
are first sampled at the ECU rate (:func:`sample`) and then measured all at
once, batched over runs: arrays ``(n_runs, n_steps)``.  For each sensor the
chain is (physical order: the fault acts on the sensor element / signal
before the ECU's converter reads it)::

    true -> + bias -> + white noise -> faults -> clip to +-range -> round to resolution

``noise_std`` is the standard deviation per ECU sample.  Randomness: run ``i``
draws only from its own generator ``rng_per_run[i]`` (see
:func:`run_generators`), first one block of ``(3, T)`` standard normals for the
sensors in the order :data:`SENSOR_NAMES` (always all three, so a sensor's
noise does not depend on which others are measured), then the noise faults in
list order.  Run ``i``'s output therefore does not depend on the batch size or
on the other runs.  The generators are advanced: measuring twice with the same
generators gives fresh noise.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Sequence

import numpy as np

from vehicle_models.component_params import SENSOR_FIELDS, SENSOR_NAMES, SensorSpec

from diagbench.core.errors import ConfigError, closest
from diagbench.simulation.faults import TIME_TOL, Fault, apply_faults
from diagbench.core.schema import check_keys, read_mapping

__all__ = [
    "SensorBank",
    "SENSOR_NAMES",
    "DEFAULT_ECU_DT",
    "sample",
    "ecu_times",
    "run_generators",
    "override_specs",
]

#: default ECU period [s] (100 Hz)
DEFAULT_ECU_DT = 0.01


def run_generators(seed: int | None, n: int, first: int = 0) -> list[np.random.Generator]:
    """Independent per-run generators from a scenario seed.

    Run ``i`` gets ``default_rng(SeedSequence(seed).spawn(...)[i])``, i.e. the
    child ``SeedSequence(seed, spawn_key=(i,))``.  It depends only on ``seed``
    and ``i``, not on ``n``, so ``first`` lets a study resume at run ``first``
    (runs ``first .. first+n-1``) without creating the earlier ones.

    Parameters
    ----------
    seed : int
        Scenario seed (``>= 0``).
    n : int
        Number of runs (``>= 0``).
    first : int
        Index of the first run (``>= 0``).

    Returns
    -------
    list of numpy.random.Generator
        ``n`` generators, for runs ``first .. first+n-1``.

    Raises
    ------
    ConfigError
        ``seed`` is None, a bool, not an integer or negative.
    ValueError
        ``n`` or ``first`` is negative.

    Examples
    --------
    >>> a = run_generators(7, 3)
    >>> b = run_generators(7, 1, first=2)
    >>> bool(a[2].standard_normal() == b[0].standard_normal())
    True
    """
    if seed is None or isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed: expected a non-negative integer, got {seed!r}")
    if n < 0 or first < 0:
        raise ValueError(f"run_generators: n and first must be >= 0, got n={n}, first={first}")
    root = np.random.SeedSequence(int(seed))
    return [
        np.random.default_rng(np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key + (i,)))
        for i in range(first, first + n)
    ]


def ecu_times(n_steps: int, ecu_dt: float = DEFAULT_ECU_DT, first: int = 0) -> np.ndarray:
    """ECU tick times ``k * ecu_dt`` for ``k = first .. first+n_steps-1``.

    For an integer rate (``1/ecu_dt`` whole, e.g. 100 Hz) ticks are computed as
    ``k / rate``, so ``t[300]`` is exactly ``3.0``.

    Parameters
    ----------
    n_steps : int
        Number of ticks.
    ecu_dt : float
        ECU period [s], ``> 0``.
    first : int
        Index of the first tick.

    Returns
    -------
    ndarray (n_steps,)
        Tick times [s].

    Raises
    ------
    ValueError
        ``ecu_dt`` is not positive.

    Examples
    --------
    >>> ecu_times(3, 0.01, first=300).tolist()
    [3.0, 3.01, 3.02]
    """
    if not ecu_dt > 0:
        raise ValueError(f"ecu_dt must be > 0, got {ecu_dt!r}")
    k = np.arange(first, first + n_steps, dtype=float)
    rate = 1.0 / ecu_dt
    if abs(rate - round(rate)) < 1e-9 * rate:
        return k / round(rate)
    return k * ecu_dt


def sample(t_plant, signal, ecu_dt: float = DEFAULT_ECU_DT):
    """Sample plant signals at the ECU ticks ``k * ecu_dt``.

    Each tick takes the plant value at the latest plant time ``<=`` the tick
    (sample and hold; within :data:`~diagbench.simulation.faults.TIME_TOL`).  Ticks cover
    ``t_plant[0] .. t_plant[-1]``.

    Parameters
    ----------
    t_plant : (N,) array
        Strictly increasing plant times [s].
    signal : array (..., N) or mapping name -> array (..., N)
        Plant signals, time on the last axis.
    ecu_dt : float
        ECU period [s].

    Returns
    -------
    t_ecu : ndarray (T,)
        ECU tick times [s] (:func:`ecu_times`).
    sampled : ndarray (..., T) or dict name -> ndarray (..., T)
        The signals at those ticks, of the same kind as ``signal``.

    Raises
    ------
    ValueError
        ``t_plant`` is empty, not 1-D or not strictly increasing, ``ecu_dt``
        is not positive, or a signal's last axis does not match ``t_plant``.
    """
    t_plant = np.asarray(t_plant, dtype=float)
    if t_plant.ndim != 1 or t_plant.size == 0:
        raise ValueError(f"sample: t_plant must be a non-empty 1-D array, got shape {t_plant.shape}")
    if t_plant.size > 1 and not np.all(np.diff(t_plant) > 0):
        raise ValueError("sample: t_plant must be strictly increasing")
    if not ecu_dt > 0:
        raise ValueError(f"sample: ecu_dt must be > 0, got {ecu_dt!r}")
    k0 = int(np.ceil((t_plant[0] - TIME_TOL) / ecu_dt))
    k1 = int(np.floor((t_plant[-1] + TIME_TOL) / ecu_dt))
    t_ecu = ecu_times(max(k1 - k0 + 1, 0), ecu_dt, first=k0)
    idx = np.searchsorted(t_plant, t_ecu + TIME_TOL, side="right") - 1

    def pick(name, x):
        x = np.asarray(x)
        if x.shape[-1:] != t_plant.shape:
            raise ValueError(f"sample: {name} has {x.shape[-1] if x.ndim else 0} samples on its last axis, "
                             f"t_plant has {t_plant.size}")
        return x[..., idx]

    if isinstance(signal, Mapping):
        return t_ecu, {k: pick(f"signal '{k}'", v) for k, v in signal.items()}
    return t_ecu, pick("signal", signal)


def override_specs(specs: Mapping[str, SensorSpec], cfg_mapping: Any, where: str = "sensors") -> dict[str, SensorSpec]:
    """Merge a scenario's ``sensors:`` section over ``specs``.

    Parameters
    ----------
    specs : mapping name -> SensorSpec
        The vehicle's sensors (not modified).
    cfg_mapping : mapping or None
        ``{sensor: {field: value}}`` with the fields of
        :data:`vehicle_models.component_params.SENSOR_FIELDS` (strict keys, units,
        bounds); fields not given keep their value from ``specs`` (or the
        schema default for a sensor not in ``specs``).  ``None`` = no change.
    where : str
        Location for error messages, e.g. ``"scenario.yaml.sensors"``.

    Returns
    -------
    dict name -> SensorSpec
        A new dict.

    Raises
    ------
    ConfigError
        Unknown sensor or field, bad unit or value out of bounds.
    """
    out = dict(specs)
    if cfg_mapping is None:
        return out
    check_keys(cfg_mapping, SENSOR_FIELDS, where)
    for name, cfg in cfg_mapping.items():
        base = out.get(name) or SensorSpec(**read_mapping({}, SENSOR_FIELDS[name], f"{where}.{name}"))
        fields = {k: dataclasses.replace(f, default=getattr(base, k)) for k, f in SENSOR_FIELDS[name].items()}
        out[name] = SensorSpec(**read_mapping(cfg, fields, f"{where}.{name}"))
    return out


class SensorBank:
    """The three inertial sensors of one vehicle.

    Parameters
    ----------
    specs : mapping name -> SensorSpec
        Names among :data:`SENSOR_NAMES` (e.g. ``vehicle.sensors``), values in
        SI: ``noise_std >= 0``, ``resolution >= 0``, ``range > 0``, finite ``bias``.

    Attributes
    ----------
    specs : dict name -> SensorSpec
        The given sensors, in the order of :data:`SENSOR_NAMES`.

    Raises
    ------
    ConfigError
        ``specs`` is not a mapping, names an unknown sensor, or holds a value
        that is not a valid ``SensorSpec``.
    """

    def __init__(self, specs: Mapping[str, SensorSpec]):
        if not isinstance(specs, Mapping):
            raise ConfigError(f"sensors: expected a mapping of sensor names to SensorSpec, got {type(specs).__name__}")
        check_keys(specs, SENSOR_NAMES, "sensors")
        for name, s in specs.items():
            if not isinstance(s, SensorSpec):
                raise ConfigError(f"sensors.{name}: expected a SensorSpec, got {type(s).__name__}")
            if not (s.noise_std >= 0 and s.resolution >= 0 and s.range > 0 and np.isfinite(s.bias)):
                raise ConfigError(f"sensors.{name}: need noise_std >= 0, resolution >= 0, range > 0 "
                                  f"and a finite bias, got {s}")
        self.specs: dict[str, SensorSpec] = {n: specs[n] for n in SENSOR_NAMES if n in specs}

    def __repr__(self) -> str:
        return f"SensorBank({self.specs!r})"

    def to_dict(self) -> dict:
        """SI mapping of the specs.

        Returns
        -------
        dict
            ``{sensor: {field: value}}`` as floats; non-finite values (an
            infinite range) are left out.
        """
        return {n: {k: float(v) for k, v in dataclasses.asdict(s).items() if np.isfinite(v)}
                for n, s in self.specs.items()}

    def measure(self, true: Mapping[str, np.ndarray], rng_per_run: Sequence[np.random.Generator],
                faults: Sequence[Fault] = (), t=None) -> dict[str, np.ndarray]:
        """Measured signals from true ones sampled at the ECU rate.

        Parameters
        ----------
        true : mapping name -> (n, T) array
            True signals (SI) of some or all sensors of the bank.
        rng_per_run : sequence of n numpy Generators
            One per run (:func:`run_generators`); advanced by the call.
        faults : sequence of Fault
            Injected after the noise, before range clipping and quantization.
        t : (T,) array, optional
            ECU tick times [s]; required when ``faults`` is not empty.

        Returns
        -------
        dict name -> ndarray (n, T)
            Measured signals (new arrays; inputs are not modified), one entry
            per signal of ``true``.

        Raises
        ------
        ValueError
            No signal, shapes that differ or are not 2-D, one generator per run
            missing, ``t`` missing with faults or of the wrong shape.
        ConfigError
            A signal names a sensor that is not in the bank, or a fault is on
            a sensor that is not in ``true``.
        """
        if not true:
            raise ValueError("measure: no true signals given")
        for name in true:
            if name not in self.specs:
                raise ConfigError(f"measure: no sensor '{name}' in the bank{closest(name, self.specs)} "
                                  f"(have {', '.join(self.specs)})")
        arrays = {n: np.asarray(v, dtype=float) for n, v in true.items()}
        shape = next(iter(arrays.values())).shape
        for n, a in arrays.items():
            if a.ndim != 2 or a.shape != shape:
                raise ValueError(f"measure: true '{n}' has shape {a.shape}; expected (n_runs, n_steps), "
                                 f"the same for all sensors {shape}")
        n_runs, n_steps = shape
        if len(rng_per_run) != n_runs:
            raise ValueError(f"measure: need one generator per run ({n_runs}), got {len(rng_per_run)}")
        if faults and t is None:
            raise ValueError("measure: the ECU times t are needed to inject faults")
        if t is not None and np.shape(t) != (n_steps,):
            raise ValueError(f"measure: t has shape {np.shape(t)}, expected ({n_steps},)")

        z = np.empty((len(SENSOR_NAMES), n_runs, n_steps))
        for i, rng in enumerate(rng_per_run):
            z[:, i, :] = rng.standard_normal((len(SENSOR_NAMES), n_steps))
        raw = {n: a + self.specs[n].bias + self.specs[n].noise_std * z[SENSOR_NAMES.index(n)]
               for n, a in arrays.items()}
        if faults:
            raw = apply_faults(faults, t, raw, rng_per_run)
        out = {}
        for n, y in raw.items():
            s = self.specs[n]
            y = np.clip(y, -s.range, s.range)
            if s.resolution > 0:
                y = np.round(y / s.resolution) * s.resolution
            out[n] = y + 0.0  # no negative zeros
        return out
