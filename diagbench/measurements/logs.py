"""The one log loader of the commands on measurements (``compare``, ``fit``, ``explain``, ``diagnose``).

A vehicle and one or several logs (files or folders), with no mapping, one for
all logs or one per log, cut to ``start``/``end``, held channels rebuilt or
kept: each log loads with :func:`~diagbench.measurements.load_measurement` and
becomes :class:`~diagbench.measurements.inputs.ModelInputs` on its own.
"""
from __future__ import annotations

from pathlib import Path

from diagbench.core.errors import ConfigError
from diagbench.measurements.inputs import ModelInputs, model_inputs

__all__ = ["log_mappings", "load_logs", "load_inputs"]


def log_mappings(data, mapping) -> list:
    """The mapping of each log: none, one for all logs or one per log.

    Parameters
    ----------
    data : list
        The logs.
    mapping : list
        The mappings given (``--mapping``): none, one, or one per log.

    Returns
    -------
    list
        One mapping (or None) per log.

    Raises
    ------
    ConfigError
        Another number of mappings.
    """
    maps = list(mapping or [])
    if len(maps) not in (0, 1, len(data)):
        raise ConfigError(f"--mapping: give one mapping for all {len(data)} logs or one per --data, got {len(maps)}")
    return maps * len(data) if len(maps) == 1 else (maps or [None] * len(data))


def load_logs(vehicle, data, mapping=None, start=None, end=None, keep_held=False, progress=None):
    """The vehicle and each log with its model inputs, each log on its own (logs of different rates may be mixed).

    Parameters
    ----------
    vehicle : str or Path
        Vehicle file or shipped name.
    data : str, Path or list of them
        Measurement file(s) or folder(s).
    mapping : str, Path or list of them, optional
        Column mapping file(s): none, one for all logs or one per log.
    start, end : float, optional
        Cut each log to ``[start, end]`` seconds of log time.
    keep_held : bool
        Keep sample-and-hold channels raw instead of rebuilding them.
    progress : object, optional
        Its ``say(text)`` shows a stage message while loading, and its ``fraction(done, label)`` (if it
        has one) the share of each log loaded (:class:`~diagbench.cli.progress.Progress`).

    Returns
    -------
    tuple
        ``(VehicleParams, [Measurement, ...], [ModelInputs, ...])``, one measurement and inputs per log.
    """
    from vehicle_models.params import load_vehicle

    from diagbench.measurements.loader import load_measurement

    data = list(data) if isinstance(data, (list, tuple)) else [data]
    maps = mapping if isinstance(mapping, (list, tuple)) else ([mapping] if mapping else [])
    v = load_vehicle(vehicle)
    ms, inps = [], []
    for path, mp in zip(data, log_mappings(data, maps)):
        label = f"loading {Path(path).name}"
        if progress:
            progress.say(label)
        share = getattr(progress, "fraction", None)
        ms.append(load_measurement(path, mapping=mp, vehicle=v, start=start, end=end,
                                   held="keep" if keep_held else "reconstruct",
                                   progress=(lambda f, label=label: share(f, label)) if share else None))
        inps.append(model_inputs(ms[-1]))
    return v, ms, inps


def load_inputs(vehicle, data, mapping=None, start=None, end=None, keep_held=False, progress=None):
    """The vehicle, the log(s) and their model inputs side by side (:meth:`ModelInputs.concat`).

    Parameters
    ----------
    vehicle : str or Path
        Vehicle file or shipped name.
    data : str, Path or list of them
        Measurement file(s): logs of one rate.
    mapping : str, Path or list of them, optional
        Column mapping file(s): none, one for all logs or one per log.
    start, end : float, optional
        Cut each log to ``[start, end]`` seconds of log time.
    keep_held : bool
        Keep sample-and-hold channels raw instead of rebuilding them.
    progress : object, optional
        Its ``say(text)`` shows a stage message while loading.

    Returns
    -------
    tuple
        ``(VehicleParams, [Measurement, ...], ModelInputs)``.

    Raises
    ------
    DataError
        Logs of different sample steps.
    """
    v, ms, inps = load_logs(vehicle, data, mapping, start, end, keep_held, progress)
    return v, ms, ModelInputs.concat(inps)
