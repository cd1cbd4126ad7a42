"""The replay of a recorded steer (and speed) from a CSV file, and the reading of that file."""
from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from vehicle_models.linear import MIN_SPEED
from diagbench.simulation.maneuver_base import Maneuver
from diagbench.core.errors import ConfigError, DataError, DiagbenchError, closest
from diagbench.core.schema import REQUIRED, Field
from diagbench.core.units import convert_to_si

__all__ = ["Replay"]


_HEADER = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:[\[(]\s*(.*?)\s*[\])])?\s*$")
_COLUMNS = {"time": "time", "steer": "angle", "speed": "speed"}


class Replay(Maneuver):
    """Replay a recorded steer (and speed) from a CSV file, linearly interpolated.

    Columns ``time``, ``steer`` (front road-wheel angle), ``speed`` (optional if the ``speed``
    key is given, which overrides it); header units such as ``steer [deg]`` or ``speed [km/h]``
    are converted to SI (no unit = SI).  Time is shifted to start at 0; outside the record the
    end values are held.

    Parameters
    ----------
    params, vehicle, base_dir, where
        As for :class:`~diagbench.simulation.maneuver_base.Maneuver` (a relative ``file`` is
        resolved against ``base_dir``).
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
