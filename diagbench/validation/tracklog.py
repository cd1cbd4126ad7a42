"""Realistic synthetic test-track logs: what a logger writes, not what a simulator writes.

:func:`make_track_log` drives the *nonlinear* plant (Magic Formula tyres plus ``hidden``
effects the vehicle file lacks) through :func:`~vehicle_models.response.simulate_models`,
then does what a real log does: a cut lead-in (the log may start mid-turn), late sensors
(:class:`~vehicle_models.lti.DeadTime`), a steer held at the CAN rate, noise and CAN
resolution, error codes, spikes, braking out of the manoeuvre, a stray sample after a gap.
:class:`TrackLog` keeps the truth; :meth:`TrackLog.write` writes a CSV with unit headers or
a Racelogic ``.vbo`` file (and a mapping YAML, possibly wrong).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from diagbench.core.errors import ConfigError, closest
from diagbench.core.signals import G
from vehicle_models.effects import effects_of, validate_effects
from vehicle_models.linear import steady_state_yaw_gain
from vehicle_models.lti import DeadTime
from vehicle_models.params import load_vehicle
from vehicle_models.response import OUT, simulate_models

from diagbench.validation.synth import DEFAULT_NOISE, band_limited_steer, slow_speed, steer_for_peak_ay

__all__ = ["TrackLog", "make_track_log", "make_track_day", "MANEUVERS", "MAPPING_ERRORS", "ERROR_CODE"]

MANEUVERS = ("random_steer", "step_steer", "sine_sweep")
MAPPING_ERRORS = ("deg_rad_mixup",)
ERROR_CODE = 27900.0  #: a logger's error code, written in the steer column's file unit [deg]
LEAD_IN = 4.0  #: simulated before the log starts and cut [s]
#: default speed per manoeuvre [m/s]: a number is constant, (lo, hi) varies slowly (one period per log)
DEFAULT_SPEED = {"random_steer": (30 / 3.6, 70 / 3.6), "step_steer": 80 / 3.6, "sine_sweep": 60 / 3.6}
#: default peak |a_y| of the *linear* model for the steer [m/s^2] (the step steer: the step alone)
DEFAULT_PEAK_AY = {"random_steer": 4.0, "step_steer": 1.3 * G, "sine_sweep": 3.0}
GENTLE_AY, TURN_AY = 1.0, 2.0  #: |a_y| of the driving around a step steer, of a start-in-turn [m/s^2]
BAND, SWEEP = (0.2, 1.5), (0.2, 2.0)  #: random steer band, sine sweep frequencies [Hz]
STEER_RATE = np.deg2rad(400.0)  #: steering-wheel rate of the step steer [rad/s]
BRAKE_DECEL, BRAKE_TO = 4.0, 5.0  #: braking [m/s^2] down to this speed [m/s]
SPEED_NOISE, WHEEL_RESOLUTION = 0.03, np.deg2rad(0.1)  #: GPS speed noise [m/s]; CAN steering-wheel resolution [rad]
_VBO_HEAD = ("File created on 14/03/2026 at 10:00:00||[header]|satellites|time|latitude|longitude|velocity kmh|heading|"
             "height|vertical velocity kmh|Yaw_Rate|Lat_Acc|Roll_Rate|Steering_Angle||[channel units]|deg/s|g|deg/s|"
             "deg||[comments]|VBOX 3i Dual Antenna (c) Racelogic|Log Rate (Hz) : {rate:.2f}||[column names]|sats time"
             " lat long velocity heading height vert-vel Yaw_Rate Lat_Acc Roll_Rate Steering_Angle||[data]")
_ARGS = ("steer", "speed", "ay", "yaw_rate", "roll_rate")


@dataclass
class TrackLog:
    """A synthetic test-track log and the truth behind it (SI, ISO 8855).

    Parameters
    ----------
    time : ndarray (N,)
        Log time [s] from 0 (the stray sample, if any, is the last).
    signals : dict
        What the logger recorded, ``speed, steer, ay, yaw_rate, roll_rate`` -> (N,): delayed,
        held, noisy, with error codes and spikes (``steer``: road-wheel angle).
    clean : dict
        The truth at the sample times (no delay, hold, noise or glitch; hidden sensor effects
        included); the stray sample repeats the last one.
    vehicle, maneuver : str
        The vehicle's name; one of :data:`MANEUVERS`.
    rate, seed : float, int
        Log rate [Hz]; seed of every random draw.
    hidden, effects : dict
        Effects the truth has and the vehicle file lacks; every effect of the truth (the
        vehicle's own, ``tire_saturation`` and ``hidden``), name -> params (SI).
    delays : dict
        Channel -> how much later it reports than the truth [s].
    held_hz, held_updates : float or None, int ndarray
        Update rate of the sample-and-hold steer [Hz]; samples where it took a new value.
    error_index : int ndarray
        Samples whose steer is :data:`ERROR_CODE` deg in the file (held: whole updates).
    spike_index : dict
        ``ay`` / ``yaw_rate`` -> int ndarray of the spiked samples.
    stray_time, stray_gap : float or None
        Time of the stray last sample and its distance from the sample before [s].
    start_in_turn, turn_steer : bool, float
        The log starts in a steady turn of this road-wheel angle [rad].
    brake_from : float or None
        When the car starts braking [s].
    steering_wheel, ratio : bool, float
        The file carries the steering-wheel angle (``steer * ratio``); the steering ratio.
    noise : dict
        White-noise standard deviations used (SI).
    t0 : float
        Time of day of the first sample [s since midnight] (VBOX time).
    """

    time: np.ndarray
    signals: dict
    clean: dict
    vehicle: str
    maneuver: str
    rate: float
    seed: int
    hidden: dict
    effects: dict
    delays: dict
    held_hz: float | None
    held_updates: np.ndarray
    error_index: np.ndarray
    spike_index: dict
    stray_time: float | None
    stray_gap: float | None
    start_in_turn: bool
    turn_steer: float
    brake_from: float | None
    steering_wheel: bool
    ratio: float
    noise: dict
    t0: float

    def write(self, path, fmt: str | None = None, mapping_error: str | None = None) -> tuple:
        """Write the log as a logger would, and the mapping YAML it needs.

        Parameters
        ----------
        path : str or Path
            Data file (overwritten).
        fmt : {"csv", "vbo"}, optional
            Default from the suffix.  CSV: unit headers (``speed [km/h]``, ``steer [deg]`` or
            ``steering_wheel [deg]``, ``ay [m/s^2]``, rates in deg/s).  VBO: VBOX 3i (UTC time,
            km/h, yaw rate SAE sign, a_y in g, CAN steering angle in deg).
        mapping_error : {"deg_rad_mixup"}, optional
            Write a mapping that declares the steer column in rad (the file is in deg).

        Returns
        -------
        (Path, Path or None)
            The data file and the mapping ``path.with_suffix(".yaml")`` (CSV: only with an error).
        """
        path = Path(path)
        fmt = fmt or ("vbo" if path.suffix.lower() == ".vbo" else "csv")
        if fmt not in ("csv", "vbo"):
            raise ConfigError(f"fmt: expected 'csv' or 'vbo', got {fmt!r}{closest(str(fmt), ('csv', 'vbo'))}")
        if mapping_error is not None and mapping_error not in MAPPING_ERRORS:
            raise ConfigError(f"mapping_error: unknown {mapping_error!r}{closest(str(mapping_error), MAPPING_ERRORS)}")
        s, st = self.signals, np.rad2deg(self.signals["steer"]) * (self.ratio if self.steering_wheel else 1.0)
        st[self.error_index] = ERROR_CODE
        name, unit = "steering_wheel" if self.steering_wheel else "steer", "rad" if mapping_error else "deg"
        mapping = {"columns": {name: {"column": name, "unit": unit}}}
        if fmt == "csv":
            cols = [("time [s]", self.time, "{:.3f}"), ("speed [km/h]", s["speed"] * 3.6, "{:.3f}"),
                    (f"{name} [deg]", st, "{:.1f}" if self.steering_wheel else "{:.5f}"),
                    ("ay [m/s^2]", s["ay"], "{:.4f}"), ("yaw_rate [deg/s]", np.rad2deg(s["yaw_rate"]), "{:.4f}"),
                    ("roll_rate [deg/s]", np.rad2deg(s["roll_rate"]), "{:.4f}")]
            lines = [",".join(c[0] for c in cols)]
            lines += [",".join(f.format(x) for (_, _, f), x in zip(cols, row)) for row in zip(*(c[1] for c in cols))]
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        else:
            self._write_vbo(path, st)
            mapping = {"format": "vbo", "time": {"column": "time", "unit": "hhmmss"}, "columns": {
                "speed": {"column": "velocity", "unit": "km/h"},
                "yaw_rate": {"column": "Yaw_Rate", "unit": "deg/s", "sign": -1},
                "roll_rate": {"column": "Roll_Rate", "unit": "deg/s"}, "ay": {"column": "Lat_Acc", "unit": "g"},
                name: {"column": "Steering_Angle", "unit": unit}}}
        if self.steering_wheel:
            mapping["steering_ratio"] = float(self.ratio)
        if fmt == "csv" and mapping_error is None:
            return path, None
        mp = path.with_suffix(".yaml")
        mp.write_text(f"# mapping for {path.name}" + (f" (with a {mapping_error})" if mapping_error else "") + "\n"
                      + yaml.safe_dump(mapping, sort_keys=False), encoding="utf-8")
        return path, mp

    def _write_vbo(self, path: Path, st: np.ndarray) -> None:
        if abs(100.0 / self.rate - round(100.0 / self.rate)) > 1e-9:
            raise ConfigError(f"fmt: a VBOX time has 10 ms resolution; a {self.rate:g} Hz log cannot be written")
        s = self.signals
        lines = _VBO_HEAD.format(rate=self.rate).split("|")
        cs = np.round((self.t0 + self.time) * 100.0).astype(np.int64) % 8640000
        for i in range(self.time.size):
            hh, mm, cc = cs[i] // 360000, cs[i] // 6000 % 60, cs[i] % 6000
            lines.append(" ".join([
                "011", f"{hh:02d}{mm:02d}{cc // 100:02d}.{cc % 100:02d}", "+03123.50000", "+00072.00000",
                f"{s['speed'][i] * 3.6:07.3f}", "090.00", "+00112.34", "+000.000",
                f"{-np.rad2deg(s['yaw_rate'][i]):+.4E}", f"{s['ay'][i] / G:+.5E}",
                f"{np.rad2deg(s['roll_rate'][i]):+.4E}", f"{st[i]:+.5E}"]))
        path.write_text("\r\n".join(lines) + "\r\n", encoding="utf-8")


# ----------------------------------------------------------------------------- inputs
def _rng(seed: int, k: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(9, k)))


def _smooth(x) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _speed(te, duration, speed, brake_from) -> np.ndarray:
    lo, hi = (float(speed),) * 2 if np.ndim(speed) == 0 else (float(x) for x in speed)
    v = slow_speed(np.clip(te, 0, None), duration, lo, hi)
    if brake_from is not None:
        vb = float(np.interp(brake_from, te, v))
        after = vb - np.cumsum(BRAKE_DECEL * _smooth((te - brake_from) / 0.3)) * (te[1] - te[0])
        v = np.where(te < brake_from, v, np.maximum(after, min(BRAKE_TO, vb)))
    if v.min() < 1.0:
        raise ConfigError(f"speed: drops to {v.min():.2f} m/s; the model needs >= 1 m/s")
    return v


def _shape(maneuver, te, duration, rng, dt) -> np.ndarray:
    """The manoeuvre's steer shape (peak 1), ramped in over the first 2 s of the log."""
    if maneuver == "sine_sweep":
        tt = np.clip(te, 0, None)
        x = np.sin(2 * np.pi * (SWEEP[0] * tt + (SWEEP[1] - SWEEP[0]) * tt ** 2 / (2 * duration)))
    else:
        x = band_limited_steer(rng, te.size, BAND, dt, btype="band")
    return x / np.max(np.abs(x[te >= 0])) * _smooth(te / 2.0)


def _steer(vehicle, maneuver, te, v, duration, peak_ay, start_in_turn, rng, dt):
    """Road-wheel steer on the extended grid, and the turn steer (0 if none)."""
    shape = _shape(maneuver, te, duration, rng, dt)
    gentle = GENTLE_AY if maneuver == "step_steer" else peak_ay
    steer = steer_for_peak_ay(vehicle, te, shape, v, gentle)
    if maneuver == "step_steer":
        t_on, hold = 0.4 * duration, float(np.clip(0.2 * duration, 2.0, 5.0))
        vs = float(np.interp(t_on, te, v))
        amp = rng.choice([-1.0, 1.0]) * peak_ay / (vs * steady_state_yaw_gain(vehicle, vs))
        ramp = abs(amp) * vehicle.steering.ratio / STEER_RATE
        steer = steer + np.interp(te, [t_on, t_on + ramp, t_on + hold, t_on + hold + ramp], [0, amp, amp, 0])
    v0 = float(v[0])
    turn = float(rng.choice([-1.0, 1.0]) * TURN_AY / (v0 * steady_state_yaw_gain(vehicle, v0))) * start_in_turn
    return steer + turn * _smooth((te + LEAD_IN) / 1.5) * (1 - _smooth(te / 3.0)), turn


def _hold(te, x, rate_hz, phase) -> tuple[np.ndarray, np.ndarray]:
    """Sample ``x`` at ``rate_hz`` (first update ``phase`` s after ``te[0]``) and hold; returns (held, update idx)."""
    dt = te[1] - te[0]
    tu = te[0] + phase + np.arange(int((te[-1] - te[0] - phase) * rate_hz) + 1) / rate_hz
    pos = np.unique(np.ceil((tu - te[0]) / dt - 1e-6).astype(int))
    pos = pos[pos < te.size]
    vals = np.interp(te[pos], te, x)
    j = np.searchsorted(pos, np.arange(te.size), side="right") - 1
    return np.where(j >= 0, vals[np.maximum(j, 0)], x[0]), pos


def _glitches(rng, log, n_codes, n_spikes, updates, rate, code) -> tuple:
    """Error codes on the steer and spikes on ay / yaw_rate, isolated (0.5 s slots, 1 s from the ends)."""
    T, slot = log["steer"].size, max(1, int(0.5 * rate))
    slots = np.arange(int(rate) // slot + 1, (T - int(rate)) // slot - 1)
    if n_codes + n_spikes > slots.size:
        raise ConfigError(f"error_codes + spikes: {n_codes + n_spikes} do not fit isolated in {T} samples")
    at = np.sort(rng.choice(slots, size=n_codes + n_spikes, replace=False)) * slot
    at = at + rng.integers(slot // 4, max(slot // 4 + 1, 3 * slot // 4), size=at.size)
    rng.shuffle(at)
    codes = np.sort(at[:n_codes])
    if updates is not None and codes.size:  # a held channel: the bus sends the code for one whole update
        b = np.concatenate([[0], updates[updates > 0], [T]])
        j = np.searchsorted(b, codes, side="right") - 1
        codes = np.concatenate([np.arange(b[i], b[i + 1]) for i in j])
    log["steer"][codes] = code
    spiked = {"ay": [], "yaw_rate": []}
    for i in at[n_codes:]:
        k = "ay" if rng.random() < 0.5 else "yaw_rate"
        log[k][i] += rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 2.5) * (G if k == "ay" else 1.0)
        spiked[k].append(int(i))
    return codes.astype(int), {k: np.sort(np.array(x, dtype=int)) for k, x in spiked.items()}


def _check(maneuver, duration, held_steer_hz, rate, sensor_delay, brake_from) -> None:
    if maneuver not in MANEUVERS:
        raise ConfigError(f"maneuver: unknown {maneuver!r}{closest(str(maneuver), MANEUVERS)}; known: {MANEUVERS}")
    bad = [("duration", "> 3 s", not duration > 3.0),
           ("held_steer_hz", f"in (0, {rate:g}) Hz", held_steer_hz is not None and not 0 < held_steer_hz < rate),
           ("brake_from", f"in [0, {duration:g}) s", brake_from is not None and not 0 <= brake_from < duration)]
    bad += [(f"sensor_delay.{k}", f"a channel of {list(_ARGS)} and in [0, {LEAD_IN:g}) s (reports late)",
             k not in _ARGS or not 0 <= d < LEAD_IN) for k, d in sensor_delay.items()]
    for name, want, wrong in bad:
        if wrong:
            raise ConfigError(f"{name}: expected {want}")


# ----------------------------------------------------------------------------- the generator
def make_track_log(vehicle, maneuver: str = "random_steer", duration: float = 60.0, seed: int = 0, speed=None,
                   hidden=None, held_steer_hz=None, sensor_delay=None, start_in_turn: bool = False,
                   stray_sample_after_gap=None, error_codes: int = 0, spikes: int = 0, brake_from=None,
                   steering_wheel: bool = False, noise=True, peak_ay=None, friction=None, bias=None,
                   rate: float = 100.0, t0: float = 36000.0) -> TrackLog:
    """A realistic synthetic test-track log of ``vehicle`` with a known truth.

    Parameters
    ----------
    vehicle : VehicleParams or str
        The vehicle (or a shipped name / path); its own effects are part of the truth.
    maneuver : {"random_steer", "step_steer", "sine_sweep"}
        Random steer (0.2-1.5 Hz band); a step steer to about 1 g amid gentle driving (the
        tyres saturate only there; 400 deg/s at the steering wheel); a sweep 0.2-2 Hz.
    duration : float
        Log length [s] (> 3).
    seed : int
        Seed of every random draw (same arguments, same log).
    speed : float or (lo, hi), optional
        Speed [m/s], constant or varying slowly in [lo, hi]; default :data:`DEFAULT_SPEED`.
    hidden : dict, optional
        Effects the truth has and the vehicle file lacks (values may carry units).
    held_steer_hz : float, optional
        The steer channel is sampled and held at this rate (CAN).
    sensor_delay : dict, optional
        Channel -> seconds it reports late, e.g. ``{"ay": 0.04}``.
    start_in_turn : bool
        Start in a steady 2 m/s^2 turn (a lead-in is simulated and cut).
    stray_sample_after_gap : float, optional
        Append one stray last sample this many seconds after the end.
    error_codes, spikes : int
        Isolated steer samples (held: updates) replaced by :data:`ERROR_CODE` deg; isolated
        spikes of 1.5-2.5 g on ``ay`` or 1.5-2.5 rad/s on ``yaw_rate``.
    brake_from : float, optional
        The car brakes at 4 m/s^2 from this time [s] down to 5 m/s.
    steering_wheel : bool
        Log the steering-wheel angle instead of the road-wheel angle.
    noise : bool or dict
        True: :data:`~diagbench.validation.synth.DEFAULT_NOISE`, 0.03 m/s on the speed and
        the 0.1 deg CAN resolution of the wheel angle; False: none; a dict overrides (SI).
    peak_ay, friction : float, optional
        Peak |a_y| of the linear model for the steer (step steer: the step; the saturating truth
        stays below) [m/s^2], default :data:`DEFAULT_PEAK_AY`; tyre-road friction, default the vehicle's.
    bias : dict, optional
        Sensor offsets (SI) by ``ay`` / ``yaw_rate`` / ``roll_rate`` (a hidden ``sensor_bias``).
    rate, t0 : float
        Log rate [Hz]; time of day of the first sample [s since midnight] (VBOX time).

    Returns
    -------
    TrackLog
    """
    vehicle = load_vehicle(vehicle) if isinstance(vehicle, (str, Path)) else vehicle
    delays = {k: float(d) for k, d in (sensor_delay or {}).items()}
    _check(maneuver, duration, held_steer_hz, rate, delays, brake_from)
    hidden = dict(hidden or {}, **({"sensor_bias": {**(hidden or {}).get("sensor_bias", {}), **bias}} if bias else {}))
    hidden = validate_effects(hidden, "hidden")
    mu = {"friction": vehicle.friction if friction is None else float(friction)}
    effects = validate_effects({**vehicle.effects, "tire_saturation": mu, **hidden}, "hidden")
    dt, n_lead = 1.0 / rate, int(round(LEAD_IN * rate))
    T = int(round(duration * rate)) + 1
    te = (np.arange(n_lead + T) - n_lead) * dt
    v = _speed(te, duration, DEFAULT_SPEED[maneuver] if speed is None else speed, brake_from)
    peak = DEFAULT_PEAK_AY[maneuver] if peak_ay is None else float(peak_ay)
    steer, turn = _steer(vehicle, maneuver, te, v, duration, peak, start_in_turn, _rng(seed, 0), dt)
    y = simulate_models([(vehicle, effects_of(effects))], te, steer, v)[0]
    clean = {"speed": v, "steer": steer, **{k: y[:, i] for i, k in enumerate(OUT)}}
    log = {k: DeadTime.shift(x, delays.get(k, 0.0), dt) for k, x in clean.items()}
    sd = {**DEFAULT_NOISE, "speed": SPEED_NOISE, **(noise if isinstance(noise, dict) else {})} \
        if noise not in (False, None) else {}
    rn = _rng(seed, 1)
    for k in ("speed", *OUT):
        log[k] = log[k] + sd.get(k, 0.0) * rn.standard_normal(te.size)
    ratio = vehicle.steering.ratio
    log["steer"] = np.round(log["steer"] * ratio / WHEEL_RESOLUTION) * WHEEL_RESOLUTION / ratio if sd else log["steer"]
    updates = np.zeros(0, int)
    if held_steer_hz is not None:
        log["steer"], pos = _hold(te, log["steer"], float(held_steer_hz), float(rn.uniform(0, 1.0 / held_steer_hz)))
        updates = pos[pos >= n_lead] - n_lead
    clean = {k: x[n_lead:] for k, x in clean.items()}
    log = {k: x[n_lead:].copy() for k, x in log.items()}
    codes, spikes_at = _glitches(_rng(seed, 2), log, error_codes, spikes, updates if held_steer_hz else None,
                                 rate, np.deg2rad(ERROR_CODE) / (ratio if steering_wheel else 1.0))
    t, gap = te[n_lead:] - te[n_lead], stray_sample_after_gap
    if gap is not None:  # the logger writes one more frame, e.g. when it is stopped
        t = np.append(t, t[-1] + gap)
        clean, log = ({k: np.append(x, x[-1]) for k, x in d.items()} for d in (clean, log))
    return TrackLog(t, log, clean, vehicle.name, maneuver, float(rate), int(seed), hidden, effects, delays,
                    None if held_steer_hz is None else float(held_steer_hz), updates, codes, spikes_at,
                    None if gap is None else float(t[-1]), None if gap is None else float(gap), bool(start_in_turn),
                    turn, brake_from, bool(steering_wheel), float(ratio), sd, float(t0))


def make_track_day(vehicle, runs, seed: int = 0, spacing: float = 1200.0, t0: float = 36000.0, **common) -> list:
    """Several logs of one car from one day: the same truth, one seed and start time per log.

    Parameters
    ----------
    vehicle : VehicleParams or str
    runs : sequence of dict
        Arguments of :func:`make_track_log` per log (override ``common``).
    seed : int
        Log ``i`` uses seed ``1000 * seed + i`` unless its run gives one.
    spacing, t0 : float
        Seconds between the starts of the logs; time of day of the first [s since midnight].
    **common
        Arguments shared by every log (e.g. ``hidden``, ``sensor_delay``, ``held_steer_hz``).

    Returns
    -------
    list of TrackLog
    """
    return [make_track_log(vehicle, **{"seed": 1000 * seed + i, "t0": t0 + i * spacing, **common, **dict(run)})
            for i, run in enumerate(runs)]
