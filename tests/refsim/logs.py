"""Test logs from the reference car: excitations, starts, hidden effects, sensors, CSV.

Conventions (ISO 8855, SI):

* ``steer`` in a log is the road-wheel angle the steering sensor reads: the
  steering-system input ``delta(t)`` (before dead time, lag and compliance), plus
  ``steer_offset.offset`` if that effect is hidden: ``steer_logged = delta_true + offset``
  (positive offset: the logged steer reads further left than the true steer).
* ``ay`` is the lateral acceleration of the reference point on the roll axis,
  ``v_y' + v_x r``, in the road-aligned (roll-compensated) frame: the nominal sensor
  reads no gravity; ``roll_gravity`` adds ``g sin(phi)``.
* ``imu_misalignment {yaw, pitch, roll}``: the sensor block's axes are the body
  axes rotated by ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (intrinsic z-y'-x'', ISO angles:
  yaw positive left/counter-clockwise seen from above, pitch positive nose down,
  roll positive right side down); a body vector ``v`` reads ``R^T v`` in the
  sensor.  The accelerometer sees the specific force ``f = (a_x, a_y, g)`` (z up;
  ``a_y`` after lever arm / height / roll-gravity effects), the gyro
  ``omega = (p, 0, r)``.  Small angles: ``a_y,meas ≈ a_y - yaw a_x + roll g``,
  ``r_meas ≈ r + pitch p``, ``p_meas ≈ p - pitch r`` (exact rotation used).
* ``sensor_delay``: ``y_meas(t) = y(t - latency)`` (positive = reports late).
* The logged ``roll`` is the true roll angle plus the roll mount angle (plus noise);
  it is not written to the CSV unless asked.

Sensor chain per channel: true -> location effects (lever arm, height, roll gravity)
-> mounting rotation -> latency -> bias -> white noise -> resolution.

Nonlinearity of the "none" log: the tanh tyre gives ``F/F_lin = tanh(x)/x`` per wheel, and the
inner/outer load transfer adds to it.  In a steady turn at ``a_y = 3 m/s^2`` (20 m/s) the axle force
falls short of the linear ``C alpha`` by 3.7 % front and rear (sedan; SUV 4.1 % front, 3.8 % rear),
and the yaw-rate gain is 1.4 % (SUV 1.5 %) below the linear formula (:func:`tyre_shortfall`,
asserted in the tests); at 0.5 m/s^2 the shortfall is below 0.3 %.  A random-steer log with
``ay_peak=3`` then differs from the linear-equivalent vehicle file by an RMS of about 0.02-0.04 m/s^2
in a_y (about 1 % of its spread), below the "low" sensor noise.

Speed profiles: constant ``speed`` (default the car's, 20 m/s) except "rest_fade" (from 3 m/s at
2 m/s^2, jerk-limited, up to ``speed``) and "braking" (from max(speed, 20) + 8 m/s: braking at
``brake_decel`` from 0.6 s before the log down to 8 m/s, then +2 m/s^2 back up, braking again ...).
The steer is scaled by ``1 / (a_y/delta)_steady(v)`` so the target a_y does not depend on the speed.

Starts: "step" (straight at constant speed, all states 0; the steer jumps at t = 0 to a value of
half the excitation's peak or more, so a_y(0) != 0 while r(0) = p(0) = 0); "mid" (3-6 s of the
manoeuvre simulated from straight running, faded in over 1 s, and cut where the steer moves fast
away from zero); "turn" (steady state, by root finding, at a constant steer giving 40 % of the peak
a_y, then the manoeuvre starts from a zero of the excitation); "rest_fade" (3 m/s, states 0, the
steer fades in over 8 s while the speed ramps up); "braking" (as "mid", braking through the log).
Excitations (peak 1 before scaling): "random" (40 sines 0.1-1.5 Hz, seeded phases and
amplitudes), "sweep" (linear chirp 0.2-2 Hz over the log), "steps" (2.5-s holds, 0.2-s ramps,
both signs, seeded amplitudes), "dwell" (NHTSA-like 0.7 Hz sine with a 0.5-s dwell every 5 s,
alternating sign).
"""
from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from tests.refsim.model import CARS, G, Inputs, Options, RefCar, Simulation, linear_gains, steady_state

__all__ = ["EXCITATIONS", "STARTS", "HIDDEN", "NOISE", "make_log", "write_csv", "tyre_shortfall",
           "true_car_options", "excitation_shape"]

EXCITATIONS = ("random", "sweep", "steps", "dwell")
STARTS = ("step", "mid", "turn", "rest_fade", "braking")
#: hidden effect -> its parameters (defaults used when a parameter is not given)
HIDDEN = {
    "steering_dead_time": {"dead_time": 0.05},
    "steering_lag": {"time_constant": 0.05},
    "tire_saturation": {"friction": 0.8},
    "tire_relaxation": {"relaxation_length": 0.5},
    "accel_lever_arm": {"x": 0.0},
    "roll_gravity": {},
    "accel_height": {"z": 0.0},
    "sensor_bias": {"ay": 0.0, "yaw_rate": 0.0, "roll_rate": 0.0},
    "sensor_delay": {"ay": 0.0, "yaw_rate": 0.0, "roll_rate": 0.0},
    "steering_compliance": {"compliance": 2e-6},
    "cornering_stiffness_scale": {"scale": 1.0},
    "steer_offset": {"offset": 0.0},
    "imu_misalignment": {"yaw": 0.0, "pitch": 0.0, "roll": 0.0},
    "longitudinal_load_transfer": {},
}
#: white-noise standard deviations, SI
NOISE = {
    "none": {"ay": 0.0, "yaw_rate": 0.0, "roll_rate": 0.0, "roll": 0.0, "speed": 0.0},
    "low": {"ay": 0.05, "yaw_rate": math.radians(0.15), "roll_rate": math.radians(0.15),
            "roll": math.radians(0.05), "speed": 0.02},
}
NOISE["high"] = {k: 3.0 * v for k, v in NOISE["low"].items()}
#: quantisation (not applied for noise="none"); steer: 0.1 deg at the steering wheel
RESOLUTION = {"ay": 0.01, "yaw_rate": math.radians(0.03), "roll_rate": math.radians(0.03),
              "roll": math.radians(0.01), "speed": 0.01}
SW_RESOLUTION = math.radians(0.1)

GRID_DT = 0.001    #: input grid [s]
PRE_ROLL = 3.0     #: simulated before a "mid"/"braking" log [s]
FADE = 1.0         #: fade-in of the excitation at the start of a pre-roll [s]
TURN_SHARE = 0.4   #: share of the steady turn in the peak of a "turn" log
MAX_STEER = 0.6    #: road-wheel angle limit of the input [rad]
MARGIN = 1.0       #: inputs defined this long beyond the log on both sides [s]


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def excitation_shape(excitation: str, tau: np.ndarray, rng: np.random.Generator, span: float) -> np.ndarray:
    """Steer shape of peak about 1 over ``tau`` in [0, span] [s] (seeded)."""
    tau = np.asarray(tau, float)
    if excitation == "random":
        n = 40
        f = rng.uniform(0.1, 1.5, n)
        ph = rng.uniform(0.0, 2 * np.pi, n)
        a = rng.uniform(0.5, 1.0, n)
        e = (a[:, None] * np.sin(2 * np.pi * f[:, None] * tau[None, :] + ph[:, None])).sum(axis=0)
    elif excitation == "sweep":
        f0, f1 = 0.2, 2.0
        e = np.sin(2 * np.pi * (f0 * tau + (f1 - f0) / (2 * span) * tau ** 2))
    elif excitation == "steps":
        hold, ramp = 2.5, 0.2
        n = int(span / hold) + 3
        amps = rng.uniform(0.5, 1.0, n)
        levels = np.zeros(n)
        signs = (0.0, 1.0, 0.0, -1.0, 0.0, 1.0, -1.0, 0.0, -1.0, 1.0)
        for k in range(n):
            levels[k] = signs[k % len(signs)] * amps[k]
        levels[0] = 0.0
        e = np.zeros_like(tau)
        for k in range(1, n):
            e = e + (levels[k] - levels[k - 1]) * _smoothstep((tau - k * hold) / ramp)
    elif excitation == "dwell":
        f, dwell, cycle = 0.7, 0.5, 5.0
        e = np.zeros_like(tau)
        T = 1.0 / f
        for k in range(int(span / cycle) + 2):
            t0 = k * cycle + 1.0
            sgn = 1.0 if k % 2 == 0 else -1.0
            amp = (1.0, 0.9, 0.8, 0.95)[k % 4]
            u = tau - t0
            part = np.where((u >= 0) & (u < 0.75 * T), np.sin(2 * np.pi * f * u), 0.0)
            part = np.where((u >= 0.75 * T) & (u < 0.75 * T + dwell), -1.0, part)
            u2 = u - dwell
            part = np.where((u >= 0.75 * T + dwell) & (u2 < T), np.sin(2 * np.pi * f * u2), part)
            e = e + sgn * amp * part
    else:
        raise ValueError(f"refsim: unknown excitation {excitation!r}; one of {EXCITATIONS}")
    peak = np.max(np.abs(e[(tau >= 0) & (tau <= span)])) if np.any((tau >= 0) & (tau <= span)) else 1.0
    return e / peak


def _speed_profile(start: str, t: np.ndarray, v_nom: float, brake_decel: float):
    """Speed and a_x on the grid ``t`` for a start."""
    n = len(t)
    if start == "rest_fade":
        v0, acc, jerk = 3.0, 2.0, 8.0
    elif start == "braking":
        v0, acc, jerk = max(v_nom, 20.0) + 8.0, brake_decel, 10.0
    else:
        return np.full(n, float(v_nom)), np.zeros(n)
    dt = t[1] - t[0]
    v = np.empty(n)
    a = np.empty(n)
    vv, aa = v0, 0.0
    v_lo = 8.0
    mode = "cruise"
    for i in range(n):
        ti = t[i]
        stop = 0.5 * aa * aa / jerk  # speed change while a_x ramps to zero
        if start == "rest_fade":
            if mode == "cruise" and ti >= 0.0:
                mode = "accel"
            if mode == "accel" and vv >= v_nom - stop:
                mode = "done"
            target = acc if mode == "accel" else 0.0
        else:
            if mode == "cruise" and ti >= -0.6:
                mode = "brake"
            elif mode == "brake" and vv <= v_lo + stop:
                mode = "accel"
            elif mode == "accel" and vv >= v0 - stop:
                mode = "brake"
            target = {"cruise": 0.0, "brake": -acc, "accel": 2.0}[mode]
        step = jerk * dt
        aa = aa + min(max(target - aa, -step), step)
        v[i], a[i] = vv, aa
        vv = vv + aa * dt
    return v, a


def _build(car: RefCar, excitation: str, start: str, amp: float, duration: float, seed: int,
           speed: float | None, brake_decel: float, margin: float = MARGIN):
    """Inputs on a grid, the integration start time and whether it starts in steady state."""
    if start not in STARTS:
        raise ValueError(f"refsim: unknown start {start!r}; one of {STARTS}")
    v_nom = car.default_speed if speed is None else float(speed)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 1]))
    pre = PRE_ROLL if start in ("mid", "braking") else 0.0
    span = duration + pre + 2 * margin + 10.0
    tau_fine = np.arange(0.0, span, GRID_DT)
    e_fine = excitation_shape(excitation, tau_fine, rng, span)
    # time offset tau = t + shift
    if start == "step":
        shift = float(tau_fine[np.argmax(np.abs(e_fine) >= 0.5)])
    elif start == "turn":
        if excitation == "random":
            k = np.nonzero(np.diff(np.signbit(e_fine)))[0]
            shift = float(tau_fine[k[0] + 1]) if len(k) else 0.0
        else:
            shift = 0.0
    elif start in ("mid", "braking"):
        # cut inside the manoeuvre: where the steer moves fast while away from zero (every state moving)
        sel = (tau_fine >= PRE_ROLL) & (tau_fine <= PRE_ROLL + 6.0)
        score = np.abs(np.gradient(e_fine, GRID_DT)) * np.minimum(np.abs(e_fine), 0.5)
        shift = float(tau_fine[sel][np.argmax(score[sel])])
    else:
        shift = 0.0
    t0_int = -shift if start in ("mid", "braking") else 0.0
    n_pre = int(math.ceil((margin - t0_int) / GRID_DT))  # grid index of t = 0 (exact)
    t_grid = (np.arange(n_pre + int(math.ceil((duration + margin) / GRID_DT))) - n_pre) * GRID_DT
    after = np.arange(len(t_grid)) >= n_pre
    v, ax = _speed_profile(start, t_grid, v_nom, brake_decel)
    tau = t_grid + shift
    e = np.interp(tau, tau_fine, e_fine)
    if start == "step":
        s = np.where(after, e, 0.0)
    elif start == "turn":
        s = np.where(after, TURN_SHARE + (1 - TURN_SHARE) * e, TURN_SHARE)
    elif start in ("mid", "braking"):
        s = np.where(tau >= 0.0, e * _smoothstep(tau / FADE), 0.0)
    else:  # rest_fade
        s = e * _smoothstep(t_grid / min(8.0, duration / 3.0))
    L, K = car.wheelbase, car.understeer_gradient
    ay_per_steer = v * v / (L + K * v * v)
    steer = np.clip(amp * s / ay_per_steer, -MAX_STEER, MAX_STEER)
    jump = 0.0 if start == "step" else -math.inf
    inputs = Inputs(-n_pre * GRID_DT, GRID_DT, steer, v, ax, jump=jump, before=0.0)
    return inputs, t0_int, start == "turn"


def true_car_options(car: RefCar, hidden: dict | None) -> tuple[RefCar, Options, dict]:
    """Split ``hidden`` into the true car's options and the sensor effects (validated, defaults filled)."""
    hidden = dict(hidden or {})
    full = {}
    for name, params in hidden.items():
        if name not in HIDDEN:
            raise ValueError(f"refsim: unknown hidden effect {name!r}; one of {sorted(HIDDEN)}")
        params = dict(params or {})
        bad = set(params) - set(HIDDEN[name])
        if bad:
            raise ValueError(f"refsim: {name} has no parameter(s) {sorted(bad)}; it has {sorted(HIDDEN[name])}")
        full[name] = {**HIDDEN[name], **{k: float(v) for k, v in params.items()}}
    kw = {}
    if "steering_dead_time" in full:
        kw["dead_time"] = full["steering_dead_time"]["dead_time"]
    if "steering_lag" in full:
        kw["lag"] = full["steering_lag"]["time_constant"]
    if "steering_compliance" in full:
        kw["compliance"] = full["steering_compliance"]["compliance"]
    if "tire_relaxation" in full:
        kw["relaxation"] = full["tire_relaxation"]["relaxation_length"]
    if "cornering_stiffness_scale" in full:
        kw["stiffness_scale"] = full["cornering_stiffness_scale"]["scale"]
    if "tire_saturation" in full:
        kw["friction"] = full["tire_saturation"]["friction"]
    if "longitudinal_load_transfer" in full:
        kw["load_sensitive"] = True
    return car, Options(**kw), full


def _run(car, inputs, t0_int, steady, opts, t_end, rtol=1e-6, max_step=0.05):
    sim = Simulation(car, inputs, opts)
    # a steer step seen early by the tyres (negative dead time): start where they see it
    if math.isfinite(inputs.jump):
        t0_int = min(t0_int, inputs.jump + opts.dead_time)
    x0 = sim.steady_state(t0_int) if steady else np.zeros(sim.n_states)
    sol = sim.integrate(t0_int, t_end, x0, rtol=rtol, max_step=max_step)

    def states(t):
        t = np.asarray(t, float)
        X = sol.sol(np.clip(t, t0_int, t_end))
        before = t < t0_int  # before the integration: the car holds its initial (steady) state
        if np.any(before):
            X[:, before] = x0[:, None]
        return X

    def signals(t):
        return sim.signals(np.asarray(t, float), states(t))

    return sim, signals


@lru_cache(maxsize=256)
def _amplitude(car, excitation, start, duration, dt, seed, ay_peak, speed, brake_decel):
    """Lateral-acceleration scale [m/s^2] of the steer so that the nominal car peaks at ``ay_peak``."""
    amp = float(ay_peak)
    t = np.arange(int(round(duration / dt))) * dt
    for _ in range(6):
        inputs, t0_int, steady = _build(car, excitation, start, amp, duration, seed, speed, brake_decel)
        _, signals = _run(car, inputs, t0_int, steady, Options(), duration + 0.05, rtol=1e-4, max_step=0.05)
        peak = float(np.max(np.abs(signals(t)["ay"])))
        ratio = ay_peak / peak
        amp *= min(max(ratio, 0.33), 3.0)
        if abs(ratio - 1.0) < 0.03:  # the last correction leaves ~ the nonlinearity of 3 % of amplitude
            break
    return amp


def _rotation(yaw, pitch, roll):
    cz, sz = math.cos(yaw), math.sin(yaw)
    cy, sy = math.cos(pitch), math.sin(pitch)
    cx, sx = math.cos(roll), math.sin(roll)
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
    Ry = np.array([[cy, 0, sy], [0, 1.0, 0], [-sy, 0, cy]])
    Rx = np.array([[1.0, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return Rz @ Ry @ Rx


def _sensed(sig: dict, full: dict) -> dict:
    """Channels before latency, bias, noise: location effects and mounting rotation."""
    ay = sig["ay"].copy()
    if "accel_lever_arm" in full:
        ay = ay + full["accel_lever_arm"]["x"] * sig["yaw_acc"]
    if "accel_height" in full:
        ay = ay - full["accel_height"]["z"] * sig["roll_acc"]
    if "roll_gravity" in full:
        ay = ay + G * np.sin(sig["roll"])
    r, p, roll = sig["yaw_rate"].copy(), sig["roll_rate"].copy(), sig["roll"].copy()
    if "imu_misalignment" in full:
        m = full["imu_misalignment"]
        RT = _rotation(m["yaw"], m["pitch"], m["roll"]).T
        f = np.stack([sig["ax"], ay, np.full_like(ay, G)])
        w = np.stack([p, np.zeros_like(p), r])
        fs, ws = RT @ f, RT @ w
        ay, p, r = fs[1], ws[0], ws[2]
        roll = roll + m["roll"]
    return {"ay": ay, "yaw_rate": r, "roll_rate": p, "roll": roll}


def make_log(car="sedan", excitation: str = "random", start: str = "step", hidden: dict | None = None,
             duration: float = 30.0, dt: float = 0.01, noise: str = "low", seed: int = 0,
             ay_peak: float = 3.0, speed: float | None = None, brake_decel: float = 4.0) -> dict:
    """A log of the reference car with hidden effects.

    Parameters
    ----------
    car : "sedan", "suv" or RefCar
    excitation : one of :data:`EXCITATIONS`
    start : one of :data:`STARTS`
    hidden : {effect: {param: value}} (:data:`HIDDEN`), or None / {} for none
    duration, dt : log length and sample time [s]
    noise : "none" (no noise, no quantisation), "low" or "high" (3x)
    seed : seeds the excitation and the noise
    ay_peak : peak |a_y| [m/s^2] the *nominal* car (no hidden effect) reaches with this steer
    speed : nominal speed [m/s] (default the car's; "braking" starts 8 m/s above, at least 28)
    brake_decel : deceleration of a "braking" start [m/s^2]

    Returns
    -------
    dict of (N,) arrays: ``time, speed, steer, ay, yaw_rate, roll_rate, roll`` (what the sensors
    read, SI) and the truth ``true_*`` (``true_steer`` the steering input, ``true_steer_tyre``
    what the tyres see before compliance, ``true_delta_wheel``, ``true_ay``, ``true_yaw_rate``,
    ``true_roll_rate``, ``true_roll``, ``true_vy``, ``true_ax``, ``true_yaw_acc``,
    ``true_roll_acc``, ``true_speed_dot``).
    """
    car = CARS[car] if isinstance(car, str) else car
    if noise not in NOISE:
        raise ValueError(f"refsim: noise must be one of {sorted(NOISE)}, got {noise!r}")
    car, opts, full = true_car_options(car, hidden)
    amp = _amplitude(car, excitation, start, float(duration), float(dt), int(seed), float(ay_peak),
                     None if speed is None else float(speed), float(brake_decel))
    inputs, t0_int, steady = _build(car, excitation, start, amp, duration, seed, speed, brake_decel)
    delays = full.get("sensor_delay", {"ay": 0.0, "yaw_rate": 0.0, "roll_rate": 0.0})
    t_end = duration + max(0.0, -min(delays.values())) + 0.05
    sim, signals = _run(car, inputs, t0_int, steady, opts, t_end)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    sig = signals(t)
    sensed = _sensed(sig, full)
    meas = {}
    for ch in ("ay", "yaw_rate", "roll_rate"):
        lat = delays[ch]
        meas[ch] = sensed[ch] if abs(lat) < 1e-12 else _sensed(signals(t - lat), full)[ch]
    meas["roll"] = sensed["roll"]
    bias = full.get("sensor_bias", {})
    for ch in ("ay", "yaw_rate", "roll_rate"):
        meas[ch] = meas[ch] + bias.get(ch, 0.0)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 2]))
    sd = NOISE[noise]
    out = {"time": t, "speed": sig["speed"] + sd["speed"] * rng.standard_normal(n)}
    steer = sig["steer"] + full.get("steer_offset", {}).get("offset", 0.0)
    for ch in ("ay", "yaw_rate", "roll_rate", "roll"):
        meas[ch] = meas[ch] + sd[ch] * rng.standard_normal(n)
    if noise != "none":
        res_steer = SW_RESOLUTION / car.steering_ratio
        steer = np.round(steer / res_steer) * res_steer
        out["speed"] = np.round(out["speed"] / RESOLUTION["speed"]) * RESOLUTION["speed"]
        for ch in ("ay", "yaw_rate", "roll_rate", "roll"):
            meas[ch] = np.round(meas[ch] / RESOLUTION[ch]) * RESOLUTION[ch]
    out["steer"] = steer
    out.update(meas)
    out.update(true_steer=sig["steer"], true_steer_tyre=sig["steer_tyre_in"], true_delta_wheel=sig["delta_wheel"],
               true_ay=sig["ay"], true_yaw_rate=sig["yaw_rate"], true_roll_rate=sig["roll_rate"],
               true_roll=sig["roll"], true_vy=sig["vy"], true_ax=sig["ax"], true_speed=sig["speed"],
               true_speed_dot=sig["ax_profile"], true_yaw_acc=sig["yaw_acc"], true_roll_acc=sig["roll_acc"])
    return out


def write_csv(log: dict, path, comment: str | None = None, include_roll: bool = False) -> Path:
    """Write ``time,speed,steer,ay,yaw_rate,roll_rate[,roll]`` (SI) with an optional ``# comment`` first line."""
    path = Path(path)
    cols = ["time", "speed", "steer", "ay", "yaw_rate", "roll_rate"] + (["roll"] if include_roll else [])
    data = np.column_stack([np.asarray(log[c], float) for c in cols])
    with path.open("w") as fh:
        if comment:
            fh.write("# " + comment.replace("\n", " ") + "\n")
        fh.write(",".join(cols) + "\n")
        for row in data:
            fh.write(",".join(f"{v:.10g}" for v in row) + "\n")
    return path


def tyre_shortfall(car="sedan", ay: float = 3.0, speed: float | None = None) -> dict:
    """Steady turn of the nominal car at ``ay``: axle force shortfall vs linear ``C alpha`` [fraction].

    Returns ``front``, ``rear`` (1 - F / (C alpha) per axle, summed over its wheels) and ``yaw_gain``
    (steady r/delta relative to the linear formula, minus 1).
    """
    car = CARS[car] if isinstance(car, str) else car
    v = car.default_speed if speed is None else float(speed)
    g = linear_gains(car, v)
    delta = ay / g["ay_per_steer"]
    for _ in range(20):
        s = steady_state(car, delta, v)
        if abs(s["ay"] / ay - 1) < 1e-6:
            break
        delta *= ay / s["ay"]
    fy, lin = s["fy"], s["c_alpha"] * s["slip"]
    return {"front": float(1 - fy[:2].sum() / lin[:2].sum()), "rear": float(1 - fy[2:].sum() / lin[2:].sum()),
            "yaw_gain": float(s["yaw_rate"] / delta / g["yaw_rate_per_steer"] - 1), "steer": float(delta)}
