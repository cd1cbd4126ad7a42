"""Quality report of SI signals: sampling jitter, irregular intervals, gaps, NaN and spikes."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from diagbench.measurements.rolling import rolling_base_mad

__all__ = ["SPIKE_K", "SPIKE_WINDOW", "GAP_FACTOR", "IRREGULAR_TOL", "MAX_LISTED", "QualityReport",
           "find_spikes", "quality_report"]

SPIKE_K = 6.0          #: spike if |x - rolling median| > SPIKE_K * 1.4826 * MAD
SPIKE_WINDOW = 11      #: rolling-median window [samples]
GAP_FACTOR = 1.5       #: gap if dt > GAP_FACTOR * median dt
IRREGULAR_TOL = 0.1    #: irregular if |dt - median| > IRREGULAR_TOL * median (and not a gap)
MAX_LISTED = 200       #: longest list of times kept per quality item (counts stay exact)


@dataclass
class QualityReport:
    """Sampling and signal-quality findings of the data as read (after ``start``/``end``).

    The report describes the file; what the loader removed, bridged or rebuilt is in
    ``Measurement.findings``.

    Lists hold at most :data:`MAX_LISTED` entries; counts are exact.

    Attributes
    ----------
    n_samples : int
    median_dt : float
        Median time step [s].
    jitter : dict
        ``std``, ``max_abs`` and ``rel_std`` of the time steps that are not gaps.
    irregular : list
        ``(t, dt)`` of steps off the median by more than :data:`IRREGULAR_TOL`.
    n_irregular : int
    gaps : list
        ``(t_start, duration)`` of steps longer than :data:`GAP_FACTOR` x median.
    nans : dict
        Signal -> ``{"count", "spans": [(t0, t1, n)]}``.
    spikes : dict
        Signal -> ``{"count", "times"}``.
    repeated : dict
        Rows dropped before anything else: ``duplicate_rows`` (exact copies of the row before)
        and ``repeated_times`` (the time stamp of the row before, other values).
    consistency : dict
        Kinematic checks (``ay_over_speed_yaw_rate``, ``samples``, ``steer_over_curvature`` [m],
        ``steer_samples``).
    warnings : list
        Worth a look.
    notes : list
        How the data were read.
    """

    n_samples: int
    median_dt: float
    jitter: dict
    irregular: list
    n_irregular: int
    gaps: list
    nans: dict
    spikes: dict
    consistency: dict = field(default_factory=dict)
    repeated: dict = field(default_factory=lambda: {"duplicate_rows": 0, "repeated_times": 0})
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def rate_hz(self) -> float:
        """``1 / median_dt`` [Hz]."""
        return 1.0 / self.median_dt if self.median_dt > 0 else float("nan")

    @property
    def ok(self) -> bool:
        """No irregular interval, gap, NaN, spike or warning."""
        return not (self.n_irregular or self.gaps or self.nans or self.spikes or self.warnings)

    def to_dict(self) -> dict:
        """Plain JSON-ready data.

        Returns
        -------
        dict
        """
        return {k: getattr(self, k) for k in ("n_samples", "median_dt", "jitter", "irregular", "n_irregular",
                                               "gaps", "nans", "spikes", "consistency", "repeated", "warnings",
                                               "notes")}

    def summary(self) -> str:
        """A few human-readable lines.

        Returns
        -------
        str
        """
        out = [f"{self.n_samples} samples at {self.rate_hz:.4g} Hz (median dt {self.median_dt:.4g} s, "
               f"jitter std {self.jitter['std']:.2g} s); {self.n_irregular} irregular intervals; {len(self.gaps)} gaps"]
        out += [f"  gap at t={t:.6g} s lasting {d:.4g} s" for t, d in self.gaps[:10]]
        out += [f"  NaN in {k}: {v['count']} samples" for k, v in self.nans.items()]
        out += [f"  spikes in {k}: {v['count']} at t={', '.join(f'{t:.6g}' for t in v['times'][:5])} s"
                for k, v in self.spikes.items()]
        return "\n".join(out + [f"  warning: {w}" for w in self.warnings] + [f"  note: {n}" for n in self.notes])


def _local_step(x: np.ndarray, half: int) -> np.ndarray:
    """Smallest non-zero step between neighbours within +-half samples (0 where there is none)."""
    d = np.diff(x)
    np.abs(d, out=d)
    d[~(np.isfinite(d) & (d > 0))] = np.inf
    lo = np.full(x.size + 2 * half, np.inf)  # the steps touching each sample, padded with half inf each side
    inner = lo[half:half + x.size]
    inner[1:] = d
    np.minimum(inner[:-1], d, out=inner[:-1])
    del d
    m = lo[:x.size].copy()
    for j in range(1, 2 * half + 1):  # the minimum over the window, one shift at a time
        np.minimum(m, lo[j:j + x.size], out=m)
    m[~np.isfinite(m)] = 0.0
    return m


def find_spikes(x, k: float = SPIKE_K, window: int = SPIKE_WINDOW) -> np.ndarray:
    """Indices where ``|x - rolling median| > k * 1.4826 * MAD`` (a Hampel test).

    Each window is first detrended by a robust slope (difference of the medians of its
    two halves), so that steep slopes neither bias the median nor inflate the MAD; the
    MAD is the larger of the window's and the global one of the residual.  The
    threshold is at least three quantization steps (smallest non-zero step of ``x``, over
    the whole signal and within the window), so quantized, noise-free signals (a ramp
    logged with a fixed number of digits) raise no spikes.  NaNs are ignored.

    Parameters
    ----------
    x : array_like (T,)
    k : float
        Threshold in robust standard deviations.
    window : int
        Rolling-median window [samples].

    Returns
    -------
    int ndarray
        Indices of the spikes.
    """
    x = np.asarray(x, dtype=float)
    fin = np.isfinite(x)
    if fin.sum() < window:
        return np.zeros(0, dtype=int)
    half = window // 2
    res, thr = rolling_base_mad(x if fin.all() else np.where(fin, x, np.nan), half)  # (base, mad) for now
    np.subtract(x, res, out=res)  # the arrays of one signal are reused in place: a long log's memory
    res[~fin] = np.nan
    finite = np.isfinite(res)
    r = res[finite]
    if r.size:
        np.subtract(r, np.median(r, overwrite_input=True), out=r)
        glob = float(np.median(np.abs(r, out=r), overwrite_input=True))
    else:
        glob = 0.0
    del r
    steps = np.diff(x[fin])
    smallest = float(np.min(np.abs(steps, out=steps), where=steps > 0, initial=np.inf))
    del steps
    big = max(float(np.nanmax(x)), -float(np.nanmin(x)))  # the largest |x|
    floor = max(3.0 * (smallest if smallest < np.inf else 0.0), 1e-12 * (1.0 + big))
    np.nan_to_num(thr, copy=False)
    np.maximum(thr, glob, out=thr)
    np.multiply(thr, k * 1.4826, out=thr)
    local = _local_step(x, half)
    np.multiply(local, 3.0, out=local)
    np.maximum(local, floor, out=local)
    np.maximum(thr, local, out=thr)
    del local
    return np.flatnonzero(finite & (np.abs(res, out=res) > thr))


def _spans(mask: np.ndarray, t: np.ndarray) -> list:
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b]), int(b - a + 1)) for a, b in zip(starts[:MAX_LISTED], ends[:MAX_LISTED])]


def quality_report(time, signals: dict, spike_k: float = SPIKE_K, spike_window: int = SPIKE_WINDOW,
                   spikes_found: dict | None = None) -> QualityReport:
    """Sampling (jitter, irregular intervals, gaps), NaN and spike report of SI signals.

    Parameters
    ----------
    time : array_like (T,)
        [s].
    signals : dict
        Name -> array (T,).
    spike_k, spike_window : float, int
        Passed to :func:`find_spikes`.
    spikes_found : dict, optional
        Name -> the indices :func:`find_spikes` (with ``spike_k``, ``spike_window``) already gave for these very
        values: not searched again (a long log's channels cost a second each).

    Returns
    -------
    QualityReport
    """
    t = np.asarray(time, dtype=float)
    dt = np.diff(t)
    med = float(np.median(dt)) if dt.size else float("nan")
    gap = dt > GAP_FACTOR * med
    irr = (np.abs(dt - med) > IRREGULAR_TOL * med) & ~gap
    reg = dt[~gap]
    jitter = {"std": float(np.std(reg)) if reg.size else 0.0,
              "max_abs": float(np.max(np.abs(reg - med))) if reg.size else 0.0}
    jitter["rel_std"] = jitter["std"] / med if med > 0 else float("nan")
    nans, spikes = {}, {}
    for name, x in signals.items():
        bad = ~np.isfinite(x)
        if bad.any():
            nans[name] = {"count": int(bad.sum()), "spans": _spans(bad, t)}
        idx = (spikes_found or {}).get(name)
        idx = find_spikes(x, spike_k, spike_window) if idx is None else idx
        if idx.size:
            spikes[name] = {"count": int(idx.size), "times": [float(v) for v in t[idx[:MAX_LISTED]]]}
    ii, gi = np.flatnonzero(irr), np.flatnonzero(gap)
    return QualityReport(
        n_samples=int(t.size), median_dt=med, jitter=jitter,
        irregular=[(float(t[i]), float(dt[i])) for i in ii[:MAX_LISTED]], n_irregular=int(ii.size),
        gaps=[(float(t[i]), float(dt[i])) for i in gi[:MAX_LISTED]], nans=nans, spikes=spikes)
