"""Small frozen records of what the loader found and did: findings, segments, held channels."""
from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["Finding", "Segment", "DroppedSegment", "HeldChannel", "FINDING_KINDS"]

#: kinds of :class:`Finding`, in the order a log is processed
FINDING_KINDS = ("read", "units", "limits", "repeated", "cut", "gap", "held", "invalid", "dropped", "segments")


@dataclass(frozen=True)
class Finding:
    """One human-readable line about what the loader found or did.

    Parameters
    ----------
    kind : str
        One of :data:`FINDING_KINDS`: ``read`` (how the file was read), ``units``
        (unit metadata of the file), ``limits`` (a channel loaded without its physical
        limits), ``repeated`` (repeated rows and time stamps, dropped), ``cut``
        (``start``/``end``), ``gap`` (time breaks), ``held`` (sample-and-hold channels),
        ``invalid`` (impossible values), ``dropped`` (samples left out) and ``segments``
        (what was kept).
    message : str
        The line to show to the user (``str(finding)``).
    signal : str, optional
        The canonical signal it concerns, if any.
    """

    kind: str
    message: str
    signal: str | None = None

    def __str__(self) -> str:
        return self.message

    def to_dict(self) -> dict:
        """Plain JSON-ready data.

        Returns
        -------
        dict
            ``{"kind", "message", "signal"}``.
        """
        return asdict(self)


@dataclass(frozen=True)
class Segment:
    """A kept stretch of uniform sampling: samples ``start:stop`` of the measurement's arrays.

    Parameters
    ----------
    start, stop : int
        Half-open indices into ``Measurement.time`` and ``Measurement.signals``.
    t0, t1 : float
        Time of the first and of the last sample [s] (the file's time base).
    """

    start: int
    stop: int
    t0: float
    t1: float

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.stop - self.start

    @property
    def duration(self) -> float:
        """``t1 - t0`` [s]."""
        return self.t1 - self.t0

    @property
    def slice(self) -> slice:
        """``slice(start, stop)``."""
        return slice(self.start, self.stop)

    def to_dict(self) -> dict:
        """Plain JSON-ready data.

        Returns
        -------
        dict
            ``{"start", "stop", "t0", "t1"}``.
        """
        return asdict(self)


@dataclass(frozen=True)
class DroppedSegment:
    """Samples ``start:stop`` of ``Measurement.raw`` (the whole file) left out, and why.

    Parameters
    ----------
    start, stop : int
        Half-open indices into the arrays of ``Measurement.raw``.
    t0, t1 : float
        Time of the first and of the last sample [s] (the file's time base).
    reason : str
        Why they were left out (e.g. shorter than ``min_segment``).
    """

    start: int
    stop: int
    t0: float
    t1: float
    reason: str

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.stop - self.start

    def to_dict(self) -> dict:
        """Plain JSON-ready data.

        Returns
        -------
        dict
            ``{"start", "stop", "t0", "t1", "reason"}``.
        """
        return asdict(self)


@dataclass(frozen=True)
class HeldChannel:
    """A sample-and-hold channel: it changes only every ``period`` samples.

    Parameters
    ----------
    signal : str
        Canonical name.
    period : float
        Mean number of log samples between updates.
    rate_hz : float
        Effective update rate [Hz] (``log_rate_hz / period``).
    log_rate_hz : float
        Sampling rate of the log [Hz].
    updates : int
        Number of value changes seen.
    reconstructed : bool
        True when the loader rebuilt it by interpolation between its updates.
    """

    signal: str
    period: float
    rate_hz: float
    log_rate_hz: float
    updates: int
    reconstructed: bool

    def to_dict(self) -> dict:
        """Plain JSON-ready data.

        Returns
        -------
        dict
            The fields by name.
        """
        return asdict(self)
