"""A study whose base is a set of fault-free measured logs instead of a scenario (``base:``).

::

    name: tune_on_logs
    base:
      logs: [logs/day1_*.csv, logs/extra.csv]   # paths or globs, relative to the study file
      vehicle: sedan                            # the observers' model: shipped name or vehicle file
      mapping: logs/mapping.yaml                # optional, one for all logs
      diagnosis: {thresholds: {...}}            # optional: the scenario's diagnosis keys
      settle: 0.5 s                             # optional: no decision after each (re)start
      window: 10 s                              # optional: length of a fault-free run
    runs: 300                                   # faulty runs (the fault-free runs come from the logs)
    axes:
      fault.sensor: {choice: [ay, yaw_rate, roll_rate]}
      fault.magnitude: {yaw_rate: {choice: [2 deg/s, 5 deg/s]}, ...}

The logs are loaded once (as ``diagnose`` loads them) and each gap-free piece is put on the
ECU grid (:func:`diagbench.diagnosis.logs.ecu_pieces`).  The runs:

* **fault-free runs** (runs ``0 .. W-1``): the logs as they are, the diagnosed time of each
  piece (after ``settle``) cut into equal windows of about ``window`` seconds; a window is one
  fault-free run, its exposure its length.  The logs are measured, not simulated: a fault-free
  run has no sensor noise of its own, so each stretch of driving is counted exactly once;
* **faulty runs** (runs ``W ..``, ``runs`` of them): faulty run ``j`` is on log
  ``(j // G) % L`` (``G`` grid points, ``L`` logs), its fault drawn from the study's axes; the
  fault start is drawn uniformly (seeded, ``SeedSequence(seed, spawn_key=(i, crc32("fault.start")))``)
  on the ECU steps of the log's diagnosed time that leave ``tune.horizon`` before the end of
  its piece.  The fault stays on to the end of the piece.

Axes on logs: ``fault.sensor`` (no ``none``: the fault-free runs are the logs), ``fault.kind``,
``fault.magnitude``, ``thresholds.<sensor>``, ``poles.<sensor>`` and ``seed`` (of ``noise``
faults).  Axes of the plant (``speed``, ``duration``, ``maneuver``, ``vehicle.<parameter>``) and
of the fault time (``fault.start``, ``fault.end``) are refused.
"""
from __future__ import annotations

import glob
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from diagbench.core.errors import ConfigError, DiagbenchError
from diagbench.core.schema import Field, check_keys, read_mapping

__all__ = ["LogBase", "read_log_base", "check_log_axis", "LOG_BASE_KEYS", "LOG_AXES", "WINDOW"]

#: length of a fault-free run cut from a log [s] (``base.window``)
WINDOW = 10.0
LOG_BASE_KEYS = ("logs", "vehicle", "mapping", "diagnosis", "settle", "window")
_FIELDS = {"settle": Field("time", default=0.5, minimum=0.0, maximum=60.0, doc="no decision after each restart"),
           "window": Field("time", default=WINDOW, positive=True, doc="length of a fault-free run")}
#: the axes a study on logs accepts
LOG_AXES = ("fault.sensor", "fault.kind", "fault.magnitude", "thresholds.<sensor>", "poles.<sensor>", "seed")


def check_log_axis(name: str, where: str) -> None:
    """Refuse an axis that has no meaning on measured logs.

    Parameters
    ----------
    name : str
        The axis as written.
    where : str
        ``file.axes.name``, for the message.

    Raises
    ------
    ConfigError
        A plant axis or a fault-time axis.
    """
    head = name.partition(".")[0]
    if name in ("fault.start", "fault.end"):
        raise ConfigError(f"{where}: on measured logs (base: logs) the fault start is drawn inside each log "
                          f"and the fault stays on; remove the {name} axis")
    if name in ("speed", "duration", "maneuver") or head in ("maneuver", "vehicle"):
        raise ConfigError(f"{where}: '{name}' varies the simulated plant, and the base is measured logs "
                          f"(base: logs); axes on logs: {', '.join(LOG_AXES)}")


def _expand(patterns, where: str, base_dir: Path) -> list:
    """The log files of ``base.logs``: paths or globs relative to the study file, in order, each once."""
    if isinstance(patterns, str):
        patterns = [patterns]
    if not isinstance(patterns, list) or not patterns:
        raise ConfigError(f"{where}.logs: expected a list of log files (paths or globs), got {patterns!r}")
    out = []
    for i, pat in enumerate(patterns):
        if not isinstance(pat, str) or not pat:
            raise ConfigError(f"{where}.logs[{i}]: expected a file path or glob, got {pat!r}")
        p = Path(pat) if Path(pat).is_absolute() else base_dir / pat
        hits = sorted(Path(h) for h in glob.glob(str(p))) if glob.has_magic(pat) else ([p] if p.is_file() else [])
        if not hits:
            raise ConfigError(f"{where}.logs[{i}]: log '{pat}' not found (looked for {p})")
        out += [h for h in hits if h not in out]
    return out


@dataclass
class LogBase:
    """The fault-free logs a study injects its faults onto (what ``scenario`` is to a simulated study).

    Parameters
    ----------
    paths : tuple of Path
        The log files, in ``base.logs`` order.
    vehicle : VehicleParams
        The observers' model.
    diagnosis : Diagnosis
    settle, window : float
        [s] (module docstring).
    pieces : list of tuple
        ``(log, t, columns)`` per gap-free piece on the ECU grid (:func:`~diagbench.diagnosis.logs.ecu_pieces`).
    raw : dict
        ``{"base": ..., "diagnosis": ..., "logs": [[name, sha256], ...]}`` (the sweep's manifest).
    base_dir : Path
        The study file's folder (paths are relative to it).
    source : str or None
        Unused (a scenario's file); the logs are checked as inputs instead.
    findings : list of str
    faults : tuple
        Empty: a log carries no fault of its own (the study's axes inject them).
    is_logs : bool
        True: what tells a study on logs from one on a scenario.
    """

    paths: tuple
    vehicle: object
    diagnosis: object
    settle: float
    window: float
    pieces: list
    raw: dict
    base_dir: Path
    source: str | None = None
    findings: list = field(default_factory=list)
    faults: tuple = ()
    is_logs: bool = True

    @property
    def name(self) -> str:
        """What the ``scenario`` column says: ``logs``."""
        return "logs"

    @property
    def speed_range(self) -> tuple:
        """Lowest and highest logged speed [m/s] (the observer bank is designed over it)."""
        return (min(float(np.min(c["speed"])) for _, _, c in self.pieces),
                max(float(np.max(c["speed"])) for _, _, c in self.pieces))

    def settle_steps(self, piece: int) -> int:
        """ECU steps without decisions at the start of a piece."""
        return min(self.pieces[piece][1].size, int(round(self.settle * self.diagnosis.ecu_rate)))

    def windows(self) -> list:
        """The fault-free runs: ``(log, piece, first step, end step)``, in log then time order."""
        out = []
        for p, (k, t, _) in enumerate(self.pieces):
            a = self.settle_steps(p)
            n = t.size - a
            if n <= 0:
                continue
            m = max(1, int(round(n / (self.window * self.diagnosis.ecu_rate))))
            edges = a + np.round(np.linspace(0, n, m + 1)).astype(int)
            out += [(k, p, int(edges[j]), int(edges[j + 1])) for j in range(m)]
        return out

    def fault_steps(self, log: int, horizon: float) -> list:
        """The ECU steps of ``log`` a fault may start at: ``(piece, first, end)`` ranges.

        A start leaves ``horizon`` seconds before the end of its piece and comes after ``settle``.
        """
        H = int(round(horizon * self.diagnosis.ecu_rate))
        out = []
        for p, (k, t, _) in enumerate(self.pieces):
            a, b = self.settle_steps(p), t.size - H
            if k == log and b > a:
                out.append((p, a, b))
        return out

    def describe(self) -> str:
        """One line: the logs, their diagnosed hours, the windows."""
        w = self.windows()
        hours = sum(b - a for *_, a, b in w) / self.diagnosis.ecu_rate / 3600
        return f"{len(self.paths)} log(s), {hours * 60:.1f} min diagnosed, {len(w)} fault-free window(s)"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_log_base(data, where: str, base_dir: Path | None = None) -> LogBase:
    """Validate a study's ``base:`` mapping and load its logs (once).

    Parameters
    ----------
    data : dict
        The ``base:`` mapping as read.
    where : str
        ``file.base``, for messages.
    base_dir : Path, optional
        Folder the paths are relative to (the study file's).

    Returns
    -------
    LogBase

    Raises
    ------
    ConfigError, DataError
        Unknown keys, a missing log, vehicle or mapping, a log that cannot be read (a column
        missing), or logs too short for a fault and its detection horizon.
    """
    from vehicle_models.params import load_vehicle

    from diagbench.diagnosis.logs import ecu_pieces
    from diagbench.measurements.inputs import model_inputs
    from diagbench.measurements.loader import load_measurement
    from diagbench.simulation.scenario import read_diagnosis

    base_dir = Path(base_dir or ".")
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping (logs, vehicle, mapping, diagnosis, settle, window)")
    check_keys(data, LOG_BASE_KEYS, where)
    if not isinstance(data.get("vehicle"), str) or not data["vehicle"]:
        raise ConfigError(f"{where}.vehicle: missing required key (a shipped vehicle name or a vehicle file)")
    paths = _expand(data.get("logs"), where, base_dir)
    vehicle = load_vehicle(data["vehicle"], base=base_dir)
    mapping = data.get("mapping")
    if mapping is not None:
        mp = Path(mapping) if Path(mapping).is_absolute() else base_dir / mapping
        if not mp.is_file():
            raise ConfigError(f"{where}.mapping: mapping file '{mapping}' not found (looked for {mp})")
        mapping = mp
    diag_raw = data.get("diagnosis") or {}
    diagnosis = read_diagnosis(dict(diag_raw), f"{where}.diagnosis")
    vals = read_mapping({k: data.get(k) for k in _FIELDS}, _FIELDS, where)
    inputs = []
    for i, p in enumerate(paths):
        try:
            m = load_measurement(p, mapping=mapping, vehicle=vehicle)
            inputs.append(model_inputs(m))
        except DiagbenchError as err:
            raise type(err)(f"{where}.logs[{i}] ({p.name}): {err}") from None
    pieces, findings, _ = ecu_pieces(inputs, float(diagnosis.ecu_rate))
    raw = {"base": {k: v for k, v in data.items()}, "diagnosis": dict(diag_raw),
           "logs": [[p.name, _sha256(p)] for p in paths], "vehicle": vehicle.to_dict()}
    return LogBase(tuple(paths), vehicle, diagnosis, vals["settle"], vals["window"], pieces, raw, base_dir,
                   findings=findings)
