"""Vehicle parameters: strict YAML schema -> frozen dataclasses in SI.

The top-level keys follow Table 1 of the paper and are a public contract
(portable vehicle files).  All values are measurable quantities; the axes are
ISO 8855 (x forward, y left, z up; roll positive right side down).

Sign conventions of the roll-coupling derivatives (ISO 8855):

* ``camber_per_roll_front`` (dγf/dφ): change of front camber per unit body
  roll, camber positive when the wheel top leans to the left (+y); a wheel that
  leans with the body has a negative value.  Camber thrust ``C_γf·γ`` acts
  towards the lean.
* ``roll_steer_rear`` (dδr/dφ): rear road-wheel steer (positive left) per unit
  roll (positive right side down).  Positive = roll understeer at the rear.
* ``ixz``: roll-yaw product of inertia ∫ x z dm in ISO axes.  The paper's
  equations use the same physical quantity (its SAE z axis points down and its
  ``+I_xz`` terms become ``-I_xz`` in ISO form).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from diagbench.core.errors import ConfigError, closest
from diagbench.core.schema import Field, check_keys, load_yaml, read_mapping
from diagbench.core.signals import G

from vehicle_models.component_params import (
    SENSOR_FIELDS, STEERING_FIELDS, TYRE_FIELDS, SensorSpec, SteeringParams, TyreParams, default_sensors,
)
from vehicle_models.effects import catalogue  # noqa: F401 - registers the catalogue (validate_effects knows it)
from vehicle_models.effects.registry import validate_effects
from vehicle_models.model_error import ModelError, model_error_from_dict

__all__ = [
    "G",
    "VehicleParams",
    "VEHICLE_FIELDS",
    "load_vehicle",
    "vehicle_from_dict",
    "shipped_vehicles",
    "resolve_vehicle_path",
]

VEHICLE_DIR = Path(__file__).parent / "vehicles"

VEHICLE_FIELDS: dict[str, Field] = {
    "mass": Field("mass", positive=True, maximum=60000.0, doc="total vehicle mass M [kg]"),
    "sprung_mass": Field("mass", positive=True, doc="sprung mass M_s [kg]"),
    "roll_arm": Field("length", minimum=0.0, doc="h_s: sprung-mass CG above the roll axis [m]"),
    "cg_height": Field("length", positive=True, maximum=3.0, doc="CG height above ground [m]"),
    "lf": Field("length", positive=True, maximum=6.0, doc="CG to front axle [m]"),
    "lr": Field("length", positive=True, maximum=6.0, doc="CG to rear axle [m]"),
    "track": Field("length", positive=True, maximum=3.5, doc="track width [m]"),
    "izz": Field("inertia", positive=True, doc="total yaw inertia I_zz [kg m^2]"),
    "ixx": Field("inertia", positive=True, doc="sprung-mass roll inertia about the roll axis [kg m^2]"),
    "ixz": Field("inertia", doc="sprung-mass roll-yaw product of inertia (ISO axes) [kg m^2]"),
    "cornering_stiffness_front": Field("force_per_angle", positive=True, doc="front axle C_af [N/rad]"),
    "cornering_stiffness_rear": Field("force_per_angle", positive=True, doc="rear axle C_ar [N/rad]"),
    "roll_stiffness": Field("moment_per_angle", positive=True, doc="total suspension roll stiffness k_s [N m/rad]"),
    "roll_damping": Field("moment_damping", minimum=0.0, doc="total roll damping c_s [N m s/rad]"),
    "camber_thrust_front": Field("force_per_angle", minimum=0.0, doc="front axle camber stiffness C_gf [N/rad]"),
    "camber_per_roll_front": Field("angle_per_angle", doc="d gamma_f / d phi [rad/rad]"),
    "roll_steer_rear": Field("angle_per_angle", doc="d delta_r / d phi [rad/rad]"),
    "friction": Field("dimensionless", positive=True, maximum=2.0, doc="tyre-road friction coefficient mu"),
}

_OPTIONAL_TOP = {
    "name": Field(None, doc="vehicle name"),
    "width": Field("length", default=None, positive=True, doc="body width [m] (cone layout); default track + 0.25 m"),
    "description": Field(None, default="", doc="free text"),
}


@dataclass(frozen=True)
class VehicleParams:
    """All vehicle parameters in SI (see :data:`VEHICLE_FIELDS`).

    Axes and signs are ISO 8855 (module docstring).  Constructing the class
    directly does not check the parameters; :func:`vehicle_from_dict`,
    :func:`load_vehicle` and :meth:`replace` check them (bounds, and that the
    body is statically stable and the 3-DOF mass matrix positive definite).

    Parameters
    ----------
    name : str
        Vehicle name (non-empty).
    mass : float
        Total vehicle mass ``M`` [kg].
    sprung_mass : float
        Sprung mass ``M_s`` [kg], <= ``mass``.
    roll_arm : float
        ``h_s``: height of the sprung-mass CG above the roll axis [m], <= ``cg_height``.
    cg_height : float
        CG height above the ground [m].
    lf, lr : float
        Distance from the CG to the front / rear axle [m].
    track : float
        Track width [m].
    izz : float
        Total yaw moment of inertia ``I_zz`` [kg m^2].
    ixx : float
        Sprung-mass roll moment of inertia about the roll axis [kg m^2].
    ixz : float
        Sprung-mass roll-yaw product of inertia ``∫ x z dm`` in ISO axes [kg m^2];
        ``ixz**2 < ixx * izz``.
    cornering_stiffness_front, cornering_stiffness_rear : float
        Axle cornering stiffness ``C_af``, ``C_ar`` (both wheels) [N/rad].
    roll_stiffness : float
        Total suspension roll stiffness ``k_s`` [N m/rad]; must exceed
        ``sprung_mass * roll_arm * g``.
    roll_damping : float
        Total suspension roll damping ``c_s`` [N m s/rad], >= 0.
    camber_thrust_front : float
        Front axle camber stiffness ``C_gf`` [N/rad], >= 0.
    camber_per_roll_front : float
        ``dγf/dφ``: front camber change per body roll [rad/rad] (sign: module docstring).
    roll_steer_rear : float
        ``dδr/dφ``: rear road-wheel steer per body roll [rad/rad]; positive is
        roll understeer (module docstring).
    friction : float
        Tyre-road friction coefficient ``mu`` [-], in (0, 2].
    width : float or None
        Body width [m] (cone layout), >= ``track``; None: ``track + 0.25`` m
        (see :attr:`body_width`).
    description : str
        Free text.
    tyres : TyreParams
        Nonlinear tyre parameters.
    steering : SteeringParams
        Steering actuator.
    sensors : mapping of str to SensorSpec
        Sensor name (``ay``, ``yaw_rate``, ``roll_rate``) -> its specification.
    effects : mapping of str to mapping of str to float
        The model effects: effect name -> ``{parameter: SI value}``, validated by
        :func:`vehicle_models.effects.validate_effects`.
    model_error : ModelError or None
        How well this model matched the real car, measured by ``fit`` or
        ``explain`` on a log (:mod:`vehicle_models.model_error`); None: not
        calibrated.
    source : str
        Where the parameters come from (file path or ``where`` of
        :func:`vehicle_from_dict`), for error messages.
    roll_stop_angle, roll_stop_stiffness : float
        Roll bump stop of the nonlinear plant: beyond ``|phi| > roll_stop_angle``
        [rad] the suspension adds ``roll_stop_stiffness (|phi| - roll_stop_angle)``
        [N m/rad] of roll moment.  Set by the ``roll_bump_stop`` effect, not a
        vehicle-file key (0: none).
    pitch_transfer : float
        Gain on the longitudinal load transfer ``M a_x h_cg / L`` of the
        nonlinear plant [-].  Set by the ``longitudinal_load_transfer`` effect,
        not a vehicle-file key (0: none).
    linear_tyres : bool
        The nonlinear plant uses linear tyres (``C alpha`` per axle, the
        stiffness at the axle load): the validation model of a chain with a
        nonlinear effect but without ``tire_saturation``
        (:meth:`~vehicle_models.effects.chain.EffectChain.model_vehicle`).  Not a
        vehicle-file key.
    """

    name: str
    mass: float
    sprung_mass: float
    roll_arm: float
    cg_height: float
    lf: float
    lr: float
    track: float
    izz: float
    ixx: float
    ixz: float
    cornering_stiffness_front: float
    cornering_stiffness_rear: float
    roll_stiffness: float
    roll_damping: float
    camber_thrust_front: float
    camber_per_roll_front: float
    roll_steer_rear: float
    friction: float
    width: float | None = None
    description: str = ""
    tyres: TyreParams = field(default_factory=TyreParams)
    steering: SteeringParams = field(default_factory=SteeringParams)
    sensors: Mapping[str, SensorSpec] = field(default_factory=default_sensors)
    effects: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    model_error: ModelError | None = None
    source: str = ""
    roll_stop_angle: float = 0.0  # set by effects (roll_bump_stop), not a vehicle-file key
    roll_stop_stiffness: float = 0.0
    pitch_transfer: float = 0.0  # set by effects (longitudinal_load_transfer), not a vehicle-file key
    linear_tyres: bool = False  # the validation model's plant without tire_saturation, not a vehicle-file key

    @property
    def wheelbase(self) -> float:
        """Wheelbase ``L = lf + lr`` [m]."""
        return self.lf + self.lr

    @property
    def body_width(self) -> float:
        """Body width [m]: ``width``, or ``track + 0.25`` m when not given."""
        return self.width if self.width is not None else self.track + 0.25

    @property
    def understeer_gradient(self) -> float:
        """Textbook K = M/L (lr/C_af - lf/C_ar) [rad/(m/s^2)], without roll steer."""
        L = self.wheelbase
        return self.mass / L * (self.lr / self.cornering_stiffness_front - self.lf / self.cornering_stiffness_rear)

    def replace(self, **changes) -> "VehicleParams":
        """A copy with some fields changed (``dataclasses.replace``), re-validated.

        Parameters
        ----------
        **changes
            Field name -> new value (SI; no units are parsed here).

        Returns
        -------
        VehicleParams

        Raises
        ------
        ConfigError
            If the changed parameters are inconsistent (see the class docstring).
        """
        new = dataclasses.replace(self, **changes)
        _check_consistency(new, new.source or new.name)
        return new

    def to_dict(self) -> dict:
        """Plain SI mapping that :func:`vehicle_from_dict` reads back.

        Returns
        -------
        dict
            The vehicle-file structure with float values (``source`` is not
            included; infinite sensor ranges and an unset steering ratio are left out).
        """
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        for key in VEHICLE_FIELDS:
            out[key] = float(getattr(self, key))
        if self.width is not None:
            out["width"] = float(self.width)
        out["tyres"] = {k: float(v) for k, v in dataclasses.asdict(self.tyres).items()}
        out["steering"] = {k: float(v) for k, v in dataclasses.asdict(self.steering).items() if v is not None}
        out["sensors"] = {
            s: {k: float(v) for k, v in dataclasses.asdict(spec).items() if np.isfinite(v)}
            for s, spec in self.sensors.items()
        }
        if self.effects:
            out["effects"] = {k: {p: float(v) for p, v in ps.items()} for k, ps in self.effects.items()}
        if self.model_error is not None:
            out["model_error"] = self.model_error.to_dict()
        return out


def _check_consistency(v: VehicleParams, where: str) -> None:
    if v.sprung_mass > v.mass:
        raise ConfigError(f"{where}: sprung_mass ({v.sprung_mass:g} kg) cannot exceed mass ({v.mass:g} kg)")
    if v.roll_arm > v.cg_height:
        raise ConfigError(
            f"{where}: roll_arm ({v.roll_arm:g} m) exceeds cg_height ({v.cg_height:g} m): "
            "the roll axis would lie below the ground"
        )
    if v.roll_stiffness <= v.sprung_mass * v.roll_arm * G:
        raise ConfigError(
            f"{where}: roll_stiffness ({v.roll_stiffness:g} N m/rad) must exceed sprung_mass*roll_arm*g "
            f"({v.sprung_mass * v.roll_arm * G:.0f} N m/rad), otherwise the body falls over"
        )
    if v.ixz ** 2 >= v.ixx * v.izz:
        raise ConfigError(f"{where}: ixz^2 must be smaller than ixx*izz (inertia matrix not positive definite)")
    # the full mass matrix of the 3-DOF model must be positive definite
    P = np.array(
        [[v.mass, 0.0, -v.sprung_mass * v.roll_arm], [0.0, v.izz, -v.ixz], [-v.sprung_mass * v.roll_arm, -v.ixz, v.ixx]]
    )
    if np.min(np.linalg.eigvalsh(P)) <= 0:
        raise ConfigError(
            f"{where}: ixx ({v.ixx:g}) is too small for sprung_mass*roll_arm: the 3-DOF mass matrix is not "
            "positive definite (ixx is about the roll axis and must exceed sprung_mass*roll_arm^2*sprung_mass/mass)"
        )
    if v.width is not None and v.width < v.track:
        raise ConfigError(f"{where}.width: body width ({v.width:g} m) is smaller than the track ({v.track:g} m)")


def _read_sensors(data, where: str) -> dict[str, SensorSpec]:
    data = data or {}
    check_keys(data, SENSOR_FIELDS, where)
    return {s: SensorSpec(**read_mapping(data.get(s), f, f"{where}.{s}")) for s, f in SENSOR_FIELDS.items()}


def _read_effects(data, where: str) -> dict:
    """Effects are validated by the effect registry (:mod:`vehicle_models.effects`)."""
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping of effect names to their parameters")
    return validate_effects(data, where)


SECTIONS = ("tyres", "steering", "sensors", "effects", "model_error")


def vehicle_from_dict(data: Mapping, where: str = "vehicle") -> VehicleParams:
    """Build :class:`VehicleParams` from a mapping (strictly validated).

    Parameters
    ----------
    data : mapping
        The vehicle-file structure: the keys of :data:`VEHICLE_FIELDS`, ``name``,
        optional ``width`` and ``description``, and the sections ``tyres``,
        ``steering``, ``sensors``, ``effects`` and ``model_error``.  Values may carry units
        (``"1500 kg"``); plain numbers are SI.
    where : str
        Location for error messages (a file path); also stored as ``source``.

    Returns
    -------
    VehicleParams
        In SI.

    Raises
    ------
    ConfigError
        For an unknown or missing key, a bad unit, a value out of bounds, an
        invalid effect, or inconsistent parameters.
    """
    valid = list(VEHICLE_FIELDS) + list(_OPTIONAL_TOP) + list(SECTIONS)
    check_keys(data, valid, where)
    if "name" not in data or not isinstance(data["name"], str) or not data["name"].strip():
        raise ConfigError(f"{where}.name: missing required key (a non-empty string)")
    top = read_mapping({k: data[k] for k in VEHICLE_FIELDS if k in data}, VEHICLE_FIELDS, where)
    width = read_mapping({"width": data.get("width")}, {"width": _OPTIONAL_TOP["width"]}, where)["width"]
    v = VehicleParams(
        name=data["name"].strip(),
        description=str(data.get("description") or ""),
        width=width,
        tyres=TyreParams(**read_mapping(data.get("tyres"), TYRE_FIELDS, f"{where}.tyres")),
        steering=SteeringParams(**read_mapping(data.get("steering"), STEERING_FIELDS, f"{where}.steering")),
        sensors=_read_sensors(data.get("sensors"), f"{where}.sensors"),
        effects=_read_effects(data.get("effects"), f"{where}.effects"),
        model_error=model_error_from_dict(data.get("model_error"), f"{where}.model_error"),
        source=where,
        **top,
    )
    _check_consistency(v, where)
    return v


def shipped_vehicles() -> dict[str, Path]:
    """Names and paths of the vehicle files shipped with diagbench.

    Returns
    -------
    dict of str to Path
        File stem (e.g. ``"sedan"``) -> path of the YAML file, sorted by path.
    """
    return {p.stem: p for p in sorted(VEHICLE_DIR.glob("*.yaml"))}


def resolve_vehicle_path(ref: str, base: Path | None = None) -> Path:
    """A vehicle reference is a path (relative to ``base``) or a shipped name.

    Tried in order: ``base / ref`` (for a relative ``ref``), ``ref`` itself
    (relative to the working directory), then a shipped vehicle named ``ref``.

    Parameters
    ----------
    ref : str
        File path or name of a shipped vehicle (:func:`shipped_vehicles`).
    base : Path, optional
        Folder relative paths are resolved against first (e.g. the scenario
        file's folder).

    Returns
    -------
    Path
        An existing vehicle file.

    Raises
    ------
    ConfigError
        If no file is found (the message lists the shipped vehicles).
    """
    p = Path(ref)
    if base is not None and not p.is_absolute():
        cand = base / p
        if cand.is_file():
            return cand
    if p.is_file():
        return p
    shipped = shipped_vehicles()
    if ref in shipped:
        return shipped[ref]
    shown = base / p if base is not None and not p.is_absolute() else p
    raise ConfigError(
        f"{shown}: vehicle file not found; give a path relative to the scenario file or one of the shipped "
        f"vehicles {sorted(shipped)}{closest(ref, shipped)}"
    )


def load_vehicle(path_or_name: str | Path, base: Path | None = None) -> VehicleParams:
    """Load and validate a vehicle YAML file (or a shipped vehicle by name).

    Parameters
    ----------
    path_or_name : str or Path
        File path or shipped vehicle name (see :func:`resolve_vehicle_path`).
    base : Path, optional
        Folder a relative path is resolved against first.

    Returns
    -------
    VehicleParams
        In SI, with ``source`` the file's path.

    Raises
    ------
    ConfigError
        If the file is not found, is not valid YAML, or fails validation
        (:func:`vehicle_from_dict`).
    """
    path = resolve_vehicle_path(str(path_or_name), base)
    data = load_yaml(path, "vehicle file")
    return vehicle_from_dict(data, str(path))
