"""Why a log false-alarmed: each false-alarm episode's regime, residuals, model-error evidence and a pointer.

An *episode* is a run of ECU samples of one piece with a decision other than
``none`` while no injected fault acts (after the settling time); two runs less
than :data:`MERGE_GAP` apart are one episode (a residual chattering about its
limit).  For each episode:

- **regime** at its worst sample (the largest residual / limit): measured
  ``a_y``, speed, ``a_x = dv/dt`` and the steer rate (slopes of a least-squares
  line over 0.5 s and 0.1 s, :func:`vehicle_models.effects.chain.longitudinal_acceleration`,
  as ``explain``'s excitation), the roll angle (the logged roll rate integrated
  over the piece, linearly detrended); and the peaks of ``|a_y|``, ``|a_x|``,
  ``|steer|``, ``|steer rate|``, ``|roll|`` over the episode and the
  :data:`LEAD` seconds before it (a lag acts before its residual shows).
  ``|a_y|`` is given against the calibrated range (the vehicle's
  ``model_error``), the tyres' linear limit (:func:`vehicle_models.tyres.linear_limit`,
  an axle 10 % below ``C alpha``, as the run report's validity) and ``mu g``;
- **each residual that fired**: its value against its limit (the paper's
  threshold or the robust adaptive limit) at its own worst sample, as a ratio and
  in display units (m/s^2, deg/s), its sensor and observer
  (:data:`~diagbench.diagnosis.residuals.RESIDUALS`), and its *signature*: the
  signed residual ``e = y - y_hat`` over the episode and :data:`SIGNATURE_HALF`
  s either side, fitted by each single term of :data:`TERMS` (least squares
  ``e = c x``; share ``(x.e)^2 / (x.x e.e)`` of its sum of squares); the best
  term counts when its share is at least :data:`SIGNATURE_SHARE`.  The terms
  are those of ``explain``'s residual hint (:mod:`diagbench.validation.hint`),
  local: a constant (an offset), the sensor's rate ``dy/dt`` (a lag ``tau``:
  ``y(t) = y_model(t - tau)`` leaves ``e = -tau dy/dt``), the sensor's own value
  (a gain error) and, on ``a_y``, ``g sin(phi)`` (gravity through the roll);
- **model-error evidence**: the calibrated model error of the sensor's signal
  at the worst sample's ``|a_y|`` and speed (:meth:`~vehicle_models.model_error.ModelError.lookup`:
  its size sigma, correlation time, covered or not) and the residual in those sigmas
  ("sigmas"; the residual is against an observer, the error against the
  open-loop model, so a few sigmas are the model's own error, tens are not);
  ``None`` for an uncalibrated vehicle;
- **pointer**: the effects ``explain`` would check (``--candidates``) and the
  parameters ``fit`` would re-fit, by the rules below (every rule that holds
  adds its names, in this order; none: the whole catalogue), with the reason in
  words; :mod:`diagbench.reporting.diagnose_why` writes the commands.

Rules (:data:`RULES`) and the physics each rests on:

- ``tyre_limit``: peak ``|a_y|`` at or over the tyres' linear limit, or beyond the
  calibrated ``|a_y|`` -> ``tire_saturation`` (its friction), ``cornering_stiffness_scale``:
  the tyre force falls below ``C alpha``; a calibration below that regime has not seen it.
- ``lag``: the steer moves (peak rate at least :data:`STEER_MOVING`) and a residual's
  signature is a lag of at most :data:`TAU_PLAUSIBLE` -> ``steering_dead_time``,
  ``steering_lag``, ``tire_relaxation``, ``sensor_delay``: a lag between steer and response
  (real steering, tyre ``sigma / v`` and bus lags are 10-150 ms; the observers' closed
  loop shows a dead time a little longer than it is: 60 ms read as 85-120 ms on
  ``examples/track_log.csv``).
- ``offset``: a residual's signature is a constant, and the piece's median signed residual
  has its sign and at least :data:`OFFSET_SHARE` of its size (an offset stays; a step
  steer's plateau does not) -> ``steer_offset``, ``sensor_bias``: the steer's zero, a sensor's
  offset, or the road's bank or crown (read by the accelerometer as ``g sin(bank)``).
- ``straight``: peak ``|steer|`` under :data:`STRAIGHT_STEER` and ``|a_y|`` under
  :data:`STRAIGHT_AY` with an ``a_y`` or yaw-rate residual -> ``steer_offset``, ``sensor_bias``:
  the model predicts no lateral response there, what is left is an offset.
- ``braking``: peak ``|a_x|`` at least :data:`AX_HIGH` -> ``longitudinal_load_transfer``
  (``a_x h / (g l)`` of the axle load moves and load-sensitive tyres change stiffness), on an
  ``a_y`` residual also ``imu_misalignment`` (a yawed accelerometer reads ``psi a_x``).
- ``ay_roll``: an ``a_y`` residual's signature is ``g sin(phi)`` -> ``roll_gravity``,
  ``accel_height``: a body-fixed accelerometer reads ``g sin(phi)`` and ``-z phi''``.
- ``gain``: a residual's signature is its sensor's own value, in the linear range ->
  ``cornering_stiffness_scale``, ``steering_compliance`` and re-fit the cornering stiffnesses
  (a steady-state gain: the understeer gradient); on a roll-rate residual re-fit
  ``roll_stiffness``, ``roll_damping``.

Measured (``sedan`` datasheet model on :func:`~diagbench.validation.tracklog.make_track_log`
logs of the nonlinear sedan): with a hidden 60-80 ms steering dead time every episode points
to ``lag``; with a 0.5 deg steer offset or a 0.6 m/s^2 accelerometer bias 2 of 3 and 2 of 2
to ``offset``; a step steer to 0.95 g to ``tyre_limit``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from diagbench.core.signals import G, SENSORS
from diagbench.diagnosis.residuals import DECISIONS, RESIDUALS

__all__ = ["false_alarm_episodes", "alarm_episodes", "episode_pointer", "RULES", "MERGE_GAP", "LEAD", "STEER_MOVING", "TAU_PLAUSIBLE", "AX_HIGH", "STRAIGHT_STEER", "STRAIGHT_AY",
           "SIGNATURE_HALF", "SIGNATURE_SHARE", "OFFSET_SHARE", "TERMS", "signature"]

#: alarm runs less than this apart form one episode [s]
MERGE_GAP = 0.3
#: the regime's peaks are taken over the episode and this long before it [s]
LEAD = 0.3
#: the steer is moving: peak road-wheel steer rate at least this [rad/s] (2 deg/s, 31 deg/s at a 15.5 wheel)
STEER_MOVING = np.deg2rad(2.0)
#: longest lag a real steering / tyre / sensor chain has [s]
TAU_PLAUSIBLE = 0.2
#: braking or accelerating hard enough to move axle load: peak ``|a_x|`` at least this [m/s^2] (about 0.2 g)
AX_HIGH = 2.0
#: on the straight: peak ``|road-wheel steer|`` below this [rad] and peak ``|a_y|`` below :data:`STRAIGHT_AY` [m/s^2]
STRAIGHT_STEER = np.deg2rad(0.5)
STRAIGHT_AY = 0.5
#: the signature of a residual is fitted over its episode and this long either side [s]
SIGNATURE_HALF = 1.0
#: a term is a residual's signature when it explains at least this share of its sum of squares there
SIGNATURE_SHARE = 0.5
#: an offset holds when the piece's median signed residual has its sign and at least this share of its size
OFFSET_SHARE = 0.2
#: the signature's terms: meaning
TERMS = {"offset": "a constant (an offset)", "lag": "the sensor's rate dy/dt (a lag: y - y_model = -tau dy/dt)",
         "gain": "the sensor's own value y (a gain error)",
         "roll": "g sin(phi), on an a_y residual (gravity read through the body's roll)"}
#: the steer rate and a sensor's rate are slopes over this window [s] (a logged steer is quantised)
RATE_WINDOW = 0.1

_UNIT = {"ay": ("m/s^2", 1.0), "yaw_rate": ("deg/s", 180.0 / np.pi), "roll_rate": ("deg/s", 180.0 / np.pi)}


def _r(x, nd: int = 4):
    return None if x is None or not np.isfinite(x) else round(float(x), nd)


def alarm_episodes(alarm, rate: float, merge_gap: float = MERGE_GAP) -> list:
    """Index ranges ``(a, b)`` of the runs of ``alarm``, runs closer than ``merge_gap`` joined.

    Parameters
    ----------
    alarm : (T,) array of bool
        A false alarm at each ECU sample.
    rate : float
        ECU rate [Hz].
    merge_gap : float
        Runs whose gap is shorter than this are one episode [s].

    Returns
    -------
    list of (int, int)
        Start and stop (exclusive) of each episode, in time order.
    """
    x = np.concatenate([[False], np.asarray(alarm, bool), [False]])
    edges = np.flatnonzero(x[1:] != x[:-1])
    runs = [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2])]
    out = []
    for a, b in runs:
        if out and (a - out[-1][1]) / rate < merge_gap:
            out[-1][1] = b
        else:
            out.append([a, b])
    return [tuple(r) for r in out]


def _series(s, rate: float) -> dict:
    """a_x, steer rate, roll angle and each sensor's rate over one piece [SI]."""
    from scipy.integrate import cumulative_trapezoid
    from scipy.signal import detrend

    from vehicle_models.effects.chain import longitudinal_acceleration

    dt = 1.0 / rate
    p = s.logged[:, 2]
    roll = detrend(cumulative_trapezoid(p, dx=dt, initial=0.0), type="linear") if p.size > 2 else np.zeros_like(p)
    return {"ax": longitudinal_acceleration(s.speed, dt), "steer_rate": longitudinal_acceleration(s.steer, dt, RATE_WINDOW),
            "roll": roll, "rates": longitudinal_acceleration(s.logged.T, dt, RATE_WINDOW).T}


def _context(vehicle) -> dict:
    """What the regime is measured against: calibrated |a_y|, the tyres' linear limit, mu g."""
    from vehicle_models.tyres import linear_limit

    me = getattr(vehicle, "model_error", None)
    try:
        lin = float(linear_limit(vehicle).ay)
    except (ValueError, AttributeError, TypeError):
        lin = None
    up = None if me is None or not np.isfinite(me.max_abs_ay) else float(me.max_abs_ay)
    return {"model_error": me, "calibrated_up_to": up, "linear_limit_ay": lin,
            "friction_limit_ay": float(vehicle.friction) * G}


def _regime(s, ser: dict, k: int, w: slice, ctx: dict) -> dict:
    deg = np.rad2deg
    ay_max = float(np.max(np.abs(s.logged[w, 0])))
    up, lin = ctx["calibrated_up_to"], ctx["linear_limit_ay"]
    return {"ay": _r(s.logged[k, 0]), "speed": _r(s.speed[k], 3), "ax": _r(ser["ax"][k]),
            "steer_deg": _r(deg(s.steer[k])), "steer_rate_deg_s": _r(deg(ser["steer_rate"][k]), 3),
            "roll_deg": _r(deg(ser["roll"][k])), "window": [_r(s.t[w.start], 3), _r(s.t[w.stop - 1], 3)],
            "abs_ay_max": _r(ay_max), "abs_ax_max": _r(np.max(np.abs(ser["ax"][w]))),
            "abs_steer_max_deg": _r(deg(np.max(np.abs(s.steer[w])))),
            "abs_steer_rate_max_deg_s": _r(deg(np.max(np.abs(ser["steer_rate"][w]))), 3),
            "abs_roll_max_deg": _r(deg(np.max(np.abs(ser["roll"][w])))),
            "calibrated_up_to": up, "abs_ay_of_calibrated": None if up is None else _r(ay_max / up, 3),
            "beyond_calibration": None if ctx["model_error"] is None else bool(up is not None and ay_max > up),
            "linear_limit_ay": _r(lin), "abs_ay_of_linear_limit": None if not lin else _r(ay_max / lin, 3),
            "friction_limit_ay": _r(ctx["friction_limit_ay"]),
            "abs_ay_of_friction": _r(ay_max / ctx["friction_limit_ay"], 3)}


def signature(e, terms: dict) -> dict | None:
    """Which single term explains most of a signed residual: its share of the sum of squares and coefficient.

    Parameters
    ----------
    e : (N,) array
        Signed residual ``y - y_hat`` [SI].
    terms : dict of str to (N,) array
        Candidate terms (:data:`TERMS`).

    Returns
    -------
    dict or None
        ``term`` (None when no term reaches :data:`SIGNATURE_SHARE`), ``share`` and ``coefficient`` (least
        squares ``e = coefficient * term``) of the best one, ``shares`` of all; None for a zero residual.
    """
    e = np.asarray(e, float)
    ee = float(e @ e)
    if e.size < 3 or not ee > 0:
        return None
    fits = {}
    for k, x in terms.items():
        xx = float(x @ x)
        fits[k] = ((float(x @ e) ** 2) / (xx * ee), float(x @ e) / xx) if xx > 0 else (0.0, 0.0)
    best = max(fits, key=lambda k: fits[k][0])
    share, coef = fits[best]
    return {"term": best if share >= SIGNATURE_SHARE else None, "share": share, "coefficient": coef,
            "shares": {k: round(v[0], 3) for k, v in fits.items()}}


def _signature_of(s, ser: dict, name: str, sl: slice) -> dict | None:
    """:func:`signature` of residual ``name`` over the samples ``sl`` (settled, no fault), display units."""
    sensor, observer = RESIDUALS[name]
    j, i = SENSORS.index(sensor), SENSORS.index(observer)
    ok = (s.enabled & ~s.fault_active)[sl]
    e = (s.measured[sl, j] - s.output.estimates[0, sl, i, j])[ok]
    terms = {"offset": np.ones(e.size), "lag": ser["rates"][sl, j][ok], "gain": s.logged[sl, j][ok]}
    if sensor == "ay":
        terms["roll"] = G * np.sin(ser["roll"][sl][ok])
    sig = signature(e, terms)
    if sig is None:
        return None
    f = _UNIT[sensor][1]
    out = {"term": sig["term"], "share": _r(sig["share"], 3), "shares": sig["shares"],
           "coefficient": _r(sig["coefficient"] * (f if sig["term"] == "offset" else 1.0), 5)}
    if sig["term"] == "lag":  # y(t) = y_model(t - tau): y - y_model = -tau dy/dt
        out["lag_s"] = _r(-sig["coefficient"], 4)
    if sig["term"] == "offset":  # an offset stays: the mean over the whole piece
        ok = s.enabled & ~s.fault_active
        out["piece_median"] = _r(float(np.median(s.measured[ok, j] - s.output.estimates[0, ok, i, j])) * f, 5)
    return out


def _fired(s, ser: dict, a: int, b: int, me) -> list:
    """Each residual set in ``[a, b)``: value against limit at its worst sample, signature, model error."""
    r = s.output.residuals
    margin = r.margin()
    half = int(round(SIGNATURE_HALF * float(1.0 / np.median(np.diff(s.t))))) if s.t.size > 1 else 0
    around = slice(max(0, a - half), min(s.t.size, b + half))
    out = []
    for name, (sensor, observer) in RESIDUALS.items():
        if not r.bits[name][0, a:b].any():
            continue
        k = a + int(np.nanargmax(margin[name][0, a:b]))
        unit, f = _UNIT[sensor]
        val = float(r.values[name][0, k])
        lim = float(r.limits[name][0, k]) if r.limits is not None else float(r.thresholds[sensor])
        item = {"residual": name, "sensor": sensor, "observer": observer, "time": _r(s.t[k], 3),
                "value": _r(val * f), "limit": _r(lim * f), "unit": unit, "ratio": _r(val / lim, 3),
                "signature": _signature_of(s, ser, name, around), "model_error": None}
        if me is not None:
            rms, tau, cov = me.lookup(sensor, abs(float(s.logged[k, 0])), float(s.speed[k]))
            rms, tau, cov = float(rms), float(tau), bool(cov)
            item["model_error"] = {"sigma": _r(rms * f, 5), "correlation_time": _r(tau, 4), "covered": cov,
                                   "sigmas": _r(val / rms, 2) if rms > 0 else None}
        out.append(item)
    return out


# ------------------------------------------------------------------ the rules (module docstring)
def _signatures(ep, kind: str) -> list:
    """The fired residuals whose signature is ``kind``."""
    return [f for f in ep["fired"] if (f.get("signature") or {}).get("term") == kind]


def _tyre_limit(ep):
    g, lin, up = ep["regime"], ep["regime"]["linear_limit_ay"], ep["regime"]["calibrated_up_to"]
    why = []
    if lin is not None and g["abs_ay_max"] >= lin:
        why.append(f"|a_y| reaches {g['abs_ay_max']:.2f} m/s^2, at or over the tyres' linear limit {lin:.2f} m/s^2 "
                   f"({g['abs_ay_of_friction']:.2f} of mu g): the tyre force falls below C alpha")
    if g.get("beyond_calibration"):
        why.append(f"|a_y| {g['abs_ay_max']:.2f} m/s^2 is beyond the {up:g} m/s^2 the model error was calibrated "
                   "up to: the calibration has not seen this regime")
    return (["tire_saturation", "cornering_stiffness_scale"], [], "; ".join(why)) if why else None


def _lag(ep):
    g = ep["regime"]
    lags = [f for f in _signatures(ep, "lag") if abs(f["signature"]["lag_s"]) <= TAU_PLAUSIBLE]
    if g["abs_steer_rate_max_deg_s"] < np.rad2deg(STEER_MOVING) or not lags:
        return None
    f = max(lags, key=lambda x: x["signature"]["share"])
    tau = f["signature"]["lag_s"]
    late = "later" if tau > 0 else "earlier"
    return (["steering_dead_time", "steering_lag", "tire_relaxation", "sensor_delay"], [],
            f"a steer transient (up to {g['abs_steer_rate_max_deg_s']:.1f} deg/s at the road wheel): "
            f"{f['signature']['share']:.0%} of {f['residual']} is the {f['sensor']} responding {1000 * abs(tau):.0f} "
            f"ms {late} than the model, the signature of a lag between steer and response (dead time, steering lag, tyre "
            "relaxation, sensor latency)")


def _offset(ep):
    fs = [f for f in _signatures(ep, "offset") if f["signature"].get("piece_median") is not None
          and f["signature"]["piece_median"] * f["signature"]["coefficient"] > 0
          and abs(f["signature"]["piece_median"]) >= OFFSET_SHARE * abs(f["signature"]["coefficient"])]
    if not fs:
        return None
    f = max(fs, key=lambda x: x["signature"]["share"])
    return (["steer_offset", "sensor_bias"], [],
            f"{f['signature']['share']:.0%} of {f['residual']} is a constant {f['signature']['coefficient']:+.3g} "
            f"{f['unit']} around the episode, {f['signature']['piece_median']:+.3g} {f['unit']} median over the "
            "piece: an offset (the steer's zero, a sensor's, or the road's bank or crown)")


def _straight(ep):
    g = ep["regime"]
    lateral = any(f["sensor"] in ("ay", "yaw_rate") for f in ep["fired"])
    if not lateral or g["abs_steer_max_deg"] >= np.rad2deg(STRAIGHT_STEER) or g["abs_ay_max"] >= STRAIGHT_AY:
        return None
    return (["steer_offset", "sensor_bias"], [],
            f"on the straight (|steer| under {g['abs_steer_max_deg']:.2f} deg, |a_y| under {g['abs_ay_max']:.2f} "
            "m/s^2) the model predicts no lateral response: an offset is left (the steer's zero, a sensor's, or the "
            "road's bank or crown)")


def _braking(ep):
    g = ep["regime"]
    if g["abs_ax_max"] < AX_HIGH:
        return None
    names = ["longitudinal_load_transfer"] + (["imu_misalignment"] if any(f["sensor"] == "ay" for f in ep["fired"])
                                              else [])
    return (names, [], f"|a_x| reaches {g['abs_ax_max']:.2f} m/s^2: braking or accelerating moves axle load, and "
                       "load-sensitive tyres change their cornering stiffness")


def _ay_roll(ep):
    fs = _signatures(ep, "roll")
    if not fs:
        return None
    f = max(fs, key=lambda x: x["signature"]["share"])
    return (["roll_gravity", "accel_height"], [],
            f"{f['signature']['share']:.0%} of {f['residual']} is gravity read through the roll angle (coefficient "
            f"{f['signature']['coefficient']:.2f} of g sin(phi), peak roll {ep['regime']['abs_roll_max_deg']:.2f} "
            "deg): a body-fixed accelerometer reads g sin(phi) and -z phi''")


def _gain(ep):
    fs = _signatures(ep, "gain")
    lin = ep["regime"]["linear_limit_ay"]
    if not fs or (lin is not None and ep["regime"]["abs_ay_max"] >= lin):
        return None  # beyond the linear range a gain error is the tyres' (tyre_limit)
    roll = [f for f in fs if f["sensor"] == "roll_rate"]
    lat = [f for f in fs if f["sensor"] != "roll_rate"]
    f = max(fs, key=lambda x: x["signature"]["share"])
    names = ["cornering_stiffness_scale", "steering_compliance"] if lat else []
    params = (["cornering_stiffness_front", "cornering_stiffness_rear"] if lat else []) \
        + (["roll_stiffness", "roll_damping"] if roll else [])
    return (names, params, f"{f['residual']} is {f['signature']['share']:.0%} proportional to the {f['sensor']} "
                           f"itself ({f['signature']['coefficient']:+.1%}) in the linear range: a steady-state "
                           "gain error (" + ("understeer gradient: the cornering stiffnesses" if lat else "")
            + (", " if lat and roll else "") + ("the roll stiffness and damping" if roll else "") + ")")


#: rule name -> function of an episode: None, or (explain candidates, fit parameters, reason)
RULES = {"tyre_limit": _tyre_limit, "lag": _lag, "offset": _offset, "straight": _straight, "braking": _braking,
         "ay_roll": _ay_roll, "gain": _gain}


def episode_pointer(ep: dict) -> dict:
    """What ``explain`` (and ``fit``) would check for an episode, by :data:`RULES` (module docstring).

    Parameters
    ----------
    ep : dict
        An episode with ``regime`` and ``fired`` (:func:`false_alarm_episodes`).

    Returns
    -------
    dict
        ``candidates`` (effects, in rule order; empty: the whole catalogue), ``params`` (vehicle
        parameters to re-fit), ``reasons`` (``rule``, ``candidates``, ``params``, ``reason``).
    """
    ep = {**ep, "pointer": {"reasons": []}}
    for name, rule in RULES.items():
        got = rule(ep)
        if got is not None:
            ep["pointer"]["reasons"].append({"rule": name, "candidates": got[0], "params": got[1], "reason": got[2]})
    reasons = ep["pointer"]["reasons"]
    return {"candidates": list(dict.fromkeys(c for x in reasons for c in x["candidates"])),
            "params": list(dict.fromkeys(p for x in reasons for p in x["params"])), "reasons": reasons}


def false_alarm_episodes(res, names=None, merge_gap: float = MERGE_GAP) -> list:
    """Every false-alarm episode of a :class:`~diagbench.diagnosis.logs.LogDiagnosis`, explained.

    Parameters
    ----------
    res : LogDiagnosis
    names : list of str, optional
        The logs' display names (default their file names).
    merge_gap : float
        Alarm runs closer than this are one episode [s].

    Returns
    -------
    list of dict
        In log and time order: ``log``, ``start``, ``end``, ``duration`` [s], ``samples``, ``decisions``,
        ``residuals``, ``peak_time``, ``worst`` (``residual``, ``ratio``), ``regime``, ``fired``,
        ``model_error`` (what the evidence rests on), ``pointer`` (:func:`episode_pointer`): the module
        docstring.
    """
    names = names or [Path(p).name for p in res.logs]
    rate = float(res.diagnosis.ecu_rate)
    ctx = _context(res.vehicle)
    me = ctx["model_error"]
    evidence = f"model_error: {me.source or 'calibrated'}" if me is not None else "no model_error: uncalibrated vehicle"
    out = []
    for s in res.segments:
        r = s.output.residuals
        eps = alarm_episodes((r.decision[0] != 0) & ~s.fault_active & s.enabled, rate, merge_gap)
        if not eps:
            continue
        ser = _series(s, rate)
        margin = np.max(np.stack([m[0] * b[0] for m, b in zip(r.margin().values(), r.bits.values())]), axis=0)
        for a, b in eps:
            k = a + int(np.nanargmax(margin[a:b]))
            w = slice(max(0, a - int(round(LEAD * rate))), b)
            ep = {"log": names[s.log], "start": _r(s.t[a], 3), "end": _r(s.t[b - 1], 3),
                  "duration": _r((b - a) / rate, 3), "samples": b - a,
                  "decisions": sorted({DECISIONS[d] for d in r.decision[0, a:b] if d}),
                  "peak_time": _r(s.t[k], 3), "regime": _regime(s, ser, k, w, ctx),
                  "fired": _fired(s, ser, a, b, me), "model_error": evidence}
            ep["residuals"] = [f["residual"] for f in ep["fired"]]
            worst = max(ep["fired"], key=lambda f: f["ratio"])
            ep["worst"] = {"residual": worst["residual"], "ratio": worst["ratio"]}
            ep["pointer"] = episode_pointer(ep)
            out.append(ep)
    return out
