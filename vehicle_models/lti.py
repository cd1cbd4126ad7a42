"""Linear time-invariant building blocks, each written once.

* :func:`discretise` — exact zero-order-hold discretisation,
  ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]`` (the observers, the
  linear model replayed on measurements);
* :class:`DeadTime` — a pure delay of a sampled signal, streamed sample by
  sample (plant loop, steering actuator) or applied to a whole series
  (:meth:`DeadTime.shift`, which also advances for a negative delay); both use
  linear interpolation between samples for a delay that is not a whole number
  of steps, and hold the first value until the delay has passed;
* :class:`FirstOrderLag` — ``tau y' = u - y`` with the input held over each
  step, ``y[k+1] = a y[k] + (1 - a) u[k]``, ``a = exp(-dt / tau)`` (exact, as in
  vehicle_dynamics_sim); streamed or on a whole series (:meth:`FirstOrderLag.series`);
* :func:`pade_filter` — the first-order Padé state of a dead time,
  ``exp(-s T) ~ (1 - s T/2) / (1 + s T/2)``, for linear observer models;
* :func:`append_input_filter` — a SISO filter ``(a, b, c, d)`` in series with the
  input of a state-space model (one more state).

All streamed blocks carry a leading batch axis ``(n,)``.

scipy is imported inside the functions that use it (:func:`discretise`,
:meth:`FirstOrderLag.series`): ``scipy.signal`` takes about 0.4 s to import (it
loads scipy.stats), and importing this module must stay cheap.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ConfigError
from vehicle_models.kernel.steer import delay_step

__all__ = ["discretise", "discretise_foh", "DeadTime", "FirstOrderLag", "pade_filter", "append_input_filter", "append_output_filter"]


def discretise(A, B, dt: float):
    """Exact zero-order-hold discretisation, batched over leading axes.

    Parameters
    ----------
    A : (..., n, n) array
        Continuous state matrix.
    B : (..., n, m) array
        Continuous input matrix.
    dt : float
        Sample time [s] (> 0).

    Returns
    -------
    Ad : (..., n, n) array
    Bd : (..., n, m) array

    Raises
    ------
    ConfigError
        If ``dt`` is not a positive finite number.
    """
    E, n, _ = _hold_exponential(A, B, dt, ramp=False)
    return E[..., :n, :n].copy(), E[..., :n, n:].copy()


def _hold_exponential(A, B, dt: float, ramp: bool):
    """``expm([[A, B(, 0)], [0, 0(, I/dt)], ...] dt)`` batched, with ``n`` and ``m``: the one exponential of both holds.

    ``ramp``: append the input's slope block (first-order hold).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"sample time dt must be > 0 s, got {dt!r}")
    import scipy.linalg  # here, not at import: see the module docstring

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = A.shape[-1], B.shape[-1]
    size = n + (2 * m if ramp else m)
    aug = np.zeros(np.broadcast_shapes(A.shape[:-2], B.shape[:-2]) + (size, size))
    aug[..., :n, :n] = A
    aug[..., :n, n:n + m] = B
    if ramp:
        aug[..., n:n + m, n + m:] = np.eye(m) / dt
    return scipy.linalg.expm(aug * dt), n, m


def discretise_foh(A, B, dt: float):
    """Exact first-order-hold (triangle-hold) discretisation, batched over leading axes.

    The input is taken as varying linearly between samples (what a sampled
    continuous signal such as a logged steering angle does), so::

        x[k+1] = Ad x[k] + B0 u[k] + B1 u[k+1]

    is exact for piecewise-linear ``u``.  With ``Gamma0 = int_0^dt e^{A s} ds B``
    and ``Gamma1 = (1/dt) int_0^dt e^{A s} (dt - s) ds B`` (one matrix
    exponential of ``[[A, B, 0], [0, 0, I/dt], [0, 0, 0]] dt``):
    ``B0 = Gamma0 - Gamma1``, ``B1 = Gamma1``.  ``B0 + B1`` is the zero-order-hold
    ``Bd`` of :func:`discretise`; scipy's ``cont2discrete(method="foh")`` and
    ``lsim`` (linear interpolation) give the same responses (tested).

    Parameters
    ----------
    A : (..., n, n) array
    B : (..., n, m) array
    dt : float
        Sample time [s] (> 0).

    Returns
    -------
    Ad : (..., n, n) array
    B0, B1 : (..., n, m) arrays
        Weights of the input at the start and at the end of each step.

    Raises
    ------
    ConfigError
        If ``dt`` is not a positive finite number.
    """
    E, n, m = _hold_exponential(A, B, dt, ramp=True)
    g0, g1 = E[..., :n, n:n + m], E[..., :n, n + m:]
    return E[..., :n, :n].copy(), g0 - g1, g1.copy()


class DeadTime:
    """Pure delay ``y(t) = u(t - delay)`` of a signal sampled every ``dt``.

    Parameters
    ----------
    delay : float
        Delay [s], >= 0 for streaming (a negative delay is acausal; use
        :meth:`shift` on a whole series).
    dt : float
        Sample step [s].
    n : int
        Batch size of the streamed signal.
    fill : float or None
        Value output before the delay has passed; ``None`` (default) holds the
        first input.

    Examples
    --------
    >>> d = DeadTime(0.02, 0.01)
    >>> [float(d.step(u)[0]) for u in (1.0, 2.0, 3.0, 4.0)]
    [1.0, 1.0, 1.0, 2.0]
    """

    def __init__(self, delay: float, dt: float, n: int = 1, fill=None):
        if not dt > 0:
            raise ConfigError(f"dead time: sample step dt must be > 0 s, got {dt!r}")
        if delay < 0:
            raise ConfigError(f"dead time: a negative delay ({delay:g} s) cannot be streamed (it would need "
                              "future samples)")
        steps = delay / dt
        self.whole = int(np.floor(steps + 1e-9))
        frac = steps - self.whole
        self.frac = 0.0 if frac < 1e-9 else float(frac)
        self.delay, self.dt, self.n = float(delay), float(dt), int(n)
        self.reset(fill)

    def reset(self, fill=None) -> None:
        """Forget the past; ``fill`` as in the constructor."""
        self._fill = fill
        #: the ring buffer (whole + 2, n) and the count of samples pushed (state of :func:`delay_step`)
        self.buf = np.zeros((self.whole + 2, self.n))
        if fill is not None:
            self.buf[:] = np.broadcast_to(np.asarray(fill, dtype=float), (self.n,))
        self.k = 0

    @property
    def hold_first(self) -> bool:
        """Whether the first sample is held until the delay has passed (no ``fill``)."""
        return self._fill is None

    def step(self, u) -> np.ndarray:
        """Push the sample ``u`` (n,) taken now and return the delayed sample (n,)."""
        u = np.broadcast_to(np.asarray(u, dtype=float), (self.n,))
        out = delay_step(self.buf, self.k, self.whole, self.frac, self.hold_first, u)
        self.k += 1
        return np.array(out)

    @staticmethod
    def shift(x, delay: float, dt: float) -> np.ndarray:
        """``x(t - delay)`` of a whole uniformly sampled series (ends held; negative delay advances).

        Parameters
        ----------
        x : (..., T) array
            The series, time on the last axis.
        delay : float
            Delay [s]; negative values shift the other way.
        dt : float
            Sample step [s].

        Returns
        -------
        (..., T) array
        """
        x = np.asarray(x, dtype=float)
        if abs(delay) < 1e-12:
            return x
        k = np.arange(x.shape[-1], dtype=float)
        if x.ndim == 1:
            return np.interp(k - delay / dt, k, x)
        flat = x.reshape(-1, x.shape[-1])
        return np.stack([np.interp(k - delay / dt, k, row) for row in flat]).reshape(x.shape)


class FirstOrderLag:
    """``tau y' = u - y`` discretised exactly for an input held over each step.

    ``y[k+1] = a y[k] + (1 - a) u[k]`` with ``a = exp(-dt / tau)``; ``tau = 0``
    is a pass-through (``a = 0``).

    Parameters
    ----------
    tau : float
        Time constant [s], >= 0.
    dt : float
        Step [s], > 0.
    n : int
        Batch size.

    Examples
    --------
    >>> lag = FirstOrderLag(0.1, 0.1)
    >>> lag.reset(0.0)
    >>> round(float(lag.step(1.0)[0]), 6)  # 1 - exp(-1)
    0.632121
    """

    def __init__(self, tau: float, dt: float, n: int = 1):
        if not dt > 0:
            raise ConfigError(f"first-order lag: step dt must be > 0 s, got {dt!r}")
        if tau < 0:
            raise ConfigError(f"first-order lag: time constant must be >= 0 s, got {tau!r}")
        self.tau, self.dt, self.n = float(tau), float(dt), int(n)
        self.alpha = self.coefficient(tau, dt)
        self.reset(0.0)

    @staticmethod
    def coefficient(tau: float, dt: float) -> float:
        """``a = exp(-dt / tau)`` (0 for ``tau = 0``).

        Parameters
        ----------
        tau : float
            Time constant [s].
        dt : float
            Step [s].

        Returns
        -------
        float
        """
        return float(np.exp(-dt / tau)) if tau > 0.0 else 0.0

    def reset(self, value=0.0) -> None:
        """Set the output to ``value`` (scalar or (n,))."""
        self.y = np.array(np.broadcast_to(np.asarray(value, dtype=float), (self.n,)))

    @property
    def value(self) -> np.ndarray:
        """The current output (n,)."""
        return self.y

    def step(self, u) -> np.ndarray:
        """Advance one step with ``u`` (n,) held; return the output at the end of the step."""
        self.y = self.alpha * self.y + (1.0 - self.alpha) * np.asarray(u, dtype=float)
        return self.y

    @classmethod
    def series(cls, x, tau: float, dt: float) -> np.ndarray:
        """The lag applied to a whole series held between samples, starting at rest on ``x[0]``.

        ``y[0] = x[0]``, ``y[k] = a y[k-1] + (1 - a) x[k-1]`` (what :meth:`step`
        gives, read before each step).

        Parameters
        ----------
        x : (..., T) array
            Input series, time on the last axis.
        tau : float
            Time constant [s].
        dt : float
            Sample step [s].

        Returns
        -------
        (..., T) array
        """
        x = np.asarray(x, dtype=float)
        a = cls.coefficient(tau, dt)
        if a == 0.0:
            out = np.empty_like(x)
            out[..., 0] = x[..., 0]
            out[..., 1:] = x[..., :-1]
            return out
        from scipy.signal import lfilter  # here, not at import: see the module docstring

        y, _ = lfilter([0.0, 1.0 - a], [1.0, -a], x, axis=-1, zi=x[..., :1])
        return y


def pade_filter(delay: float):
    """First-order Padé approximation of a dead time as a SISO filter ``(a, b, c, d)``.

    ``x' = a x + b u``, ``y = c x + d u`` with ``a = -2/T``, ``b = 2/T``, ``c = 2``,
    ``d = -1``: transfer function ``(2/T - s) / (2/T + s)``.

    Parameters
    ----------
    delay : float
        Dead time ``T`` [s], > 0.

    Returns
    -------
    tuple of float
    """
    if not delay > 0:
        raise ConfigError(f"Padé dead time: expected a positive delay, got {delay!r}")
    return (-2.0 / delay, 2.0 / delay, 2.0, -1.0)


def append_input_filter(A, B, C, D, flt):
    """Put the SISO filter ``flt = (a, b, c, d)`` in series with the (single) input of ``(A, B, C, D)``.

    The filter state is appended last: ``x2 = [x, z]``, ``z' = a z + b u``, and
    the model sees ``c z + d u`` instead of ``u``.  Batched over leading axes.

    Parameters
    ----------
    A, B, C, D : arrays (..., n, n), (..., n, 1), (..., p, n), (..., p, 1)
        The model.
    flt : tuple of 4 floats or arrays broadcasting to the batch shape
        The filter.

    Returns
    -------
    A2, B2, C2, D2 : arrays with one more state
    """
    a, b, c, d = flt
    batch = A.shape[:-2]
    k = A.shape[-1]
    A2 = np.zeros(batch + (k + 1, k + 1))
    A2[..., :k, :k] = A
    A2[..., :k, k] = B[..., :, 0] * np.asarray(c)[..., None]
    A2[..., k, k] = a
    B2 = np.concatenate([B * np.asarray(d)[..., None, None], np.broadcast_to(np.asarray(b, float)[..., None, None],
                                                                           batch + (1, 1))], axis=-2)
    C2 = np.concatenate([C, D * np.asarray(c)[..., None, None]], axis=-1)
    return A2, B2, C2, D * np.asarray(d)[..., None, None]


def append_output_filter(A, B, C, D, row: int, flt):
    """Put the SISO filter ``flt = (a, b, c, d)`` in series with output ``row`` of ``(A, B, C, D)``.

    The filter state ``z`` is appended last: ``z' = a z + b y_row``, and the
    output becomes ``c z + d y_row`` (e.g. a Padé delay of one sensor).
    Batched over leading axes.

    Parameters
    ----------
    A, B, C, D : arrays (..., n, n), (..., n, 1), (..., p, n), (..., p, 1)
        The model.
    row : int
        The output to filter.
    flt : tuple of 4 floats
        The filter.

    Returns
    -------
    A2, B2, C2, D2 : arrays with one more state
    """
    a, b, c, d = (float(v) for v in flt)
    batch = A.shape[:-2]
    k = A.shape[-1]
    A2 = np.zeros(batch + (k + 1, k + 1))
    A2[..., :k, :k] = A
    A2[..., k, :k] = b * C[..., row, :]
    A2[..., k, k] = a
    B2 = np.concatenate([B, b * D[..., row:row + 1, :]], axis=-2)
    C2 = np.concatenate([C, np.zeros(batch + (C.shape[-2], 1))], axis=-1)
    C2[..., row, :k] = d * C[..., row, :]
    C2[..., row, k] = c
    D2 = D.copy()
    D2[..., row, :] = d * D[..., row, :]
    return A2, B2, C2, D2
