"""The CLI's one-line progress display on a terminal: stage messages, items done, rate and time left.

The library reports progress through a callback (``progress=`` of
:func:`~diagbench.studies.runner.run_sweep`, :func:`~diagbench.validation.loop.explain`);
the commands pass a :class:`Progress`, which writes nothing unless stderr (or the stream it
was given) is a terminal.
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress", "MAX_RATE_HZ"]

MAX_RATE_HZ = 10.0  #: most lines a second of :meth:`Progress.fraction`


class Progress:
    """A one-line progress display on a terminal (silent unless the stream is a TTY).

    Three kinds of line, each rewriting the last: a bar of items done (a sweep's runs:
    ``sweep [####....] 40/100 runs, 10.0 runs/s, 0:06 left``), stage messages
    (``explain: loading log.csv``, ``explain: tyre_relaxation (3/9, 12 s, about 24 s left)``) and the
    share of one job done (``compare: loading big.csv  42% (0:03 left)``, :meth:`fraction`).

    Parameters
    ----------
    total : int, optional
        Items of the whole job (the bar).
    done : int
        Items already done (a resumed sweep; not counted in the rate).
    stream : file, optional
        Default ``sys.stderr``.
    stage : str
        What runs (``sweep``, ``explain``, ...): the first word of the line.
    """

    def __init__(self, total: int | None = None, done: int = 0, stream=None, stage: str = "sweep"):
        self.stage, self.stream = stage, stream or sys.stderr
        self.active = bool(getattr(self.stream, "isatty", lambda: False)())
        self.total, self.first, self.done = total, done, done
        self.t0 = time.monotonic()
        self._job, self._job_t0, self._shown, self._shown_at = None, self.t0, -1.0, self.t0

    def say(self, text: str) -> None:
        """Show a stage message (a terminal only).

        Parameters
        ----------
        text : str
        """
        if self.active:
            self.stream.write(f"\r\033[K{self.stage}: {text}")
            self.stream.flush()

    def __call__(self, done: int, total: int | None = None, label: str | None = None) -> None:
        """Show progress: ``done`` items of :attr:`total` on the bar, or with ``label`` a step of ``total``.

        Parameters
        ----------
        done : int
            Items (runs) done, or steps done with ``label``.
        total : int, optional
            Steps of the job (with ``label``).
        label : str, optional
            The step that runs (``progress(done, total, label)``, e.g. an explain candidate).
        """
        if label is not None:
            el = time.monotonic() - self.t0
            left = el / max(done, 1) * max(total - done, 0)
            self.say(f"{label} ({done}/{total}, {el:.0f} s, about {left:.0f} s left)")
            return
        self.done = done
        if self.active:
            self._bar(done)

    def fraction(self, done: float, label: str) -> None:
        """Show ``label  42% (0:03 left)``: the share ``done`` (0 to 1) of one job, e.g. a log loaded (a terminal
        only; at most :data:`MAX_RATE_HZ` lines a second, the first and the last always).

        Parameters
        ----------
        done : float
            Share of the job done, 0 to 1.
        label : str
            The job; a new label starts a new job (its own clock for the time left).
        """
        if not self.active:
            return
        now = time.monotonic()
        if label != self._job or done <= 0.0:
            self._job, self._job_t0, self._shown = label, now, -1.0
        done = min(max(float(done), 0.0), 1.0)
        if done < 1.0 and self._shown >= 0.0 and now - self._shown_at < 1.0 / MAX_RATE_HZ:
            return
        el = now - self._job_t0
        left = el / done * (1.0 - done) if done > 0 else float("nan")
        eta = "?" if left != left else f"{int(left) // 60}:{int(left) % 60:02d}"
        self._shown, self._shown_at = done, now
        self.say(f"{label} {100.0 * done:3.0f}% ({eta} left)")

    def _bar(self, done: int) -> None:
        el = time.monotonic() - self.t0
        rate = (done - self.first) / el if el > 0 else 0.0
        left = (self.total - done) / rate if rate > 0 else float("nan")
        width = 24
        fill = int(width * done / max(self.total, 1))
        eta = "?" if left != left else f"{int(left) // 60}:{int(left) % 60:02d}"
        self.stream.write(f"\r\033[K{self.stage} [{'#' * fill}{'.' * (width - fill)}] {done}/{self.total} runs, "
                          f"{rate:.1f} runs/s, {eta} left")
        self.stream.flush()

    def close(self) -> None:
        """Clear the line."""
        if self.active:
            self.stream.write("\r\033[K")
            self.stream.flush()
