"""Segments of uniform sampling: split a log at time breaks and long invalid runs, drop short pieces.

A *piece* is a half-open index range ``(a, b)`` into the arrays of the whole file.
Every sample that ends up outside the kept segments is recorded with its reason in a
:class:`Removal`, so that nothing is dropped silently.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from diagbench.measurements.quality import GAP_FACTOR
from diagbench.measurements.records import DroppedSegment, Finding, Segment

__all__ = ["Removal", "time_pieces", "split_pieces", "trim_pieces", "keep_pieces", "assemble", "MAX_REPORTED"]

MAX_REPORTED = 10  #: most findings of one kind listed one by one (the rest are counted)


class Removal:
    """Why each sample of the file was left out (``code 0`` = kept).

    Parameters
    ----------
    n : int
        Number of samples in the file.
    """

    def __init__(self, n: int):
        self.code = np.zeros(n, dtype=np.int32)
        self.reasons = [""]

    def mark(self, sel, reason: str) -> int:
        """Record ``reason`` for the samples ``sel`` (index array, slice or mask) not marked yet.

        Parameters
        ----------
        sel : slice, int array or bool array
            Samples of the file.
        reason : str
            Why they are left out.

        Returns
        -------
        int
            How many samples got this reason.
        """
        idx = np.arange(self.code.size)[sel]
        idx = idx[self.code[idx] == 0]
        if idx.size:
            if reason not in self.reasons:
                self.reasons.append(reason)
            self.code[idx] = self.reasons.index(reason)
        return int(idx.size)

    def dropped(self, t: np.ndarray, kept: np.ndarray) -> list[DroppedSegment]:
        """Runs of left-out samples with one reason each.

        Parameters
        ----------
        t : ndarray
            Time of every sample of the file [s].
        kept : bool ndarray
            Samples in a kept segment.

        Returns
        -------
        list of DroppedSegment
        """
        code = np.where(kept, 0, np.maximum(self.code, 1))
        if len(self.reasons) == 1:
            self.reasons.append("left out")
        edges = np.flatnonzero(np.diff(code) != 0) + 1
        bounds = np.concatenate([[0], edges, [code.size]])
        return [DroppedSegment(int(a), int(b), float(t[a]), float(t[b - 1]), self.reasons[code[a]])
                for a, b in zip(bounds[:-1], bounds[1:]) if code[a] != 0]


def time_pieces(t: np.ndarray, lo: int, hi: int, at: Callable[[int], str]) -> tuple[list, list, float]:
    """Split ``lo:hi`` where the time step is a gap (> GAP_FACTOR x median) or not positive.

    Parameters
    ----------
    t : ndarray
        Time of every sample of the file [s], finite.
    lo, hi : int
        The range to split (after ``start``/``end``).
    at : callable
        ``at(i) -> "t = 1.23 s (line 5)"`` for messages.

    Returns
    -------
    pieces : list of (int, int)
    findings : list of Finding
    median_dt : float
        Median of the positive time steps [s].
    """
    dt = np.diff(t[lo:hi])
    pos = dt[dt > 0]
    med = float(np.median(pos)) if pos.size else float("nan")
    brk = np.flatnonzero((dt > GAP_FACTOR * med) | (dt <= 0)) if pos.size else np.arange(dt.size)
    found = []
    for j in brk[:MAX_REPORTED]:
        i = lo + int(j) + 1
        if dt[j] > 0:
            found.append(Finding("gap", f"time: gap of {dt[j]:.4g} s (median step {med:.4g} s) before "
                                        f"{at(i)}: the log is split there"))
        else:
            found.append(Finding("gap", f"time: goes {'back' if dt[j] < 0 else 'nowhere'} by {-dt[j]:.4g} s "
                                        f"(from {t[i - 1]:.6g} s to {t[i]:.6g} s in the file) at {at(i)}: "
                                        "the log is split there"))
    if brk.size > MAX_REPORTED:
        found.append(Finding("gap", f"time: {brk.size - MAX_REPORTED} more breaks in the sampling "
                                    f"({brk.size} in all): the log is split at each"))
    bounds = np.concatenate([[lo], lo + brk + 1, [hi]])
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a], found, med


def split_pieces(pieces: list, cut: np.ndarray) -> list:
    """Remove the samples where ``cut`` is True, splitting the pieces there.

    Parameters
    ----------
    pieces : list of (int, int)
    cut : bool ndarray
        Over the whole file.

    Returns
    -------
    list of (int, int)
    """
    out = []
    for a, b in pieces:
        keep = np.concatenate([[False], ~cut[a:b], [False]]).astype(int)
        d = np.diff(keep)
        out += [(a + int(s), a + int(e)) for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]
    return out


def trim_pieces(pieces: list, bad: np.ndarray) -> list:
    """Shrink each piece until its first and last samples are not ``bad`` (nothing to bridge from).

    Parameters
    ----------
    pieces : list of (int, int)
    bad : bool ndarray
        Over the whole file: a sample invalid in at least one channel that needs bridging.

    Returns
    -------
    list of (int, int)
    """
    out = []
    for a, b in pieces:
        good = np.flatnonzero(~bad[a:b])
        if good.size:
            out.append((a + int(good[0]), a + int(good[-1]) + 1))
    return out


def keep_pieces(pieces: list, t: np.ndarray, min_segment: float, removal: Removal) -> list:
    """Keep pieces at least ``min_segment`` long; the samples of a piece whose time repeats time
    already kept (the time went back) are left out, the rest of the piece is judged on its own.

    Parameters
    ----------
    pieces : list of (int, int)
    t : ndarray
        Time of every sample of the file [s].
    min_segment : float
        Shortest piece kept [s].
    removal : Removal
        Receives the reason for every piece left out.

    Returns
    -------
    list of (int, int)
    """
    out = []
    for a, b in pieces:
        if out and t[a] <= t[out[-1][1] - 1]:  # the time went back: leave out only what repeats kept time
            last = float(t[out[-1][1] - 1])
            c = a + int(np.searchsorted(t[a:b], last, side="right"))
            removal.mark(slice(a, c), f"its time ({t[a]:.6g} to {t[c - 1]:.6g} s in the file) repeats time "
                                      f"already kept (up to {last:.6g} s): the time went back")
            a = c
            if a >= b:
                continue
        dur = float(t[b - 1] - t[a])
        if b - a < 2 or dur < min_segment:
            removal.mark(slice(a, b), f"a segment of {b - a} sample(s) ({dur:.3g} s), shorter than "
                                      f"min_segment = {min_segment:g} s")
        else:
            out.append((a, b))
    return out


def assemble(pieces: list, t: np.ndarray) -> tuple[np.ndarray, list]:
    """Index of the kept samples in the file and the segments on the kept arrays.

    Parameters
    ----------
    pieces : list of (int, int)
        Kept pieces, in file order.
    t : ndarray
        Time of every sample of the file [s].

    Returns
    -------
    index : int ndarray
        File index of each kept sample.
    segments : list of Segment
    """
    index = np.concatenate([np.arange(a, b) for a, b in pieces]) if pieces else np.zeros(0, dtype=int)
    segs, k = [], 0
    for a, b in pieces:
        segs.append(Segment(k, k + b - a, float(t[a]), float(t[b - 1])))
        k += b - a
    return index, segs
