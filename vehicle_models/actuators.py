"""Steering actuator from measurable parameters (road-wheel angle).

Pipeline, as in vehicle_dynamics_sim::

    command -> dead time -> angle limit -> first-order low pass -> rate limit -> angle

* dead time: a ring buffer of ``round(dead_time / dt)`` samples; the command
  given at call ``k`` reaches the limiter at call ``k + N``;
* angle limit: ``+-max_angle``;
* low pass: exact discretisation of ``tau y' = u - y`` with the input held over
  the step, ``y_k = alpha y_{k-1} + (1 - alpha) u_k``, ``alpha = exp(-dt/tau)``
  (``tau = 0`` is a pass-through);
* rate limit: the angle moves at most ``max_rate * dt`` per step.

The low pass and the rate limit share one state, the actual road-wheel angle.
Each :meth:`SteeringActuator.step` advances the actuator by ``dt`` and returns
the angle at the end of that step: after ``k`` calls with a unit step command
(no dead time, no active limits) the angle is exactly ``1 - exp(-k dt / tau)``.
"""
from __future__ import annotations

import numpy as np

from diagbench.core.errors import ConfigError
from vehicle_models.kernel.steer import actuator_step
from vehicle_models.lti import DeadTime, FirstOrderLag
from vehicle_models.component_params import SteeringParams

__all__ = ["SteeringActuator"]


class SteeringActuator:
    """Batched steering actuator: ``n_batch`` independent actuators stepped together.

    The dead time is :class:`~vehicle_models.lti.DeadTime` rounded to whole
    steps (the command of call ``k`` reaches the limiter at call ``k + N``); the
    low pass is :class:`~vehicle_models.lti.FirstOrderLag`, whose state the rate
    limit then moves.

    Parameters
    ----------
    params : SteeringParams
        Dead time, time constant, angle and rate limits (road wheel, SI).
    dt : float
        Step [s].
    n_batch : int
        Number of runs.

    Raises
    ------
    ConfigError
        If ``dt`` is not positive.
    """

    def __init__(self, params: SteeringParams, dt: float, n_batch: int = 1):
        if not dt > 0.0:
            raise ConfigError(f"steering actuator: dt must be positive, got {dt!r}")
        self.params = params
        self.dt = float(dt)
        self.n_batch = int(n_batch)
        self.delay_samples = int(round(params.dead_time / self.dt))
        self._lag = FirstOrderLag(params.time_constant, self.dt, self.n_batch)
        self.alpha = self._lag.alpha
        self.max_step = params.max_rate * self.dt
        self.reset()

    def reset(self, value=0.0) -> None:
        """Set the buffer and the angle to ``value`` (scalar or shape ``(n_batch,)``)."""
        value = np.broadcast_to(np.asarray(value, dtype=float), (self.n_batch,))
        self._delay = DeadTime(self.delay_samples * self.dt, self.dt, self.n_batch, fill=np.array(value))
        self._lag.reset(value)

    @property
    def angle(self) -> np.ndarray:
        """Current road-wheel angle, shape ``(n_batch,)``."""
        return self._lag.value.copy()

    def step(self, cmd) -> np.ndarray:
        """Advance by ``dt`` with command ``cmd`` (shape ``(n_batch,)``) held; return the angle.

        The update is :func:`~vehicle_models.kernel.steer.actuator_step`, the
        function the compiled loop of :mod:`vehicle_models.kernel` runs.
        """
        cmd = np.broadcast_to(np.asarray(cmd, dtype=float), (self.n_batch,))
        d = self._delay
        angle = actuator_step(d.buf, self._lag.value, d.k, d.whole, d.frac, float(self.params.max_angle),
                              self.alpha, self.max_step, cmd)
        d.k += 1
        self._lag.reset(angle)
        return self._lag.value.copy()

    def kernel_state(self):
        """The state and parameters the compiled loop steps (arrays shared with this actuator, not copies).

        Returns
        -------
        delay : DeadTime
            The dead time (its ``buf`` is written and its ``k`` must be advanced by the caller).
        angle : ndarray (n_batch,)
            The road-wheel angle (written in place).
        params : tuple
            ``(whole, frac, max_angle, alpha, max_step)`` of
            :func:`~vehicle_models.kernel.steer.actuator_step`.
        """
        d = self._delay
        return d, self._lag.value, (d.whole, d.frac, float(self.params.max_angle), float(self.alpha),
                                    float(self.max_step))
