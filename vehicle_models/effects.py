"""The catalogue of model effects: named, parameterised extensions of the 3-DOF model.

A vehicle file lists its effects in an ``effects:`` mapping, e.g.
``effects: {steering_dead_time: {dead_time: 0.08}, roll_gravity: {}}``.
Each effect is one class registered by name in :data:`EFFECTS` with a
parameter schema (:class:`ParamSpec`, also the search box for ``explain``) and
up to four hooks, all optional:

``vehicle(v)``
    change vehicle parameters (``cornering_stiffness_scale``, ``tire_saturation``).
``input_delay()``
    a pure delay of the steer input [s] (exact shift in simulations; Padé
    state in the observers).
``input_lag()``
    the time constant [s] of a first-order lag in series with the steer input
    (exact discretisation in simulations; one filter state in the observers).
``relaxation_length()``
    a tyre relaxation length [m] (two lagged-slip states in the plant and the
    observers).
``output_terms(model)``
    add to the output rows ``C``, ``D`` or the constant output offset (linear form).
``nonlinear_output(sig)``
    the same measurement-chain change on simulated signals.
``output_delays()``
    per-sensor latency [s] of the measurement chain (exact shift in
    simulations; a Padé state on that sensor's output row in the observers,
    which the other observers leave unobserved at its own fast pole).

:class:`EffectChain` collects a vehicle's effects and answers, for each stage
of the pipeline, what they do there (the steer path, the plant, the sensors,
the observer model), so that the simulation and the validation model ask the
chain instead of testing effect types.  The dynamic blocks themselves (dead
time, lag, Padé, ZOH) are those of :mod:`vehicle_models.lti`.

``tire_relaxation`` changes the body model itself (two lagged slip states)
and ``tire_saturation`` switches to the nonlinear plant (flagged
``nonlinear`` on its class).  See :func:`augmented_matrices` for how the linear ones reach
the observers.  Writing a new effect: subclass :class:`Effect`, set ``name``,
``params`` and ``doc``, implement the hooks you need, decorate with
:func:`register`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar, Mapping

import numpy as np

from diagbench.errors import ConfigError, closest
from diagbench.units import parse_quantity
from diagbench.signals import G
from .linear import body_matrices, output_rows
from diagbench.signals import SENSORS
from .lti import DeadTime, FirstOrderLag, append_input_filter, append_output_filter, pade_filter

__all__ = [
    "ParamSpec", "Effect", "EFFECTS", "register", "make_effect", "validate_effects", "effects_of",
    "augmented_matrices", "AugmentedModel", "EffectChain", "SteerPath",
]


@dataclass(frozen=True)
class ParamSpec:
    """One effect parameter: dimension, default, search bounds and start value (SI).

    Parameters
    ----------
    dimension : str
        Unit dimension of the value, a key of :data:`diagbench.units.DIMENSIONS`
        (a vehicle file may give the value with any unit of this dimension).
    default : float
        Value when the vehicle file does not give one [SI].
    lower, upper : float
        Search bounds of ``fit`` and ``explain`` [SI] (not checked when the
        value is read from a vehicle file).
    initial : float
        Start value of the search in ``explain`` [SI].
    doc : str
        One line with the meaning and the SI unit (README table).
    """

    dimension: str
    default: float
    lower: float
    upper: float
    initial: float
    doc: str = ""


class Effect:
    """Base class of all effects (no-op hooks).

    A subclass sets the class attributes below, overrides the hooks it needs
    and is decorated with :func:`register`.  The hooks are called by
    :class:`EffectChain`; the defaults do nothing.

    Parameters
    ----------
    **values : float
        Parameter name -> value in SI; a parameter not given takes its
        :attr:`ParamSpec.default`, a name not in :attr:`params` is ignored
        (:func:`make_effect` checks names and parses units).

    Attributes
    ----------
    name : str
        Registry key, as written in a vehicle file's ``effects:`` (class attribute).
    params : dict of str to ParamSpec
        The parameter schema (class attribute).
    doc : str
        What the effect models, in one or two sentences (class attribute).
    category : str
        ``physics`` (missing dynamics), ``sensor`` (measurement chain) or
        ``parameter`` (a wrong value, not physics).
    observers : str
        How the effect reaches the observers (README table).
    linear : bool
        The effect can be expressed in the observers' linear state space.
    nonlinear : bool
        The effect needs the nonlinear plant.
    refit_params : tuple of str
        For a ``parameter`` effect: the vehicle parameters to fit instead.
    explain_fixed : dict of str to float
        Parameters ``explain`` holds at these values (what a log cannot tell
        apart from another effect).
    values : dict of str to float
        This instance's parameter values [SI], one per key of :attr:`params`.
    """

    name: ClassVar[str] = ""
    params: ClassVar[dict[str, ParamSpec]] = {}
    doc: ClassVar[str] = ""
    #: 'physics' (missing dynamics), 'sensor' (measurement chain) or 'parameter' (a wrong value, not physics)
    category: ClassVar[str] = "physics"
    #: how the effect reaches the observers (README table)
    observers: ClassVar[str] = ""
    #: can be expressed in the linear state space of the observers
    linear: ClassVar[bool] = True
    #: needs the nonlinear plant
    nonlinear: ClassVar[bool] = False
    #: for a 'parameter' effect: the vehicle parameters to fit instead of adding the effect
    refit_params: ClassVar[tuple] = ()
    #: parameters ``explain`` holds at these values (what a log cannot tell apart from another effect)
    explain_fixed: ClassVar[dict] = {}

    def __init__(self, **values):
        self.values = {k: float(values.get(k, spec.default)) for k, spec in self.params.items()}

    def to_dict(self) -> dict:
        """The parameter values as a new ``{param: SI value}`` dict.

        Returns
        -------
        dict of str to float
        """
        return dict(self.values)

    def __repr__(self) -> str:
        return f"{self.name}({', '.join(f'{k}={v:g}' for k, v in self.values.items())})"

    # hooks -----------------------------------------------------------------
    def vehicle(self, v):
        """The vehicle parameters with this effect's parameter changes applied.

        Used by the plant and the observer model alike.

        Parameters
        ----------
        v : VehicleParams
            The vehicle (not modified).

        Returns
        -------
        VehicleParams
            ``v`` itself (default) or a changed copy (``dataclasses.replace``).
        """
        return v

    def input_delay(self) -> float:
        """Pure dead time of the steer input [s].

        Effects' delays add up.  Positive: the tyres see the steer late
        (an exact shift in simulations, a first-order Padé state in the
        observers); negative: the logged steer lags the vehicle (a logging
        artefact: simulated by a shift on logs only, dropped by the observers).

        Returns
        -------
        float
            Dead time [s]; 0 (default) for none.
        """
        return 0.0

    def input_lag(self) -> float:
        """Time constant of a first-order lag in series with the steer input [s].

        Returns
        -------
        float
            Time constant [s]; 0 (default) or <= 1e-6 s for none.
        """
        return 0.0

    def relaxation_length(self) -> float:
        """Tyre relaxation length ``sigma`` [m] (slip lag time constant ``sigma / v_x``).

        Effects' lengths add up.

        Returns
        -------
        float
            Relaxation length [m]; 0 (default) for none.
        """
        return 0.0

    def output_terms(self, model: "AugmentedModel") -> None:
        """Linear form of the measurement-chain change: edit the output rows in place.

        Called after the body and the steer-input states are built, before
        the sensor-latency Padé states are appended.

        Parameters
        ----------
        model : AugmentedModel
            Change ``model.C``, ``model.D`` (output rows ``ay, yaw_rate,
            roll_rate``, batched over speed) or ``model.offset`` [SI] in place.
        """
        return None

    def nonlinear_output(self, sig: dict) -> None:
        """Measurement-chain part of the effect on simulated signals.

        ``sig`` holds ``ay, yaw_rate, roll_rate, roll, yaw_acc, roll_acc`` arrays
        (SI, CG signals); modify the dict in place.

        Parameters
        ----------
        sig : dict of str to ndarray
            Signals [m/s^2, rad/s, rad, rad/s^2], time on the last axis.
            Replace entries of the dict (``sig["ay"] = sig["ay"] + ...``); do not
            change the arrays in place, which may be the caller's.
        """
        return None

    def output_delays(self) -> dict:
        """Sensor -> latency [s] (positive: the sensor reports late).

        Returns
        -------
        dict of str to float
            Latency [s] per sensor name of :data:`~diagbench.signals.SENSORS`
            (only sensors with one; default empty).  Effects' latencies add up.
        """
        return {}


EFFECTS: dict[str, type[Effect]] = {}


def register(cls: type[Effect]) -> type[Effect]:
    """Class decorator: add an effect to the registry under ``cls.name``.

    Parameters
    ----------
    cls : type of Effect
        The effect class; its ``name`` must be non-empty and not registered yet.

    Returns
    -------
    type of Effect
        ``cls`` itself.  The order of registration is the catalogue order.

    Raises
    ------
    ValueError
        For an empty or already registered name.
    """
    if not cls.name or cls.name in EFFECTS:
        raise ValueError(f"effect name {cls.name!r} empty or already registered")
    EFFECTS[cls.name] = cls
    return cls


def make_effect(name: str, values: Mapping | None = None, where: str = "effects") -> Effect:
    """Build an effect from its name and a mapping of (possibly unit-carrying) values.

    Parameters
    ----------
    name : str
        Registered effect name (a key of :data:`EFFECTS`).
    values : mapping, optional
        Parameter -> value: a number in SI or a string with a unit of the
        parameter's dimension (``"80 ms"``); missing parameters take their
        defaults.  None: all defaults.
    where : str
        Location for error messages.

    Returns
    -------
    Effect
        Values in SI.

    Raises
    ------
    ConfigError
        For an unknown effect or parameter, a non-mapping ``values`` or a bad
        unit.
    """
    if name not in EFFECTS:
        raise ConfigError(f"{where}: unknown effect '{name}'{closest(name, EFFECTS)}; known: {sorted(EFFECTS)}")
    cls = EFFECTS[name]
    values = {} if values is None else values
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where}.{name}: expected a mapping of parameters {sorted(cls.params)} (or {{}})")
    out = {}
    for key, raw in values.items():
        if key not in cls.params:
            raise ConfigError(f"{where}.{name}: unknown parameter '{key}'{closest(key, cls.params)}; "
                              f"expected {sorted(cls.params) or 'none'}")
        out[key] = parse_quantity(raw, cls.params[key].dimension, f"{where}.{name}.{key}")
    eff = cls(**out)
    eff.check(where) if hasattr(eff, "check") else None
    return eff


def validate_effects(data: Mapping, where: str = "effects") -> dict:
    """Validate a vehicle file's ``effects:`` mapping; return ``name -> {param: SI value}``.

    Parameters
    ----------
    data : mapping
        Effect name -> mapping of its parameters (or None / ``{}`` for the defaults).
    where : str
        Location for error messages.

    Returns
    -------
    dict of str to dict of str to float
        Effect name -> every parameter's SI value (defaults filled in).

    Raises
    ------
    ConfigError
        See :func:`make_effect`.
    """
    return {name: make_effect(name, vals, where).to_dict() for name, vals in data.items()}


def effects_of(mapping: Mapping) -> list[Effect]:
    """Effect objects from a validated ``name -> params`` mapping, in catalogue order.

    Parameters
    ----------
    mapping : mapping
        Effect name -> ``{param: value}`` (as :func:`validate_effects` returns).

    Returns
    -------
    list of Effect
        Ordered as :data:`EFFECTS`, whatever the order of ``mapping``.
    """
    order = list(EFFECTS)
    return [make_effect(n, mapping[n]) for n in sorted(mapping, key=order.index)]


# --------------------------------------------------------------------------- catalogue
@register
class SteeringDeadTime(Effect):
    """Pure delay between the measured steer and the tyres: ``delta_tyre(t) = delta(t - dead_time)``.

    Actuator, compliance or logger/bus latency.  A negative value means the
    logged steer lags the vehicle (the logger's latency, not physics).

    Parameters
    ----------
    dead_time : float
        Delay of the steer input [s], in [-0.3, 0.3] for the search.
    """

    name = "steering_dead_time"
    params = {"dead_time": ParamSpec("time", 0.05, -0.3, 0.3, 0.02, "pure delay of the steer input [s]")}
    doc = ("A pure delay between the measured steer and the tyres (actuator, compliance, or logger/bus latency). "
           "A negative value means the logged steer lags the vehicle (the logger's latency, not physics).")
    observers = ("first-order Padé state in series with the steer input (a negative value, a logging artefact, "
                 "is not passed to the observers)")

    def input_delay(self) -> float:
        return self.values["dead_time"]


@register
class SteeringLag(Effect):
    """First-order lag between steer and road-wheel angle: ``tau delta_tyre' = delta - delta_tyre``.

    Steering compliance or actuator bandwidth.

    Parameters
    ----------
    time_constant : float
        Lag time constant ``tau`` [s].
    """

    name = "steering_lag"
    params = {"time_constant": ParamSpec("time", 0.05, 0.001, 0.5, 0.03, "first-order lag of the steer input [s]")}
    doc = "First-order lag between steer and road-wheel angle (steering compliance, actuator bandwidth)."
    observers = "one filter state in series with the steer input"

    def input_lag(self) -> float:
        return self.values["time_constant"]


@register
class TireSaturation(Effect):
    """Nonlinear, load-sensitive Magic Formula tyres limited by friction.

    Replaces the linear cornering stiffness in the plant (nonlinear plant,
    :class:`~vehicle_models.params.TyreParams`); the observers keep the linear
    tyres.

    Parameters
    ----------
    friction : float
        Tyre-road friction coefficient ``mu`` [-]; replaces the vehicle's
        ``friction``.
    """

    name = "tire_saturation"
    params = {"friction": ParamSpec("dimensionless", 1.0, 0.2, 1.5, 0.9, "tyre-road friction coefficient")}
    doc = "Nonlinear, load-sensitive Magic Formula tyres limited by friction, instead of linear cornering stiffness."
    observers = "not linear: the observers keep the linear tyres (their linearisation at straight running)"
    linear = False
    nonlinear = True

    def vehicle(self, v):
        return dataclasses.replace(v, friction=self.values["friction"])


@register
class TireRelaxation(Effect):
    """Tyre lateral force builds up over a rolling distance.

    The slip angles lag: ``(sigma / v_x) a' = alpha - a`` per axle, with time
    constant ``sigma / v_x``.

    Parameters
    ----------
    relaxation_length : float
        Relaxation length ``sigma`` [m].
    """

    name = "tire_relaxation"
    params = {"relaxation_length": ParamSpec("length", 0.5, 0.01, 3.0, 0.3, "tyre relaxation length [m]")}
    doc = "Tyre lateral force builds up over a rolling distance: slip angles lag with time constant sigma / v_x."
    observers = "two lagged-slip states (front, rear) in the body model, scheduled with speed"

    def relaxation_length(self) -> float:
        return self.values["relaxation_length"]


@register
class AccelLeverArm(Effect):
    """The accelerometer sits ``x`` ahead of the CG: ``a_y,meas = a_y + x r'``.

    ``r'`` is the yaw acceleration [rad/s^2].

    Parameters
    ----------
    x : float
        Accelerometer position ahead of the CG (ISO x, forward) [m].
    """

    name = "accel_lever_arm"
    params = {"x": ParamSpec("length", 0.0, -3.0, 3.0, 0.1, "accelerometer position ahead of the CG [m]")}
    doc = "The accelerometer sits x metres ahead of the CG: a_y,meas = a_y + x * yaw acceleration."
    category = "sensor"
    observers = "output row of a_y: C_ay += x * A[yaw_rate], D_ay += x * B[yaw_rate]"

    def output_terms(self, m):
        x = self.values["x"]
        m.C[..., 0, :] += x * m.A[..., 1, :]
        m.D[..., 0, :] += x * m.B[..., 1, :]

    def nonlinear_output(self, sig):
        sig["ay"] = sig["ay"] + self.values["x"] * sig["yaw_acc"]


@register
class RollGravity(Effect):
    """The accelerometer rolls with the body and also reads gravity: ``a_y,meas = a_y + g sin(phi)``.

    ``phi`` is the body roll angle [rad] (ISO, right side down positive).
    The observers use the small-angle form ``g phi``.  The effect has no
    parameters.
    """

    name = "roll_gravity"
    params = {}
    doc = "The accelerometer rolls with the body and also reads g sin(roll)."
    category = "sensor"
    observers = "output row of a_y: C_ay[roll] += g (small-angle form of g sin(roll))"

    def output_terms(self, m):
        m.C[..., 0, 3] += G

    def nonlinear_output(self, sig):
        sig["ay"] = sig["ay"] + G * np.sin(sig["roll"])


@register
class AccelHeight(Effect):
    """The accelerometer sits ``z`` above the roll axis: ``a_y,meas = a_y - z phi''``.

    ``phi''`` is the roll acceleration [rad/s^2]; a point above the axis moves
    right (-y) when the body rolls right side down.

    Parameters
    ----------
    z : float
        Accelerometer height above the roll axis (ISO z, up) [m].
    """

    name = "accel_height"
    params = {"z": ParamSpec("length", 0.0, -1.0, 1.5, 0.3, "accelerometer height above the roll axis [m]")}
    doc = ("The accelerometer sits z metres above the roll axis: a_y,meas = a_y - z * roll acceleration "
           "(a point above the axis moves right when the body rolls right side down).")
    category = "sensor"
    observers = "output row of a_y: C_ay -= z * A[roll_rate], D_ay -= z * B[roll_rate]"

    def output_terms(self, m):
        z = self.values["z"]
        m.C[..., 0, :] -= z * m.A[..., 2, :]
        m.D[..., 0, :] -= z * m.B[..., 2, :]

    def nonlinear_output(self, sig):
        sig["ay"] = sig["ay"] - self.values["z"] * sig["roll_acc"]


@register
class SensorBias(Effect):
    """Constant offsets of the three sensors: measured = true + bias.

    Parameters
    ----------
    ay : float
        Lateral accelerometer offset [m/s^2].
    yaw_rate, roll_rate : float
        Yaw-rate and roll-rate gyro offsets [rad/s].
    """

    name = "sensor_bias"
    params = {
        "ay": ParamSpec("acceleration", 0.0, -2.0, 2.0, 0.0, "a_y sensor offset [m/s^2]"),
        "yaw_rate": ParamSpec("angular_rate", 0.0, -0.2, 0.2, 0.0, "yaw-rate sensor offset [rad/s]"),
        "roll_rate": ParamSpec("angular_rate", 0.0, -0.2, 0.2, 0.0, "roll-rate sensor offset [rad/s]"),
    }
    doc = "Constant offsets of the three sensors (measured = true + bias)."
    category = "sensor"
    observers = "known offsets, subtracted from the measurements before the observers use them"

    def output_terms(self, m):
        m.offset = m.offset + np.array([self.values["ay"], self.values["yaw_rate"], self.values["roll_rate"]])

    def nonlinear_output(self, sig):
        for k in ("ay", "yaw_rate", "roll_rate"):
            sig[k] = sig[k] + self.values[k]


@register
class SensorDelay(Effect):
    """Per-sensor latency: ``y_meas(t) = y(t - latency)``.

    A positive value means the sensor reports late (bus, filtering, logger);
    only differences between the channels and the steer are visible in a log,
    so ``explain`` holds ``yaw_rate`` at 0 (:attr:`Effect.explain_fixed`).

    Parameters
    ----------
    ay, yaw_rate, roll_rate : float
        Latency of each sensor [s].
    """

    name = "sensor_delay"
    params = {
        "ay": ParamSpec("time", 0.0, -0.2, 0.2, 0.0, "a_y sensor latency [s]"),
        "yaw_rate": ParamSpec("time", 0.0, -0.2, 0.2, 0.0, "yaw-rate sensor latency [s]"),
        "roll_rate": ParamSpec("time", 0.0, -0.2, 0.2, 0.0, "roll-rate sensor latency [s]"),
    }
    doc = ("Per-sensor latency: a positive value means the sensor reports late (bus, filtering, logger). Only "
           "differences between the channels and the steer are visible in a log.")
    category = "sensor"
    observers = ("a first-order Padé state on each late sensor's output row; the other observers leave it "
                 "unobserved at its own pole -2/T (a negative value, a logging artefact, is not passed on)")
    #: a latency common to all channels is a steering dead time in a log: explain fits them relative to the gyro
    explain_fixed = {"yaw_rate": 0.0}

    def output_delays(self) -> dict:
        return {k: v for k, v in self.values.items() if abs(v) > 1e-9}


@register
class SteeringCompliance(Effect):
    """Steering-system elasticity: the road wheels lose ``compliance * F_yf`` of the steer angle.

    The effective front cornering stiffness is ``C_af / (1 + compliance C_af)``,
    why a fitted front stiffness comes out low on real cars.  Added to the
    vehicle's :attr:`~vehicle_models.params.SteeringParams.compliance`.

    Parameters
    ----------
    compliance : float
        Road-wheel angle lost per front axle lateral force [rad/N], >= 0.
    """

    name = "steering_compliance"
    params = {"compliance": ParamSpec("compliance", 2e-6, 0.0, 2e-5, 2e-6,
                                      "road-wheel angle lost per front lateral force [rad/N]")}
    doc = ("Steering-system elasticity: the road wheels lose compliance * F_yf of the steer angle, so a fitted front "
           "cornering stiffness comes out low (C_af / (1 + compliance * C_af)) on real cars.")
    observers = "the effective front stiffness C_af / (1 + compliance * C_af) in A and B"

    def vehicle(self, v):
        s = v.steering
        return dataclasses.replace(v, steering=dataclasses.replace(s, compliance=s.compliance
                                                                   + self.values["compliance"]))


@register
class CorneringStiffnessScale(Effect):
    """Both cornering stiffnesses scaled by one factor: ``C_af, C_ar -> scale C_af, scale C_ar``.

    A wrong parameter rather than missing physics (category ``parameter``:
    use ``diagbench fit`` on the stiffnesses instead).

    Parameters
    ----------
    scale : float
        Factor on both axle cornering stiffnesses [-].
    """

    name = "cornering_stiffness_scale"
    params = {"scale": ParamSpec("dimensionless", 1.0, 0.3, 3.0, 1.0, "factor on both cornering stiffnesses")}
    doc = ("Both cornering stiffnesses scaled by one factor: a wrong parameter rather than missing physics "
           "(use `diagbench fit` on the stiffnesses instead).")
    category = "parameter"
    refit_params = ("cornering_stiffness_front", "cornering_stiffness_rear")
    observers = "the scaled stiffnesses enter A and B directly"

    def vehicle(self, v):
        s = self.values["scale"]
        return dataclasses.replace(v, cornering_stiffness_front=v.cornering_stiffness_front * s,
                                   cornering_stiffness_rear=v.cornering_stiffness_rear * s)


# --------------------------------------------------------------------------- what the effects do, stage by stage
@dataclass
class AugmentedModel:
    """The linear model with effects: ``x' = A x + B delta``, ``y = C x + D delta + offset``.

    Parameters
    ----------
    A, B, C, D : arrays (..., n, n), (..., n, 1), (..., 3, n), (..., 3, 1)
        Batched over speed; outputs ``ay, yaw_rate, roll_rate``.
    offset : (3,) array
        Constant output offset (known sensor offsets).
    states : tuple of str
        The ``n`` state names.
    delay : float
        Steer dead time [s] left for an exact shift of the input (``pade=False``), else 0.
    output_delay : (3,) array
        Sensor latencies [s] left for an exact shift of the outputs (``pade=False``), else 0.
    output_states : dict
        Sensor -> index of the Padé state on its output row (``pade=True``): the
        observers of the *other* sensors cannot observe it and leave it at its pole.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    offset: np.ndarray
    states: tuple
    delay: float = 0.0
    output_delay: np.ndarray = field(default_factory=lambda: np.zeros(3))
    output_states: dict = field(default_factory=dict)


class SteerPath:
    """The steer between the actuator and the tyres, streamed per plant step: dead time, then lags.

    Before the dead time has passed the first value is held (no invented
    step).  Each lag is :class:`~vehicle_models.lti.FirstOrderLag` driven by
    the value upstream of it at the previous step, so that the stream equals
    :meth:`EffectChain.steer_series` sample for sample.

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
    """

    def __init__(self, delay: float, lags, dt: float, n: int):
        self.dead_time = DeadTime(delay, dt, n)
        self.lags = [FirstOrderLag(tau, dt, n) for tau in lags]
        self._prev = None

    def step(self, steer) -> np.ndarray:
        """Push the actuator's steer (n,) of this step; return the steer at the tyres (n,).

        Parameters
        ----------
        steer : (n,) array
            Road-wheel angle commanded at this step [rad].

        Returns
        -------
        (n,) array
            Road-wheel angle at the tyres [rad].
        """
        d = self.dead_time.step(steer)
        if not self.lags:
            return d
        if self._prev is None:
            for lag in self.lags:
                lag.reset(d)
            self._prev = d
        inp = self._prev
        for lag in self.lags:
            old = lag.value.copy()
            lag.step(inp)
            inp = old
        self._prev = d
        return self.lags[-1].value.copy()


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
        """The effects of the vehicle itself (without the measurement chain)."""
        return EffectChain([e for e in self.effects if e.category != "sensor"])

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
        return SteerPath(self.steer_delay, self.steer_lags, dt, n)

    def steer_series(self, steer, dt: float) -> np.ndarray:
        """The steer at the tyres for a whole uniformly sampled steer series (negative dead time allowed).

        Parameters
        ----------
        steer : (T,) array
            Road-wheel angle [rad].
        dt : float
            Sample step [s].

        Returns
        -------
        (T,) array
        """
        s = DeadTime.shift(steer, self.steer_delay, dt)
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
            on the last axis; not modified.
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
    def observer_model(self, v, vx, pade: bool = True) -> AugmentedModel:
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

        Returns
        -------
        AugmentedModel
        """
        v = self.vehicle(v)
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
        m = AugmentedModel(A=A, B=B, C=C, D=D, offset=np.zeros(3), states=states, delay=float(delay))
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
