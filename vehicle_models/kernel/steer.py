"""The steer between a command and the tyres as pure state updates: one source for numpy and the kernel.

:class:`~vehicle_models.lti.DeadTime`, :class:`~vehicle_models.actuators.SteeringActuator`
and :class:`~vehicle_models.effects.chain.SteerPath` step their state with these
functions on batches (arrays with the batch on the last axis); the compiled
loop of :mod:`vehicle_models.kernel.compiled` compiles the very same functions for
one run's scalars (``run=i``: the run's column of each state array, indexed in
place, no views), so that a closed-loop run needs Python only when the driver
updates its command.  The arithmetic is
the same, in the same order, on both paths: the numbers agree bit for bit.

State, per block (``n`` runs; numpy: the arrays below, the kernel: column ``i``):

* dead time: a ring buffer ``buf`` of shape ``(whole + 2, n)`` and the count ``k``
  of samples pushed so far (shared by the runs);
* actuator: a dead time, and the road-wheel ``angle`` (n,);
* steer path: a dead time and ``z`` of shape ``(L + 1, n)``: ``z[0]`` the dead
  time's output at the previous step, ``z[1:]`` the ``L`` lags' outputs.

The functions write the ring buffer (and ``z``) in place and return the
output; the caller increments ``k`` (and stores the actuator's new angle).
On numpy the output may be a view of the state: copy it before the next step.
"""
from __future__ import annotations

import numpy as np

__all__ = ["delay_step", "actuator_step", "steer_path_step", "make_steer_steps"]


def delay_step(buf, k, whole, frac, hold_first, u, run=Ellipsis):
    """Push sample ``k`` of a dead time and return the delayed sample.

    ``y_k = (1 - frac) u_{k - whole} + frac u_{k - whole - 1}``, samples before
    the first one being the buffer's fill (``hold_first``: the first sample).

    Parameters
    ----------
    buf : ndarray (whole + 2, ...)
        Ring buffer (written in place).
    k : int
        Number of samples pushed before this one.
    whole : int
        Whole steps of the delay.
    frac : float
        Fraction of a step (0 for a whole number of steps).
    hold_first : bool
        Fill the buffer with the first sample (at ``k == 0``).
    u : float or ndarray
        The sample (the buffer's trailing shape; a float with ``run``).
    run : int, optional
        Step only this run: column ``run`` of a ``(whole + 2, n)`` buffer, ``u``
        a float (the compiled loop); default ``...``: all of them.

    Returns
    -------
    float or ndarray
        The delayed sample (numpy: possibly a view of ``buf``).
    """
    size = buf.shape[0]
    if hold_first and k == 0:
        buf[:, run] = u
    buf[k % size, run] = u
    out = buf[(k - whole) % size, run]
    if frac != 0.0:
        out = (1.0 - frac) * out + frac * buf[(k - whole - 1) % size, run]
    return out


def make_steer_steps(delay):
    """The actuator and steer-path steps around a dead-time step (numpy's or its compiled twin).

    Parameters
    ----------
    delay : callable
        :func:`delay_step`, or the same function compiled (numba calls only compiled functions).

    Returns
    -------
    actuator_step, steer_path_step : callable
        See :func:`actuator_step` and :func:`steer_path_step`.
    """

    def actuator_step(buf, angle, k, whole, frac, max_angle, alpha, max_step, cmd, run=Ellipsis):
        """One step of the steering actuator: dead time -> angle limit -> low pass -> rate limit.

        Parameters
        ----------
        buf : ndarray (whole + 2, ...)
            The dead time's ring buffer (written in place).
        angle : float or ndarray
            Road-wheel angle at the start of the step [rad] (not written).
        k : int
            Steps taken so far (the dead time's count).
        whole, frac : int, float
            The dead time in steps (see :func:`delay_step`).
        max_angle : float
            Angle limit [rad].
        alpha : float
            Low-pass coefficient ``exp(-dt / tau)`` (0: pass-through).
        max_step : float
            Rate limit times the step [rad].
        cmd : float or ndarray
            The command of this step [rad].
        run : int, optional
            Step only this run (``angle``, ``cmd``: its floats); default ``...``: all (see :func:`delay_step`).

        Returns
        -------
        float or ndarray
            The road-wheel angle at the end of the step (the new state).
        """
        delayed = delay(buf, k, whole, frac, False, cmd, run)
        filtered = alpha * angle + (1.0 - alpha) * np.minimum(np.maximum(delayed, -max_angle), max_angle)
        return angle + np.minimum(np.maximum(filtered - angle, -max_step), max_step)

    def steer_path_step(buf, z, k, whole, frac, alpha, steer, run=Ellipsis):
        """One step of the steer path: dead time, then first-order lags, each fed by its upstream's last value.

        Parameters
        ----------
        buf : ndarray (whole + 2, ...)
            The dead time's ring buffer (written in place).
        z : ndarray (L + 1, ...)
            ``z[0]``: the dead time's previous output, ``z[1:]``: the lags' outputs
            (written in place; at ``k == 0`` all set to the first delayed value).
        k : int
            Steps taken so far.
        whole, frac : int, float
            The dead time in steps (see :func:`delay_step`).
        alpha : ndarray (L,)
            The lags' coefficients ``exp(-dt / tau)``, from the actuator to the tyres.
        steer : float or ndarray
            The actuator's angle of this step [rad].
        run : int, optional
            Step only this run (column ``run`` of ``buf`` and ``z``); default ``...``: all (see :func:`delay_step`).

        Returns
        -------
        float or ndarray
            The angle at the tyres (numpy: a view of ``z``).
        """
        d = delay(buf, k, whole, frac, True, steer, run)
        if k == 0:
            z[:, run] = d
        for j in range(alpha.shape[0], 0, -1):  # from the tyres up: z[j - 1] is still last step's value
            a = alpha[j - 1]
            z[j, run] = a * z[j, run] + (1.0 - a) * z[j - 1, run]
        z[0, run] = d
        return z[alpha.shape[0], run]

    return actuator_step, steer_path_step


#: the steps on numpy arrays (what the classes call); :mod:`vehicle_models.kernel.compiled` compiles its own
actuator_step, steer_path_step = make_steer_steps(delay_step)
