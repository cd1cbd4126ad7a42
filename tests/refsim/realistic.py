"""Realistic logs of one real car: calibrate on one manoeuvre, diagnose another (no project code here).

What a test-track log adds to the clean logs of :mod:`.logs` (ISO 8855, SI):

* **The true car is not its datasheet.**  :func:`true_car` draws, seeded, a factor ``1 +/- u``
  with ``u`` in ``[0.10, 0.15]`` (sign drawn) for each of the axle cornering stiffnesses (the
  ``2 c F_z0`` the datasheet lists), ``izz``, ``ixx``, the CG position ``lf`` (wheelbase kept,
  ``lr = L - lf``), the roll stiffness and damping; the friction is drawn *above* the datasheet's
  :data:`NOMINAL_FRICTION` (1.15 -> 1.27-1.32: the limit manoeuvres must reach about 1.25 g).  The
  datasheet given to the project is ``linear_equivalent_yaml(nominal_car(car))``.
* **The road.**  A crown (cross slope 1-2 %, right side down: right-hand traffic drains to the
  verge) and a bank segment of 2-4 deg (sign drawn) with smooth transitions, along the distance
  driven: the bank angle ``theta`` (positive right side down, like roll) enters the car's lateral
  balance as ``-M g sin(theta)`` and its roll moment (:mod:`.model`).  On a straight, ``r = 0``,
  the tyres carry ``M g sin(theta)`` to the left, which an understeering car gets from a steer
  ``delta = K g sin(theta)`` (``K`` the understeer gradient) and the driver applies it
  (:func:`bank_steer`); the body-fixed accelerometer then reads the specific force
  ``f_y = a_y + g sin(theta) = g sin(theta)`` (specific force = acceleration minus gravity;
  gravity in the road frame is ``(0, -g sin(theta), -g cos(theta))``).  The roll gyro reads
  ``p + theta'`` (the road rolls the car with it in a bank transition).
* **Speed varies through every manoeuvre** (:func:`speed_profile`: jerk-limited phases of
  constant ``a_x``), with longitudinal load transfer in the tyres (``load_sensitive=True``: the
  stiffness moves from the rear axle to the front one under braking).
* **Sensors.**  The accelerometer is body-fixed (``roll_gravity=True``): in body axes
  ``f_y = cos(phi) (a_y + g sin(theta)) + sin(phi) g cos(theta)``.  Every IMU channel gets
  broadband vibration (:func:`imu_vibration`): unit-std band noise made at 1 kHz (a 10-40 Hz body
  band and a 60-150 Hz powertrain/road band, 30 % of the variance) picked every 10th sample
  (no anti-alias filter: the 60-150 Hz band folds into 0-40 Hz as a real 100 Hz IMU folds it),
  times the std ``k0 + k_ay |a_y| + k_v v`` (:data:`VIBRATION`; orders of magnitude of a
  body-mounted ESC cluster, not measured values); then white noise (:data:`logs.NOISE` "low"), a
  drawn bias (:data:`BIAS_MAX`) and the resolution of :mod:`.logs`.  The logged steer is the true
  road-wheel angle plus a zero offset of 0.3-0.6 deg (sign drawn), quantised at 0.1 deg of
  steering wheel.
* **Manoeuvres** (:data:`MANOEUVRES`), each log starting the way a real log starts:
  ``calibration``: random steer of 1-5 m/s^2 (scaled by the *datasheet* gain, as a driver steers)
  at 50-80 km/h with acceleration and braking, started mid-manoeuvre (3 s pre-roll faded in);
  ``swd``: the log starts in a steady 2 m/s^2 curve at 37 km/h, the curve ends, the car
  accelerates at 2 m/s^2 to 80 km/h on the straight (37 -> 56 km/h in the first 2.6 s), then a
  sine with dwell (0.7 Hz, 0.5-s dwell) scaled on the true car to a peak of 1.25 g, braking at
  3 m/s^2 from the dwell on; ``step``: the log starts mid lane change at 60 km/h, then a step steer
  to 1 g on the true car, trail-braking at 2 m/s^2 during the hold, then accelerating away.

Public API::

    realistic_pair(car="sedan", seed=0, tests=("swd", "step")) -> dict
    make_realistic_log(car, manoeuvre, seed=0, true=None, ...) -> dict of arrays (write_csv-ready)
    nominal_car(car), true_car(car, seed), speed_profile(t, v0, phases), bank_profile(s, road),
    bank_steer(car, theta), imu_vibration(ay, speed, rng, channel), MANOEUVRES, VIBRATION
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.signal import butter, sosfilt

from tests.refsim.logs import NOISE, RESOLUTION, SW_RESOLUTION, excitation_shape, write_csv
from tests.refsim.model import CARS, G, Inputs, Options, RefCar, Simulation, linear_equivalent_yaml

__all__ = ["NOMINAL_FRICTION", "DRAW", "PERTURBED", "VIBRATION", "BIAS_MAX", "MANOEUVRES", "nominal_car",
           "true_car", "speed_profile", "draw_road", "bank_profile", "bank_steer", "imu_vibration", "draw_sensors",
           "make_realistic_log", "realistic_pair", "write_csv", "linear_equivalent_yaml"]

NOMINAL_FRICTION = 1.15
DRAW = (0.10, 0.15)                 #: |relative error| of each true parameter against the datasheet
PERTURBED = ("axle_front", "axle_rear", "izz", "ixx", "lf", "roll_stiffness", "roll_damping", "friction")
#: vibration std per channel: k0 + k_ay |a_y| + k_v v (SI: m/s^2 or rad/s; per m/s^2; per m/s)
VIBRATION = {"ay": (0.02, 0.03, 0.002),
             "yaw_rate": (math.radians(0.05), math.radians(0.04), math.radians(0.005)),
             "roll_rate": (math.radians(0.08), math.radians(0.06), math.radians(0.008))}
BODY_BAND, HIGH_BAND, HIGH_SHARE = (10.0, 40.0), (60.0, 150.0), 0.3
FINE_RATE = 1000.0                  #: rate the vibration is made at [Hz]
BIAS_MAX = {"ay": 0.05, "yaw_rate": math.radians(0.1), "roll_rate": math.radians(0.1)}
OFFSET_RANGE = (math.radians(0.3), math.radians(0.6))   #: |steer zero offset|, road wheel
CROWN_RANGE = (0.01, 0.02)          #: cross slope (tan of the angle)
BANK_RANGE = (math.radians(2.0), math.radians(4.0))
GRID_DT = 0.001
MAX_STEER = 0.35                    #: road-wheel limit of a manoeuvre's amplitude [rad]
MAX_SLIP = math.radians(8.0)        #: a run with a larger body slip angle is a spin (see :func:`_scaled`)
KMH = 1 / 3.6


def nominal_car(car="sedan") -> RefCar:
    """The datasheet car: the refsim car with friction :data:`NOMINAL_FRICTION`."""
    car = CARS[car] if isinstance(car, str) else car
    return replace(car, friction=NOMINAL_FRICTION, name=car.name)


def true_car(car="sedan", seed: int = 0, draw: tuple = DRAW) -> tuple[RefCar, dict]:
    """The real car behind the datasheet: ``(RefCar, {parameter: true / datasheet})``.

    ``axle_front``/``axle_rear`` are the axle cornering stiffnesses at the true static loads
    relative to the datasheet's; ``lf`` moves the CG (wheelbase kept); friction only increases.
    """
    nom = nominal_car(car)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 11]))
    f = {}
    for name in PERTURBED:
        u = float(rng.uniform(*draw))
        sign = 1.0 if (name == "friction" or rng.random() < 0.5) else -1.0
        f[name] = 1.0 + sign * u
    L = nom.wheelbase
    lf = nom.lf * f["lf"]
    moved = replace(nom, lf=lf, lr=L - lf)
    (f0n, r0n), (f0t, r0t) = nom.static_loads, moved.static_loads
    true = replace(moved, name=nom.name + "_true", izz=nom.izz * f["izz"], ixx=nom.ixx * f["ixx"],
                   roll_stiffness=nom.roll_stiffness * f["roll_stiffness"],
                   roll_damping=nom.roll_damping * f["roll_damping"], friction=nom.friction * f["friction"],
                   c_front=nom.c_front * f["axle_front"] * f0n / f0t, c_rear=nom.c_rear * f["axle_rear"] * r0n / r0t)
    return true, f


def speed_profile(t: np.ndarray, v0: float, phases, jerk: float = 6.0) -> tuple[np.ndarray, np.ndarray]:
    """Speed and ``a_x`` on the uniform grid ``t``: jerk-limited phases of constant ``a_x``.

    ``phases``: ``(t_start, a_x, v_end)``; from ``t_start`` the car accelerates at ``a_x`` until
    its speed reaches ``v_end`` (``a_x`` ramped to zero at ``jerk`` so that it lands on it), then
    cruises until the next phase.
    """
    dt = t[1] - t[0]
    v, a = np.empty(len(t)), np.empty(len(t))
    vv, aa, k, target = float(v0), 0.0, -1, 0.0
    phases = sorted(phases)
    for i, ti in enumerate(t):
        while k + 1 < len(phases) and ti >= phases[k + 1][0]:
            k += 1
            target = phases[k][1]
        if target != 0.0:
            stop = 0.5 * aa * aa / jerk
            if (target > 0 and vv >= phases[k][2] - stop) or (target < 0 and vv <= phases[k][2] + stop):
                target = 0.0
        step = jerk * dt
        aa += min(max(target - aa, -step), step)
        v[i], a[i] = vv, aa
        vv += aa * dt
    return v, a


def draw_road(rng: np.random.Generator, length: float) -> dict:
    """Crown and one bank segment along ``length`` m of road (seeded)."""
    seg_len = float(rng.uniform(60.0, 150.0))
    start = float(rng.uniform(0.15, 0.6)) * max(length - seg_len, 1.0)
    angle = float(rng.uniform(*BANK_RANGE)) * (1.0 if rng.random() < 0.5 else -1.0)
    return {"crown": math.atan(float(rng.uniform(*CROWN_RANGE))),
            "segments": [{"start": start, "length": seg_len, "ramp": float(rng.uniform(20.0, 40.0)),
                          "angle": angle}]}


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def bank_profile(s: np.ndarray, road: dict) -> np.ndarray:
    """Bank angle [rad] at distances ``s`` [m]: the crown, and each segment's angle instead of it.

    A segment ramps (smoothstep over ``ramp`` m) from the crown to ``angle`` at ``start`` and back
    at ``start + length``.
    """
    s = np.asarray(s, float)
    theta = np.full_like(s, road["crown"])
    for g in road["segments"]:
        w = _smoothstep((s - g["start"]) / g["ramp"]) * (1 - _smoothstep((s - g["start"] - g["length"]) / g["ramp"]))
        theta = theta + w * (g["angle"] - road["crown"])
    return theta


def bank_steer(car: RefCar, theta) -> np.ndarray:
    """Road-wheel steer holding the car straight (``r = 0``) on a bank ``theta``: ``K g sin(theta)``.

    From the linear axle forces ``F_f = M g sin(theta) l_r / L = C_f (delta - beta)``,
    ``F_r = M g sin(theta) l_f / L = -C_r beta``.
    """
    return car.understeer_gradient * G * np.sin(theta)


def _band(rng, n, band, pad=4000):
    sos = butter(4, band, btype="bandpass", fs=FINE_RATE, output="sos")
    x = sosfilt(sos, rng.standard_normal(n + pad))[pad:]
    return x / x.std()


def imu_vibration(ay: np.ndarray, speed: np.ndarray, rng: np.random.Generator, channel: str,
                  alias: bool = True) -> np.ndarray:
    """Vibration on a 100-Hz channel: unit band noise sampled from 1 kHz, times ``k0 + k_ay |a_y| + k_v v``.

    ``alias=False`` leaves out the 60-150 Hz band (an IMU with an anti-alias filter).
    """
    n = len(ay)
    step = int(round(FINE_RATE / 100.0))
    unit = math.sqrt(1 - HIGH_SHARE) * _band(rng, n * step, BODY_BAND)
    high = _band(rng, n * step, HIGH_BAND)
    if alias:
        unit = unit + math.sqrt(HIGH_SHARE) * high
    unit = unit[::step]
    k0, k_ay, k_v = VIBRATION[channel]
    return (k0 + k_ay * np.abs(ay) + k_v * np.abs(speed)) * unit / (1.0 if alias else math.sqrt(1 - HIGH_SHARE))


# ----------------------------------------------------------------------------- manoeuvres
@dataclass
class Plan:
    """A manoeuvre on the input grid: steer ``amp * base + fixed`` (road wheel, true), speed, a_x."""

    name: str
    duration: float
    t_sim0: float         #: log time where the integration starts (before 0: the log starts in motion)
    grid: np.ndarray
    speed: np.ndarray
    ax: np.ndarray
    base: np.ndarray
    fixed: np.ndarray
    amp: float
    peak: float | None    #: |a_y| peak the amplitude is scaled to on the true car (None: amp as given)
    steady: bool          #: the integration starts in the steady state of its inputs
    window: tuple         #: the manoeuvre, log time [s]


def _grid(t_sim0, duration):
    n0 = int(round((1.0 - t_sim0) / GRID_DT))
    return (np.arange(n0 + int(round((duration + 1.0) / GRID_DT))) - n0) * GRID_DT


def _gain(car, v):
    """Linear steady a_y per road-wheel steer [m/s^2 per rad] at speed ``v``."""
    return v * v / (car.wheelbase + car.understeer_gradient * v * v)


def _swd_shape(tau, f=0.7, dwell=0.5):
    """NHTSA-like sine with dwell, peak 1: 3/4 of a 0.7-Hz sine, a dwell at -1, the last quarter."""
    T = 1.0 / f
    e = np.where((tau >= 0) & (tau < 0.75 * T), np.sin(2 * np.pi * f * tau), 0.0)
    e = np.where((tau >= 0.75 * T) & (tau < 0.75 * T + dwell), -1.0, e)
    return np.where((tau >= 0.75 * T + dwell) & (tau < T + dwell), np.sin(2 * np.pi * f * (tau - dwell)), e)


def plan_calibration(nom: RefCar, true: RefCar, rng) -> Plan:
    """Random steer of peak 4.5 m/s^2 by the datasheet gain, 50-80 km/h with acceleration and braking."""
    dur, t0 = 30.0, -3.0
    t = _grid(t0, dur)
    v, ax = speed_profile(t, 50 * KMH, [(3.0, 1.0, 80 * KMH), (14.0, -1.5, 55 * KMH), (22.0, 1.2, 72 * KMH)])
    tau = t - t0
    e = excitation_shape("random", tau, rng, float(tau[-1])) * _smoothstep(tau / 1.0)
    return Plan("calibration", dur, t0, t, v, ax, e / _gain(nom, v), np.zeros_like(t), 4.5, None, False, (0.0, dur))


def plan_slalom(nom: RefCar, true: RefCar, rng) -> Plan:
    """A calibration that reaches the limit: a 0.5-Hz slalom at 70 km/h whose peak grows to 0.9 g on the true car.

    The envelope rises from a quarter of the peak to the peak over 30 s (so every |a_y| band is driven), with a
    gentle acceleration and a braking phase; the log starts mid-manoeuvre.
    """
    dur, t0 = 40.0, -3.0
    t = _grid(t0, dur)
    v, ax = speed_profile(t, 62 * KMH, [(4.0, 1.0, 75 * KMH), (24.0, -1.5, 60 * KMH), (32.0, 1.0, 70 * KMH)])
    tau = t - t0
    f = float(rng.uniform(0.45, 0.55))
    env = 0.25 + 0.75 * np.clip((tau - 3.0) / 30.0, 0.0, 1.0)
    e = np.sin(2 * np.pi * f * tau) * env * _smoothstep(tau / 1.0)
    return Plan("slalom", dur, t0, t, v, ax, e / _gain(nom, v) * _gain(nom, 70 * KMH), np.zeros_like(t),
                0.9 * G / _gain(nom, 70 * KMH), 0.9 * G, False, (0.0, dur))


def plan_swd(nom: RefCar, true: RefCar, rng) -> Plan:
    """A curve at 37 km/h, the straight accelerating to 80 km/h, a sine with dwell to 1.25 g, braking."""
    dur, t0, t_swd = 20.0, -2.0, 10.0
    t = _grid(t0, dur)
    t_brake = t_swd + 0.75 / 0.7 + 0.25
    v, ax = speed_profile(t, 37 * KMH, [(2.0, 2.0, 80 * KMH), (t_brake, -3.0, 50 * KMH)])
    sign = 1.0 if rng.random() < 0.5 else -1.0
    turn = float(rng.uniform(1.5, 2.5)) / _gain(true, v[0]) * (1.0 if rng.random() < 0.5 else -1.0)
    fixed = turn * (1 - _smoothstep((t - 0.5) / 1.5))
    base = sign * _swd_shape(t - t_swd)
    return Plan("swd", dur, t0, t, v, ax, base, fixed, 1.25 * G / _gain(nom, 80 * KMH), 1.25 * G, True,
                (t_swd, t_swd + 2.5))


def plan_step(nom: RefCar, true: RefCar, rng) -> Plan:
    """Mid lane change at 60 km/h, a step steer to 1 g, trail-braking in the hold, accelerating away."""
    dur, t0 = 18.0, -4.0
    t = _grid(t0, dur)
    t_step = 6.0 + float(rng.uniform(0.0, 1.0))
    v, ax = speed_profile(t, 60 * KMH, [(t_step + 1.0, -2.0, 42 * KMH), (t_step + 3.6, 1.5, 70 * KMH)])
    lane = (t >= -1.5) & (t < 1.0)
    fixed = np.where(lane, 2.5 / _gain(nom, v) * np.sin(2 * np.pi * 0.4 * (t + 1.5)), 0.0)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    base = sign * _smoothstep((t - t_step) / 0.2) * (1 - _smoothstep((t - t_step - 3.0) / 0.4))
    return Plan("step", dur, t0, t, v, ax, base, fixed, G / _gain(nom, v[0]), G, False, (t_step, t_step + 3.4))


MANOEUVRES = {"calibration": plan_calibration, "slalom": plan_slalom, "swd": plan_swd, "step": plan_step}


# ----------------------------------------------------------------------------- simulation and sensors
def _simulate(true: RefCar, plan: Plan, steer: np.ndarray, bank: np.ndarray, t_log: np.ndarray):
    inputs = Inputs(float(plan.grid[0]), GRID_DT, steer, plan.speed, plan.ax, bank=bank)
    sim = Simulation(true, inputs, Options(load_sensitive=True))
    x0 = sim.steady_state(plan.t_sim0) if plan.steady else np.zeros(sim.n_states)
    sol = sim.integrate(plan.t_sim0, plan.duration + 0.05, x0)
    return sim.signals(t_log, sol.sol(t_log))


def _scaled(true: RefCar, plan: Plan, bank: np.ndarray, t_log: np.ndarray):
    """The true signals, the steer and the amplitude with ``|a_y|`` peaking at ``plan.peak`` in the window.

    Ratio steps up, then bisection between the last amplitude below the target and the first one
    above it or spinning the car (``|beta| > MAX_SLIP`` anywhere: a driver without ESC backs off;
    the speed is prescribed, so a spin would make no sense).  The result is the stable run whose
    peak is nearest the target from below (within 1 % above accepted).
    """
    extra = plan.fixed + bank_steer(true, bank)
    cap = MAX_STEER / max(np.max(np.abs(plan.base)), 1e-9)
    sel = (t_log >= plan.window[0]) & (t_log <= plan.window[1])
    amp, lo, hi, best = plan.amp, 0.0, None, None
    for _ in range(14 if plan.peak else 1):
        sig = _simulate(true, plan, amp * plan.base + extra, bank, t_log)
        if not plan.peak:
            return sig, amp * plan.base + extra, amp
        peak = float(np.max(np.abs(sig["ay"][sel])))
        stable = float(np.max(np.abs(np.arctan2(sig["vy"], sig["speed"])))) < MAX_SLIP
        if stable and peak < 1.01 * plan.peak and (best is None or peak > best[0]):
            best = (peak, amp, sig)
        if stable and abs(peak / plan.peak - 1) < 0.01:
            break
        if stable and peak < plan.peak:
            lo = amp
            if amp >= cap:
                break
        else:
            hi = amp
        if hi is None:
            amp = min(amp * (plan.peak / peak) ** 1.5, cap)
        elif (hi - lo) / hi < 0.005:
            break
        else:
            amp = 0.5 * (lo + hi) if lo > 0 else 0.7 * hi
    if best is None:
        raise RuntimeError(f"refsim: no stable {plan.name} found for {true.name}")
    return best[2], best[1] * plan.base + extra, best[1]


def _sensed(sig: dict, bank_rate: np.ndarray, roll_gravity: bool) -> dict:
    """What the body-fixed IMU's axes see before vibration, noise, bias, resolution (see the module notes)."""
    theta, phi = sig["bank"], sig["roll"]
    if roll_gravity:
        ay = np.cos(phi) * (sig["ay"] + G * np.sin(theta)) + np.sin(phi) * G * np.cos(theta)
    else:
        ay = sig["ay"] + G * np.sin(theta)
    return {"ay": ay, "yaw_rate": sig["yaw_rate"].copy(), "roll_rate": sig["roll_rate"] + bank_rate}


def draw_sensors(seed: int) -> dict:
    """One car's steer zero offset and IMU biases (the same in every log of the car)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 12]))
    off = float(rng.uniform(*OFFSET_RANGE)) * (1.0 if rng.random() < 0.5 else -1.0)
    return {"steer_offset": off, "bias": {ch: float(rng.uniform(-1, 1)) * b for ch, b in BIAS_MAX.items()}}


def make_realistic_log(car="sedan", manoeuvre: str = "calibration", seed: int = 0, true: RefCar | None = None,
                       sensors: dict | None = None, vibration: bool = True, roll_gravity: bool = True,
                       alias: bool = True, road: dict | None = None, dt: float = 0.01) -> dict:
    """One log of the true car (:data:`MANOEUVRES`), sensed as a body-mounted IMU and a steering sensor.

    Parameters
    ----------
    car : "sedan", "suv" or RefCar (the datasheet car)
    manoeuvre : "calibration", "swd" or "step"
    seed : seeds the manoeuvre, the road, the vibration and the noise (and the true car if ``true`` is None)
    true : the true car (default ``true_car(car, seed)[0]``)
    sensors : ``{"steer_offset": rad, "bias": {channel: SI}}`` (default :func:`draw_sensors` of ``seed``)
    vibration, roll_gravity, alias : the IMU's vibration, body-fixed gravity pick-up, 60-150 Hz band
    road : ``{"crown": rad, "segments": [...]}`` (default drawn; ``{"crown": 0, "segments": []}``: flat)

    Returns
    -------
    dict of (N,) arrays: ``time, speed, steer, ay, yaw_rate, roll_rate, roll`` as logged (SI), the truth
    ``true_*`` (``true_steer`` the road-wheel steer, ``true_ay`` kinematic ``v_y' + v_x r``,
    ``true_ax``, ``true_speed``, ``true_bank``, ``true_roll`` ...), ``vibration_*`` (each channel's
    vibration as added), and ``meta`` (a dict: the manoeuvre window, amplitude, peak, road, sensors).
    """
    nom = nominal_car(car)
    true = true_car(car, seed)[0] if true is None else true
    sensors = draw_sensors(seed) if sensors is None else sensors
    idx = list(MANOEUVRES).index(manoeuvre)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 21, idx]))
    plan = MANOEUVRES[manoeuvre](nom, true, rng)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (plan.speed[1:] + plan.speed[:-1])) * GRID_DT])
    road = draw_road(rng, float(dist[-1])) if road is None else road
    bank = bank_profile(dist, road)
    t = np.arange(int(round(plan.duration / dt))) * dt
    sig, steer_grid, amp = _scaled(true, plan, bank, t)
    sensed = _sensed(sig, np.interp(t, plan.grid, np.gradient(bank, GRID_DT)), roll_gravity)
    n = len(t)
    noise = NOISE["low"]
    out = {"time": t}
    for ch in ("ay", "yaw_rate", "roll_rate"):
        vib = imu_vibration(sig["ay"], sig["speed"], rng, ch, alias) if vibration else np.zeros(n)
        y = sensed[ch] + vib + sensors["bias"][ch] + noise[ch] * rng.standard_normal(n)
        out[ch] = np.round(y / RESOLUTION[ch]) * RESOLUTION[ch]
        out["vibration_" + ch] = vib
    roll = sig["roll"] + noise["roll"] * rng.standard_normal(n)
    out["roll"] = np.round(roll / RESOLUTION["roll"]) * RESOLUTION["roll"]
    speed = sig["speed"] + noise["speed"] * rng.standard_normal(n)
    out["speed"] = np.round(speed / RESOLUTION["speed"]) * RESOLUTION["speed"]
    res = SW_RESOLUTION / nom.steering_ratio
    out["steer"] = np.round((sig["steer"] + sensors["steer_offset"]) / res) * res
    out.update(true_steer=sig["steer"], true_delta_wheel=sig["delta_wheel"], true_ay=sig["ay"],
               true_sensed_ay=sensed["ay"], true_yaw_rate=sig["yaw_rate"], true_roll_rate=sig["roll_rate"],
               true_roll=sig["roll"], true_vy=sig["vy"], true_ax=sig["ax_profile"], true_speed=sig["speed"],
               true_bank=sig["bank"], true_fz=sig["fz"])
    win = plan.window
    sel = (t >= win[0]) & (t <= win[1])
    out["meta"] = {"manoeuvre": manoeuvre, "window": win, "amplitude": amp, "target_peak": plan.peak,
                   "peak_ay": float(np.max(np.abs(sig["ay"][sel]))), "road": road, "sensors": sensors,
                   "t_sim0": plan.t_sim0}
    return out


def realistic_pair(car: str = "sedan", seed: int = 0, tests=("swd", "step"), calibration: str = "calibration",
                   **kw) -> dict:
    """A car's datasheet file, its calibration log and its test logs, and the truth behind them.

    Returns
    -------
    dict: ``car``, ``seed``, ``datasheet_yaml`` (the nominal car's :func:`linear_equivalent_yaml`),
    ``nominal`` and ``true_car`` (RefCar), ``true_params`` (``factors``: true / datasheet per
    parameter, ``sensors``: steer offset and biases), ``calibration`` (a log) and ``tests``
    ({manoeuvre: log}); logs as :func:`make_realistic_log` (``kw`` passed on), ready for ``write_csv``.
    ``calibration`` names the calibration manoeuvre (``calibration``: 1-5 m/s^2; ``slalom``: to 0.9 g).
    """
    nom = nominal_car(car)
    true, factors = true_car(car, seed)
    sensors = draw_sensors(seed)
    cal = make_realistic_log(car, calibration, seed, true=true, sensors=sensors, **kw)
    logs = {m: make_realistic_log(car, m, seed, true=true, sensors=sensors, **kw) for m in tests}
    return {"car": car, "seed": int(seed), "datasheet_yaml": linear_equivalent_yaml(nom), "nominal": nom,
            "true_car": true, "true_params": {"factors": factors, "sensors": sensors},
            "calibration": cal, "tests": logs}
