"""Sanity checks that protect the user: the vehicle file's handling, the steer gain, the signs.

* :func:`vehicle_info` — understeer gradient of the linear model (roll steer,
  camber and steering compliance included), with the characteristic speed
  ``sqrt(L / K)`` of an understeering car or the critical speed
  ``sqrt(-L / K)`` of an oversteering one (above which the model is unstable);
* :func:`steer_gain_check` — measured versus model yaw-rate gain: a factor
  near 57.3 (180/pi) betrays a steer in deg read as rad (or the reverse), a
  factor near the steering ratio a steering-wheel angle mapped as the
  road-wheel angle;
* :func:`sign_checks` — a measured signal anti-correlated with the model's is
  a flipped sign (ISO 8855: ``ay``, ``yaw_rate`` positive in a left turn).
"""
from __future__ import annotations

import numpy as np

from diagbench.core.signals import G, SENSORS

__all__ = ["vehicle_info", "steer_gain_check", "sign_checks", "DEG_PER_RAD"]

DEG_PER_RAD = 180.0 / np.pi
#: speed [m/s] at which the linear model's steady-state yaw gain defines the understeer gradient
REFERENCE_SPEED = 20.0


def vehicle_info(vehicle) -> dict:
    """Understeer gradient and characteristic or critical speed of the vehicle's linear model.

    ``K`` follows from the steady-state yaw gain of the full linear model
    (with the vehicle's effects) at :data:`REFERENCE_SPEED`:
    ``r / delta = v / (L + K v^2)``.

    Parameters
    ----------
    vehicle : VehicleParams

    Returns
    -------
    dict
        ``understeer_gradient`` [rad/(m/s²)], ``understeer_gradient_deg_per_g`` [deg/g],
        ``characteristic_speed`` or ``critical_speed`` [m/s] (None if neutral),
        ``oversteer`` (bool) and ``warning`` (str or None).
    """
    from vehicle_models.effects import EffectChain
    from vehicle_models.linear import linear_model

    v = EffectChain.of(vehicle).vehicle_part().linear_part().vehicle(vehicle)
    vx = REFERENCE_SPEED
    gain = linear_model(v, vx).steady_state(1.0)["out_yaw_rate"]
    L = v.wheelbase
    K = (vx / gain - L) / vx**2
    out = {"understeer_gradient": float(K), "understeer_gradient_deg_per_g": float(K * DEG_PER_RAD * G),
           "characteristic_speed": None, "critical_speed": None, "oversteer": bool(K < 0), "warning": None}
    if K > 1e-9:
        out["characteristic_speed"] = float(np.sqrt(L / K))
    elif K < -1e-9:
        vc = float(np.sqrt(-L / K))
        out["critical_speed"] = vc
        out["warning"] = (f"{vehicle.name}: the vehicle data describe an OVERSTEERING car (understeer gradient "
                          f"{out['understeer_gradient_deg_per_g']:.2f} deg/g, critical speed {vc:.1f} m/s = "
                          f"{vc * 3.6:.0f} km/h, above which the model is unstable); check the cornering "
                          "stiffnesses and lf/lr")
    return out


def steer_gain_check(measured, model, ratio=None) -> str | None:
    """A warning if the measured yaw rate is a deg/rad or steering-ratio factor off the model's.

    Parameters
    ----------
    measured, model : (T,) arrays
        Yaw rate [rad/s] of the log and of the model driven by the log's steer.
    ratio : float, optional
        The vehicle's steering ratio (default 16 for the hint).

    Returns
    -------
    str or None
    """
    a, b = np.asarray(measured, float), np.asarray(model, float)
    ok = np.isfinite(a) & np.isfinite(b)
    den = float(b[ok] @ b[ok])
    if ok.sum() < 10 or den <= 0:
        return None
    k = float(a[ok] @ b[ok]) / den
    if not np.isfinite(k) or k == 0:
        return None
    r = float(ratio or 16.0)
    near = {DEG_PER_RAD: "the steer looks like degrees read as radians (or the yaw rate like radians read as "
                         "degrees): check the steer unit in the mapping/header",
            1.0 / DEG_PER_RAD: "the steer looks like radians read as degrees: check the steer unit",
            r: f"the steer looks like the steering-wheel angle: map it as steering_wheel with steering.ratio "
               f"(~{r:g}) instead of as the road-wheel steer",
            1.0 / r: "the steer looks like the road-wheel angle divided by the steering ratio twice: check "
                     "steering_wheel and steering.ratio"}
    for factor, hint in near.items():
        if abs(np.log(abs(k) / factor)) < np.log(1.5):
            return (f"steer gain: the measured yaw rate is {abs(k):.3g} x the model's ({k:+.3g}); {hint}")
    if abs(k) > 3 or abs(k) < 1 / 3:
        return (f"steer gain: the measured yaw rate is {abs(k):.3g} x the model's: check the steer's unit, "
                "sign and steering ratio before fitting anything")
    return None


def sign_checks(measured: dict, model: dict, threshold: float = -0.3) -> list:
    """Warnings for signals anti-correlated with the model (a flipped sign).

    Parameters
    ----------
    measured, model : dict
        Sensor -> (T,) arrays.
    threshold : float
        Correlation below which a sign flip is reported.

    Returns
    -------
    list of str
    """
    out = []
    for k in SENSORS:
        a, b = np.asarray(measured[k], float), np.asarray(model[k], float)
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.sum() < 10 or np.std(a[ok]) == 0 or np.std(b[ok]) == 0:
            continue
        r = float(np.corrcoef(a[ok], b[ok])[0, 1])
        if r < threshold:
            out.append(f"{k}: the measurement is anti-correlated with the model (r = {r:+.2f}): a flipped sign? "
                       "(ISO 8855: ay and yaw_rate positive in a left turn, roll rate positive right side down; "
                       "fix it with 'sign: -1' in the mapping)")
    return out
