"""The effect chain: what a vehicle's effects do at each stage of the pipeline.

:class:`EffectChain` answers for the steer path (:class:`SteerPath`), the
plant, the sensors and the observer model (:class:`AugmentedModel`,
:func:`augmented_matrices`).  Importing this module registers the whole
catalogue (:mod:`vehicle_models.effects.catalogue`), so that
:meth:`EffectChain.of` and :func:`effects_of` know every effect.
"""
from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS
from vehicle_models.effects import catalogue  # noqa: F401 - registers the catalogue in EFFECTS
from vehicle_models.effects.registry import Effect, effects_of  # noqa: F401 - Effect: for the docs
from vehicle_models.kernel.steer import steer_path_step
from vehicle_models.linear import body_matrices, output_rows
from vehicle_models.lti import DeadTime, FirstOrderLag, append_input_filter, append_output_filter, pade_filter
from vehicle_models.statespace import AugmentedModel

__all__ = ["SteerPath", "EffectChain", "augmented_matrices", "longitudinal_acceleration", "input_signals"]


class SteerPath:
    """The steer between the actuator and the tyres, streamed per plant step: offset, dead time, then lags.

    The actuator's angle is what the steer sensor reads; a known sensor zero
    error ``offset`` (``steer_offset``) is subtracted first, so the tyres see
    ``angle - offset`` (the driver of a closed-loop run steers it away).

    Before the dead time has passed the first value is held (no invented
    step).  Each lag is a :class:`~vehicle_models.lti.FirstOrderLag` driven by
    the value upstream of it at the previous step, so that the stream equals
    :meth:`EffectChain.steer_series` sample for sample; the state (``z``: the
    dead time's last output, then the lags') is stepped by
    :func:`~vehicle_models.kernel.steer.steer_path_step`, also in the compiled loop.

    Parameters
    ----------
    delay : float
        Dead time [s] (>= 0).
    lags : sequence of float
        Time constants [s], in order from the actuator to the tyres.
    dt : float
        Plant step [s].
    n : int
        Batch size.
    offset : float
        Steer-sensor zero error [rad], subtracted from the actuator's angle.
    """

    def __init__(self, delay: float, lags, dt: float, n: int, offset: float = 0.0):
        self.offset = float(offset)
        self.dead_time = DeadTime(delay, dt, n)
        self.lags = [FirstOrderLag(tau, dt, n) for tau in lags]  # the lags' parameters; their state is ``z``
        # the lags' coefficients (L,) and the state (L + 1, n) of kernel.steer.steer_path_step
        self.alpha = np.array([lag.alpha for lag in self.lags], dtype=float)
        self.z = np.zeros((len(self.lags) + 1, int(n)))

    @classmethod
    def pass_through(cls, n: int) -> "SteerPath":
        """A steer path without offset, dead time or lags (the tyres see the actuator's angle).

        Parameters
        ----------
        n : int
            Batch size.

        Returns
        -------
        SteerPath
        """
        return cls(0.0, (), 1.0, n)

    def step(self, steer) -> np.ndarray:
        """Push the actuator's steer (n,) of this step; return the steer at the tyres (n,).

        The update is :func:`~vehicle_models.kernel.steer.steer_path_step`, the
        function the compiled loop of :mod:`vehicle_models.kernel` runs.

        Parameters
        ----------
        steer : (n,) array
            Road-wheel angle commanded at this step [rad].

        Returns
        -------
        (n,) array
            Road-wheel angle at the tyres [rad].
        """
        d = self.dead_time
        u = np.broadcast_to(np.asarray(steer, dtype=float) - self.offset, (d.n,))
        out = steer_path_step(d.buf, self.z, d.k, d.whole, d.frac, self.alpha, u)
        d.k += 1
        return np.array(out)


class EffectChain:
    """A vehicle's effects and what they do to each stage of the pipeline.

    Parameters
    ----------
    effects : sequence of Effect
        In catalogue order (as :func:`effects_of` returns them).

    Examples
    --------
    >>> chain = EffectChain(effects_of({"steering_dead_time": {"dead_time": 0.05}}))
    >>> chain.steer_delay, chain.nonlinear
    (0.05, False)
    """

    def __init__(self, effects=()):
        self.effects = list(effects)

    @classmethod
    def of(cls, vehicle) -> "EffectChain":
        """The chain of a vehicle's own ``effects:`` (a VehicleParams or a validated mapping).

        Parameters
        ----------
        vehicle : VehicleParams or mapping name -> params

        Returns
        -------
        EffectChain
        """
        mapping = vehicle if isinstance(vehicle, Mapping) else vehicle.effects
        return cls(effects_of(mapping))

    def __iter__(self):
        return iter(self.effects)

    def __len__(self) -> int:
        return len(self.effects)

    def __repr__(self) -> str:
        return f"EffectChain([{', '.join(map(repr, self.effects))}])"

    # -- selections
    def vehicle_part(self) -> "EffectChain":
        """The effects of the vehicle itself and of its input (without the output measurement chain).

        A sensor effect on the *input* (``steer_offset``: it overrides
        :meth:`Effect.input_offset`) changes what the vehicle is driven with,
        so it belongs to this part.
        """
        return EffectChain([e for e in self.effects if e.category != "sensor" or _acts_on_input(e)])

    def linear_part(self) -> "EffectChain":
        """The effects the linear observer model can express (without ``tire_saturation``)."""
        return EffectChain([e for e in self.effects if not e.nonlinear])

    # -- the vehicle and the plant
    def vehicle(self, v):
        """The vehicle parameters with the parameter-changing effects applied.

        Parameters
        ----------
        v : VehicleParams

        Returns
        -------
        VehicleParams
        """
        for e in self.effects:
            v = e.vehicle(v)
        return v

    def model_vehicle(self, v):
        """The vehicle of the validation model's nonlinear plant: :meth:`vehicle`, with linear tyres unless an
        effect saturates them (``tire_saturation``).

        A chain that needs the plant for another reason (``roll_bump_stop``,
        ``longitudinal_load_transfer``) keeps the linear model's tyres, so such a
        candidate does not get the tyres' saturation for free.  (A scenario's
        plant, :meth:`vehicle`, always has the Magic Formula tyres: the true car.)

        Parameters
        ----------
        v : VehicleParams

        Returns
        -------
        VehicleParams
        """
        v = self.vehicle(v)
        if any(e.saturates_tyres for e in self.effects):
            return v
        return dataclasses.replace(v, linear_tyres=True)

    @property
    def ax_scheduled(self) -> bool:
        """True if an effect changes the linear model with the longitudinal acceleration (:meth:`Effect.vehicle_at`)."""
        return any(type(e).vehicle_at is not Effect.vehicle_at for e in self.effects)

    @property
    def nonlinear(self) -> bool:
        """True if an effect needs the nonlinear plant."""
        return any(e.nonlinear for e in self.effects)

    @property
    def relaxation_length(self) -> float:
        """Tyre relaxation length [m] (0: none)."""
        return float(sum(e.relaxation_length() for e in self.effects))

    # -- the steer path
    @property
    def steer_delay(self) -> float:
        """Dead time of the steer input [s] (negative: the logged steer lags the vehicle)."""
        return float(sum(e.input_delay() for e in self.effects))

    @property
    def steer_offset(self) -> float:
        """Zero error of the steer sensor [rad]: the tyres see ``steer_meas - steer_offset``."""
        return float(sum(e.input_offset() for e in self.effects))

    @property
    def steer_lags(self) -> tuple:
        """Time constants [s] of the first-order lags in the steer path (those > 1 us)."""
        return tuple(e.input_lag() for e in self.effects if e.input_lag() > 1e-6)

    def steer_stream(self, dt: float, n: int) -> SteerPath:
        """A streamed steer path for a plant loop.

        Parameters
        ----------
        dt : float
            Plant step [s].
        n : int
            Batch size.

        Returns
        -------
        SteerPath

        Raises
        ------
        ConfigError
            For a negative dead time (a logging latency of a measurement, not the vehicle).
        """
        if self.steer_delay < 0:
            raise ConfigError("effects.steering_dead_time: a negative dead time describes logging latency of a "
                              "measurement, not the vehicle; it cannot be simulated in a scenario")
        return SteerPath(self.steer_delay, self.steer_lags, dt, n, self.steer_offset)

    def steer_series(self, steer, dt: float) -> np.ndarray:
        """The steer at the tyres for a whole uniformly sampled steer series (negative dead time allowed).

        The measured series less the steer sensor's offset, then the dead time
        and the lags (sample for sample what :class:`SteerPath` streams).

        Parameters
        ----------
        steer : (T,) array
            Measured road-wheel angle [rad].
        dt : float
            Sample step [s].

        Returns
        -------
        (T,) array
        """
        off = self.steer_offset
        s = DeadTime.shift(np.asarray(steer, dtype=float) - off if off else steer, self.steer_delay, dt)
        for tau in self.steer_lags:
            s = FirstOrderLag.series(s, tau, dt)
        return s

    # -- the sensors
    @property
    def sensor_delays(self) -> dict:
        """Sensor -> latency [s] of the measurement chain (only sensors with one)."""
        out: dict = {}
        for e in self.effects:
            for k, v in e.output_delays().items():
                out[k] = out.get(k, 0.0) + float(v)
        return {k: v for k, v in out.items() if abs(v) > 1e-9}

    def sensor_signals(self, sig: Mapping, dt: float | None = None, causal: bool = False) -> dict:
        """What the sensors see: the CG signals changed by the measurement-chain effects.

        Parameters
        ----------
        sig : mapping
            ``ay, yaw_rate, roll_rate, roll, yaw_acc, roll_acc`` arrays (SI), time
            on the last axis, and where the caller has them the inputs ``speed``
            [m/s], ``ax`` [m/s^2] and ``steer`` [rad]; not modified.  Without
            ``ax``, it is the time derivative of ``speed`` (with ``dt``).
        dt : float, optional
            Sample step [s]; needed when a sensor has a latency.
        causal : bool
            Refuse negative latencies (a scenario run cannot report before the event).

        Returns
        -------
        dict
            A new mapping with the same keys.

        Raises
        ------
        ConfigError
            For a latency without ``dt``, or a negative one when ``causal``.
        """
        out = dict(sig)
        if "ax" not in out and "speed" in out and dt:
            out["ax"] = longitudinal_acceleration(out["speed"], dt)
        for e in self.effects:
            e.nonlinear_output(out)
        for k, delay in self.sensor_delays.items():
            if dt is None:
                raise ConfigError("effects.sensor_delay: the sample step is needed to delay a sensor")
            if causal and delay < 0:
                raise ConfigError(f"effects.sensor_delay.{k}: a negative latency ({delay:g} s) describes a logging "
                                  "artefact of a measurement; it cannot be simulated in a scenario")
            out[k] = DeadTime.shift(out[k], delay, dt)
        return out

    # -- the observer model
    def observer_model(self, v, vx, pade: bool = True, ax: float | None = None) -> AugmentedModel:
        """The linear model with the linear effects, batched over speed(s) ``vx``.

        Parameters
        ----------
        v : VehicleParams
            The vehicle (the chain's parameter effects are applied here).
        vx : float or array
            Speed(s) [m/s].
        pade : bool
            Represent a positive steering dead time by a first-order Padé state
            (observers; a negative one, a logging artefact, is dropped);
            otherwise the delay is returned in ``.delay`` for an exact shift.
        ax : float, optional
            Longitudinal acceleration [m/s^2] for the effects scheduled on it
            (:meth:`Effect.vehicle_at`, ``longitudinal_load_transfer``); default
            none (the model at constant speed, as the observers use it).

        Returns
        -------
        AugmentedModel
        """
        v = self.vehicle(v)
        if ax is not None:
            for e in self.effects:
                v = e.vehicle_at(v, float(ax))
        vx = np.asarray(vx, float)
        A, B, states = body_matrices(v, vx, self.relaxation_length)
        C, D = output_rows(A, B, vx)
        # input dynamics, closest to the body first: lag, then dead time (actuator order: dead time -> lag)
        filters = [(f"{e.name}_state", (-1.0 / e.input_lag(), 1.0 / e.input_lag(), 1.0, 0.0))
                   for e in self.effects if e.input_lag() > 1e-6]
        delay = self.steer_delay
        if pade:
            if delay > 1e-6:
                filters.append(("steer_pade_state", pade_filter(delay)))
            delay = 0.0
        for name, flt in filters:
            A, B, C, D = append_input_filter(A, B, C, D, flt)
            states = states + (name,)
        m = AugmentedModel(A=A, B=B, C=C, D=D, offset=np.zeros(3), states=states, delay=float(delay),
                           input_offset=self.steer_offset)
        for e in self.effects:
            e.output_terms(m)
        lat = self.sensor_delays
        if not pade:
            m.output_delay = np.array([lat.get(s, 0.0) for s in SENSORS])
            return m
        for s in SENSORS:
            if lat.get(s, 0.0) > 1e-6:  # a negative latency (a logging artefact) is not passed on
                m.A, m.B, m.C, m.D = append_output_filter(m.A, m.B, m.C, m.D, SENSORS.index(s),
                                                          pade_filter(lat[s]))
                m.output_states[s] = m.A.shape[-1] - 1
                m.states = m.states + (f"{s}_delay_pade_state",)
        return m


def _acts_on_input(e) -> bool:
    """The effect overrides :meth:`Effect.input_offset` (it changes the vehicle's input)."""
    return type(e).input_offset is not Effect.input_offset


#: a_x is the slope of the speed fitted over this window [s] (a logged speed is noisy and quantised)
AX_WINDOW = 0.5


def longitudinal_acceleration(speed, dt: float, window: float = AX_WINDOW) -> np.ndarray:
    """``a_x = d v_x / dt`` of a uniformly sampled speed series, smoothed over :data:`AX_WINDOW`.

    The slope of a least-squares line (equivalently a quadratic: Savitzky-Golay,
    first derivative) over ``2m + 1`` samples around each one, ``m`` from
    :data:`AX_WINDOW`; the ends are extended by point reflection (which keeps
    the slope).  A raw central difference of a logged speed at 100 Hz (0.02
    m/s noise, 0.01 m/s steps) would give about 1.5 m/s^2 of noise.

    Parameters
    ----------
    speed : (..., T) array
        Forward speed [m/s], time on the last axis.
    dt : float
        Sample step [s].
    window : float
        Length of the fitted line [s] (any series: 0.1 s gives a quantised steer's rate).

    Returns
    -------
    (..., T) array
        [m/s^2]; zeros for fewer than two samples, central differences for fewer than a window.
    """
    v = np.asarray(speed, dtype=float)
    T = v.shape[-1]
    if T < 2:
        return np.zeros_like(v)
    m = int(round(float(window) / (2.0 * float(dt))))
    if m < 1 or T < 2 * m + 1:
        return np.gradient(v, float(dt), axis=-1)
    k = np.arange(-m, m + 1, dtype=float)
    w = k / (float(dt) * float(k @ k))  # slope of the least-squares line over the window
    head = 2.0 * v[..., :1] - v[..., 1:m + 1][..., ::-1]
    tail = 2.0 * v[..., -1:] - v[..., -m - 1:-1][..., ::-1]
    ext = np.concatenate([head, v, tail], axis=-1)
    flat = ext.reshape(-1, ext.shape[-1])
    out = np.stack([np.convolve(row, w[::-1], mode="valid") for row in flat])
    return out.reshape(v.shape)


def input_signals(steer, speed, dt: float | None) -> dict:
    """The inputs :meth:`EffectChain.sensor_signals` passes on to the effects: ``steer``, ``speed``, ``ax``.

    Parameters
    ----------
    steer, speed : (..., T) arrays or None
        Measured road-wheel angle [rad] and forward speed [m/s] (None: left out).
    dt : float or None
        Sample step [s] (``ax`` needs it; without it ``ax`` is left out).

    Returns
    -------
    dict
    """
    out = {}
    if steer is not None:
        out["steer"] = np.asarray(steer, dtype=float)
    if speed is not None:
        out["speed"] = np.asarray(speed, dtype=float)
        if dt:
            out["ax"] = longitudinal_acceleration(out["speed"], dt)
    return out


def augmented_matrices(v, vx, effects=(), pade: bool = False) -> AugmentedModel:
    """``EffectChain(effects).observer_model(v, vx, pade)`` (non-linear effects are skipped).

    Parameters
    ----------
    v : VehicleParams
    vx : float or array
        Speed(s) [m/s].
    effects : sequence of Effect
    pade : bool
        See :meth:`EffectChain.observer_model`.

    Returns
    -------
    AugmentedModel
    """
    return EffectChain(effects).observer_model(v, vx, pade)
