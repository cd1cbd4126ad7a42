"""The model's inputs taken from measurements: :class:`ModelInputs` and :func:`model_inputs`.

A log drives the model only where its speed is high enough and its steer and
speed are complete; :func:`model_inputs` cuts each loader segment there, puts
the pieces on a uniform grid and says what it did (:attr:`ModelInputs.findings`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from diagbench.core.errors import DataError
from diagbench.core.signals import SENSORS

__all__ = ["MIN_MODEL_SPEED", "MIN_PIECE", "RESAMPLE_TOL", "ModelInputs", "model_inputs"]

#: below this speed [m/s] a log is not used (the 3-DOF model divides by v_x; a car braking to a stop)
MIN_MODEL_SPEED = 2.0
#: shortest piece of a log [s] worth simulating (shorter pieces are dropped, and said so)
MIN_PIECE = 1.0
#: relative jitter of the time steps above which a segment is resampled onto a uniform grid
RESAMPLE_TOL = 0.01


@dataclass(frozen=True)
class ModelInputs:
    """What the model needs from one or several measurements, checked and cut into usable pieces.

    The pieces of every log are concatenated; each is simulated on its own from
    its own initial state (``segments``).

    Parameters
    ----------
    t : (T,) array
        Model time [s]: uniform with step ``dt`` over the concatenated pieces.
    steer : (T,) array
        Road-wheel angle [rad].
    speed : (T,) array
        Forward speed [m/s], >= :data:`MIN_MODEL_SPEED`.
    y : (T, 3) array
        Measured ``ay, yaw_rate, roll_rate`` (SI, NaN where missing).
    source : str
        The measurement file(s), for messages.
    log_time : (T,) array, optional
        Seconds of log time (since each file's first sample) of every sample; default ``t``.
    segments : tuple of (int, int), optional
        Index ranges of the pieces (half-open); default one piece.
    log_index : (T,) int array, optional
        Which log (index into ``logs``) each sample comes from; default all 0.
    logs : tuple of str, optional
        The files, in order.
    findings : tuple of str
        What was done to make the data usable (resampled, cut below a speed, pieces dropped).
    dt : float
        Sample step [s].
    initial : {"estimate", "steady", "zero"}
        How each piece's initial state is chosen
        (:func:`vehicle_models.response.simulate_models`).
    intersample : {"foh", "zoh"}
        How the logged inputs vary between samples: linearly (default) or held
        (:func:`vehicle_models.response.simulate_models`).
    """

    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    y: np.ndarray
    source: str = ""
    log_time: np.ndarray | None = None
    segments: tuple = ()
    log_index: np.ndarray | None = None
    logs: tuple = ()
    findings: tuple = ()
    dt: float = 0.0
    initial: str = "estimate"
    intersample: str = "foh"

    def __post_init__(self):
        T = self.t.size
        if self.log_time is None:
            object.__setattr__(self, "log_time", self.t)
        if not self.segments:
            object.__setattr__(self, "segments", ((0, T),))
        if self.log_index is None:
            object.__setattr__(self, "log_index", np.zeros(T, int))
        if not self.logs:
            object.__setattr__(self, "logs", (self.source,))
        if not self.dt:
            object.__setattr__(self, "dt", float(np.median(np.diff(self.t))) if T > 1 else 0.01)

    @property
    def measured(self) -> dict:
        """``ay, yaw_rate, roll_rate`` -> (T,) arrays."""
        return {k: self.y[:, i] for i, k in enumerate(SENSORS)}

    def simulate(self, variants) -> np.ndarray:
        """Outputs (n, T, 3) of model variants on these inputs, piece by piece from matched initial states.

        Parameters
        ----------
        variants : list of (VehicleParams, sequence of Effect)

        Returns
        -------
        (n, T, 3) array
        """
        from vehicle_models.response import simulate_models

        return simulate_models(variants, self.t, self.steer, self.speed, segments=self.segments, y=self.y,
                               initial=self.initial, intersample=self.intersample)

    def startup_mask(self, seconds: float | None = None) -> np.ndarray:
        """True on the first ``seconds`` (default the initial-state window) of every piece.

        Parameters
        ----------
        seconds : float, optional
            Default :data:`vehicle_models.initial_estimate.INITIAL_WINDOW`.

        Returns
        -------
        (T,) bool array
        """
        from vehicle_models.initial_estimate import INITIAL_WINDOW

        n = int(round((INITIAL_WINDOW if seconds is None else seconds) / self.dt))
        m = np.zeros(self.t.size, bool)
        for a, b in self.segments:
            m[a:min(b, a + n)] = True
        return m

    def to_log_time(self, t_model):
        """Model time(s) -> log time(s) (for reports: where in the file).

        Parameters
        ----------
        t_model : float or array
            Seconds on :attr:`t`.

        Returns
        -------
        float or array
        """
        idx = np.clip(np.rint(np.asarray(t_model, float) / self.dt).astype(int), 0, self.t.size - 1)
        return self.log_time[idx] if np.ndim(idx) else float(self.log_time[idx])

    @classmethod
    def concat(cls, parts) -> "ModelInputs":
        """Several logs as one set of inputs (their pieces side by side).

        Parameters
        ----------
        parts : sequence of ModelInputs
            With the same sample step (within 1 %).

        Returns
        -------
        ModelInputs

        Raises
        ------
        DataError
            If the logs have different sample steps.
        """
        parts = list(parts)
        if len(parts) == 1:
            return parts[0]
        dt = parts[0].dt
        for p in parts[1:]:
            if abs(p.dt - dt) > RESAMPLE_TOL * dt:
                raise DataError(f"{p.source}: sample step {p.dt:g} s differs from {parts[0].source}'s {dt:g} s; "
                                "give logs of one rate")
        segs, off, logs, idx, finds = [], 0, [], [], []
        for i, p in enumerate(parts):
            segs += [(a + off, b + off) for a, b in p.segments]
            idx.append(np.full(p.t.size, i))
            logs.append(p.source)
            finds += [f"{Path(p.source).name}: {f}" for f in p.findings]
            off += p.t.size
        T = off
        return cls(np.arange(T) * dt, np.concatenate([p.steer for p in parts]),
                   np.concatenate([p.speed for p in parts]), np.concatenate([p.y for p in parts]),
                   source=", ".join(logs), log_time=np.concatenate([p.log_time for p in parts]),
                   segments=tuple(segs), log_index=np.concatenate(idx), logs=tuple(logs), findings=tuple(finds),
                   dt=dt)


def _pieces(m, seg, min_speed: float, min_piece: float, findings: list):
    """Index ranges of one loader segment that the model can use (speed high enough, inputs finite)."""
    a, b = seg
    speed = np.asarray(m.signals["speed"][a:b], float)
    steer = np.asarray(m.signals["steer"][a:b], float)
    ok = np.isfinite(speed) & np.isfinite(steer) & (speed >= min_speed)
    lt = np.asarray(m.log_time)
    if not ok.all():
        slow = np.isfinite(speed) & (speed < min_speed)
        if slow.any():
            i = int(np.flatnonzero(slow)[0])
            findings.append(f"speed below {min_speed:g} m/s ({int(slow.sum())} samples from t = {lt[a + i]:.2f} s): "
                            "not used (the model is not defined near standstill)")
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    out = []
    for s0, s1 in zip(edges[::2], edges[1::2]):
        dur = (s1 - s0) * (np.median(np.diff(lt[a:b])) if b - a > 1 else 0.0)
        if dur < min_piece:
            findings.append(f"piece {lt[a + s0]:.2f}-{lt[a + s1 - 1]:.2f} s ({dur:.2f} s) dropped: shorter than "
                            f"{min_piece:g} s")
            continue
        out.append((a + s0, a + s1))
    return out


def _uniform(t, cols: dict, src: str, findings: list):
    """Resample columns onto a uniform grid if the time steps jitter (a logger's clock)."""
    dt = np.diff(t)
    med = float(np.median(dt))
    if np.all(np.abs(dt - med) <= RESAMPLE_TOL * med):
        return t, cols, med
    tu = t[0] + med * np.arange(int(np.floor((t[-1] - t[0]) / med + 1e-9)) + 1)
    findings.append(f"time steps jitter up to {np.max(np.abs(dt - med)) / med:.0%} of {med:g} s from "
                    f"t = {t[0]:.2f} s: resampled onto a uniform {med:g} s grid (linear interpolation)")
    return tu, {k: np.interp(tu, t, v) for k, v in cols.items()}, med


def model_inputs(m, min_speed: float = MIN_MODEL_SPEED, min_piece: float = MIN_PIECE) -> ModelInputs:
    """The pieces of a measurement the model can be driven by, on a uniform grid.

    Each segment of the loader (:attr:`Measurement.segments`) is cut where the
    speed falls below ``min_speed`` (a car braking out of a manoeuvre),
    resampled if its time steps jitter, and dropped if shorter than
    ``min_piece``; all of it is said in :attr:`ModelInputs.findings`.

    Parameters
    ----------
    m : Measurement
    min_speed : float
        Lowest usable speed [m/s].
    min_piece : float
        Shortest usable piece [s].

    Returns
    -------
    ModelInputs

    Raises
    ------
    DataError
        If no piece is left, naming the file and why.
    """
    src = str(getattr(m, "source", "") or "measurement")
    segs = [(s.start, s.stop) for s in getattr(m, "segments", [])] or [(0, len(m.time))]
    lt = np.asarray(getattr(m, "log_time", np.asarray(m.time) - m.time[0]), float)
    findings: list = []
    parts = []
    for seg in segs:
        for a, b in _pieces(m, seg, min_speed, min_piece, findings):
            cols = {k: np.asarray(m.signals[k][a:b], float) for k in ("steer", "speed") + SENSORS}
            tl, cols, step = _uniform(lt[a:b], cols, src, findings)
            parts.append((tl, cols, step))
    if not parts:
        speed = np.asarray(m.signals["speed"], float)
        raise DataError(f"{src}: no usable piece: the model needs at least {min_piece:g} s of driving above "
                        f"{min_speed:g} m/s with a complete steer and speed (speed {np.nanmin(speed):.2f} to "
                        f"{np.nanmax(speed):.2f} m/s){'; ' + findings[-1] if findings else ''}")
    dt = float(np.median([p[2] for p in parts]))
    segments, off = [], 0
    for tl, cols, _ in parts:
        segments.append((off, off + tl.size))
        off += tl.size
    cat = {k: np.concatenate([p[1][k] for p in parts]) for k in parts[0][1]}
    return ModelInputs(np.arange(off) * dt, cat["steer"], cat["speed"], np.stack([cat[k] for k in SENSORS], -1),
                       source=src, log_time=np.concatenate([p[0] for p in parts]), segments=tuple(segments),
                       findings=tuple(findings), dt=dt)
