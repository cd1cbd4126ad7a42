"""The effect registry: parameter schema, the :class:`Effect` base class and its hooks, :data:`EFFECTS`.

An effect is one :class:`Effect` subclass decorated with :func:`register`; the
order of registration is the catalogue order (:mod:`vehicle_models.effects.catalogue`
registers the shipped effects).  :func:`make_effect`, :func:`validate_effects`
and :func:`effects_of` build effects from a vehicle file's ``effects:``
mapping.  The hooks are documented in :mod:`vehicle_models.effects`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Mapping

from diagbench.core.errors import ConfigError, closest
from diagbench.core.units import parse_quantity

if TYPE_CHECKING:
    from vehicle_models.statespace import AugmentedModel

__all__ = ["ParamSpec", "Effect", "EFFECTS", "register", "make_effect", "validate_effects", "effects_of"]


@dataclass(frozen=True)
class ParamSpec:
    """One effect parameter: dimension, default, search bounds and start value (SI).

    Parameters
    ----------
    dimension : str
        Unit dimension of the value, a key of :data:`diagbench.core.units.DIMENSIONS`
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
    signals : tuple of str or None
        The sensors the effect acts on (``explain`` scores it there); None: all three.
    negligible : dict of str to (float, float)
        Per parameter, ``(null, size)``: the value at which the effect does
        nothing and the smallest departure from it that matters (one sample of
        a 100 Hz log for a latency, a sensor's noise for an offset, ...);
        ``explain`` does not name an effect whose fitted parameters all lie
        within ``size`` of ``null``.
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
    #: makes the tyres saturate (the Magic Formula) in the validation model's plant (``tire_saturation``)
    saturates_tyres: ClassVar[bool] = False
    #: for a 'parameter' effect: the vehicle parameters to fit instead of adding the effect
    refit_params: ClassVar[tuple] = ()
    #: parameters ``explain`` holds at these values (what a log cannot tell apart from another effect)
    explain_fixed: ClassVar[dict] = {}
    #: the sensors the effect acts on, where ``explain`` scores it (None: all three, as the vehicle's physics)
    signals: ClassVar[tuple | None] = None
    #: per parameter (null, size): ``explain`` names no effect whose fitted values are all within size of null
    negligible: ClassVar[dict] = {}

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

    def vehicle_at(self, v, ax: float):
        """The vehicle's *linear-model* parameters at a longitudinal acceleration ``ax`` (scheduling on a_x).

        Used by :meth:`EffectChain.observer_model` when it is given ``ax``
        (a linear model scheduled on a_x as it is on the speed); the plant
        gets a_x as an input instead.

        Parameters
        ----------
        v : VehicleParams
            The vehicle with the chain's :meth:`vehicle` changes (not modified).
        ax : float
            Longitudinal acceleration ``dv_x/dt`` [m/s^2].

        Returns
        -------
        VehicleParams
            ``v`` itself (default) or a changed copy.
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

    def input_offset(self) -> float:
        """Zero error of the steer sensor [rad road wheel]: the measured steer reads ``true + offset``.

        Effects' offsets add up.  The steer path of a *measured* steer
        (:meth:`EffectChain.steer_series`, a log) and the streamed steer path
        of a scenario (:class:`SteerPath`: the actuator's angle is what the
        steer sensor reads) subtract it before the dead time; the observer
        model carries it in :attr:`AugmentedModel.input_offset`.

        Returns
        -------
        float
            Offset [rad]; 0 (default) for none.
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
        (SI, CG signals) and the inputs ``speed`` [m/s], ``ax`` [m/s^2, the
        speed's time derivative] and ``steer`` [rad, the measured road-wheel
        angle] (where a caller has them; :meth:`EffectChain.sensor_signals`
        derives ``ax`` from ``speed``); modify the dict in place.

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
            Latency [s] per sensor name of :data:`~diagbench.core.signals.SENSORS`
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
