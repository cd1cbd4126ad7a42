"""The loaded measurement: cleaned canonical signals on kept segments, the raw file, the findings."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from diagbench.core.errors import ConfigError, DataError, closest
from diagbench.measurements.mapping import SIGNALS
from diagbench.measurements.quality import QualityReport
from diagbench.measurements.records import Segment

__all__ = ["Measurement"]


@dataclass
class Measurement:
    """Canonical signals in SI on one time base, restricted to the kept segments.

    Attributes
    ----------
    time : ndarray (T,)
        Seconds as in the file (a VBOX file keeps seconds since UTC midnight), strictly
        increasing; gaps only between :attr:`segments`.
    signals : dict
        Canonical name -> ndarray (T,) in SI, ISO 8855 signs; invalid samples bridged,
        held channels rebuilt (unless ``held="keep"``).
    source : str
        The file read.
    quality : QualityReport
        Sampling and signal quality of the file as read (after ``start``/``end``).
    origin : dict
        Canonical name -> ``{"column", "unit", "sign", "scale", "offset"}`` actually used.
    raw : dict
        ``"time"`` and every canonical name -> ndarray (N,): the whole file in SI, before
        any cut or cleaning.
    index : int ndarray (T,)
        Index into the :attr:`raw` arrays of each kept sample.
    valid : dict
        Canonical name -> bool ndarray (T,): False where the file's value was invalid
        (and was bridged, or left NaN for an optional channel).
    segments : list of Segment
        Kept stretches of uniform sampling (indices into :attr:`time`).
    dropped : list of DroppedSegment
        Samples of the file left out, with the reason (indices into :attr:`raw`).
    held : dict
        Canonical name -> HeldChannel, for sample-and-hold channels.
    invalid : dict
        Canonical name -> counts ``{"nonfinite", "limit", "spike", "bridged", "removed", "left"}``
        (JSON-ready), for channels with invalid samples.
    findings : list of Finding
        Everything the loader found and did, one line each (``str(f)``).
    cut : dict
        ``{"start", "end"}`` as given [s of log time] (None when not given).
    """

    time: np.ndarray
    signals: dict
    source: str
    quality: QualityReport
    origin: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict)
    index: np.ndarray | None = None
    valid: dict = field(default_factory=dict)
    segments: list = field(default_factory=list)
    dropped: list = field(default_factory=list)
    held: dict = field(default_factory=dict)
    invalid: dict = field(default_factory=dict)
    findings: list = field(default_factory=list)
    cut: dict = field(default_factory=lambda: {"start": None, "end": None})

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        if name not in self.signals:
            raise DataError(f"{self.source}: no signal '{name}'{closest(name, self.signals)}")
        return self.signals[name]

    @property
    def duration(self) -> float:
        """``time[-1] - time[0]`` [s] (gaps between segments included)."""
        return float(self.time[-1] - self.time[0])

    @property
    def t0_file(self) -> float:
        """Time of the file's first sample [s]: log time is ``time - t0_file``."""
        t = self.raw.get("time")
        return float(t[0]) if t is not None and len(t) else float(self.time[0])

    @property
    def log_time(self) -> np.ndarray:
        """Seconds since the file's first sample, the time base of ``start`` and ``end``."""
        return self.time - self.t0_file

    def select(self, i: int) -> "Measurement":
        """One kept segment as a measurement of its own (uniform sampling, no gap).

        Parameters
        ----------
        i : int
            Index into :attr:`segments` (negative counts from the end).

        Returns
        -------
        Measurement
            Same source, quality, origin, raw, held, invalid and findings.

        Raises
        ------
        ConfigError
            ``i`` is not a segment index.
        """
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not -len(self.segments) <= i < len(
                self.segments):
            raise ConfigError(f"segment: expected an index below {len(self.segments)}, got {i!r}")
        s = self.segments[i].slice
        seg = Segment(0, self.segments[i].n, self.segments[i].t0, self.segments[i].t1)
        return replace(self, time=self.time[s], signals={k: v[s] for k, v in self.signals.items()},
                       index=None if self.index is None else self.index[s],
                       valid={k: v[s] for k, v in self.valid.items()}, segments=[seg])

    def split(self) -> list["Measurement"]:
        """All kept segments, each as a measurement (:meth:`select`).

        Returns
        -------
        list of Measurement
        """
        return [self.select(i) for i in range(len(self.segments))]

    def longest(self) -> "Measurement":
        """The longest kept segment (the first of equals), as a measurement.

        Returns
        -------
        Measurement
        """
        return self.select(int(np.argmax([s.duration for s in self.segments])))

    def report_dict(self) -> dict:
        """What the loader did, as plain JSON-ready data.

        Returns
        -------
        dict
            ``cut``, ``segments``, ``dropped``, ``held``, ``invalid`` and ``findings`` (messages).
        """
        return {"cut": dict(self.cut), "segments": [s.to_dict() for s in self.segments],
                "dropped": [d.to_dict() for d in self.dropped],
                "held": {k: h.to_dict() for k, h in self.held.items()},
                "invalid": {k: dict(v) for k, v in self.invalid.items()},
                "findings": [str(f) for f in self.findings]}

    def to_csv(self, path) -> Path:
        """Write canonical columns in SI (plain names, shortest round-trip numbers).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        path = Path(path)
        names = [n for n in SIGNALS if n in self.signals]
        cols = [self.time] + [self.signals[n] for n in names]
        with path.open("w", encoding="utf-8", newline="") as f:
            f.write(f"# diagbench measurement in SI units (ISO 8855), read from {self.source}\n")
            f.write(",".join(["time"] + names) + "\n")
            for row in zip(*cols):
                f.write(",".join("" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")
        return path
