"""Synthetic measurements with hidden effects, for testing the validation loop.

:func:`make_measurement` drives the *nonlinear* plant (load-sensitive Magic
Formula tyres at the vehicle's friction) plus any hidden effects with a seeded,
band-limited random steer and a slowly varying speed, and adds white
measurement noise.  It returns the noisy measurement and its noise-free truth,
so a test can compute the noise floor (NRMSE of the noisy data against the
truth) exactly.

The drive formulas (:func:`slow_speed`, :func:`band_limited_steer`,
:func:`steer_for_peak_ay`) are shared with the realistic test-track logs of
:mod:`~diagbench.validation.tracklog`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt

from vehicle_models.effects import effects_of

from vehicle_models.response import OUT, simulate_models

__all__ = ["SynthData", "make_measurement", "DEFAULT_NOISE", "CATALOGUE_CASES", "slow_speed", "band_limited_steer",
           "steer_for_peak_ay"]

#: one hidden-effect dataset per catalogue effect: effect -> (hidden parameters, make_measurement options);
#: used by the tests and by ``benchmarks/hidden_effects.py``
CATALOGUE_CASES = {
    "steering_dead_time": ({"dead_time": 0.08}, {}),
    "steering_lag": ({"time_constant": 0.08}, {}),
    "tire_saturation": ({"friction": 0.8}, {"peak_ay": 7.0}),
    "tire_relaxation": ({"relaxation_length": 0.8}, {"speed": (8.0, 30.0)}),
    "accel_lever_arm": ({"x": 0.8}, {}),
    "roll_gravity": ({}, {"peak_ay": 3.0}),
    "sensor_bias": ({"ay": 0.3, "yaw_rate": 0.01, "roll_rate": -0.01}, {}),
    "cornering_stiffness_scale": ({"scale": 0.8}, {}),
    "accel_height": ({"z": 0.6}, {"peak_ay": 5.0}),
    "sensor_delay": ({"ay": 0.04, "yaw_rate": 0.0, "roll_rate": 0.0}, {}),
    "steering_compliance": ({"compliance": 4e-6}, {}),
    "steer_offset": ({"offset": np.deg2rad(0.3)}, {}),
    "imu_misalignment": ({"yaw": np.deg2rad(3.0), "pitch": np.deg2rad(4.0), "roll": np.deg2rad(2.0)},
                         {"speed": (10.0, 30.0)}),
    "longitudinal_load_transfer": ({"gain": 1.5}, {"speed": (8.0, 30.0), "peak_ay": 3.0}),
    "roll_bump_stop": ({"angle": 0.02, "stiffness": 4e5}, {"peak_ay": 4.0}),
}

#: white-noise standard deviations, SI (typical ESC-cluster sensors)
DEFAULT_NOISE = {"ay": 0.05, "yaw_rate": np.deg2rad(0.15), "roll_rate": np.deg2rad(0.15)}


def slow_speed(t, duration: float, lo: float, hi: float) -> np.ndarray:
    """A speed that varies slowly between ``lo`` and ``hi``: one cosine period over ``duration``, from ``lo``.

    Parameters
    ----------
    t : ndarray
        Times [s].
    duration : float
        The period [s].
    lo, hi : float
        Lowest and highest speed [m/s].

    Returns
    -------
    ndarray
        ``lo + (hi - lo) * (1 - cos(2 pi t / duration)) / 2`` [m/s].
    """
    return lo + (hi - lo) * 0.5 * (1 - np.cos(2 * np.pi * t / duration))


def band_limited_steer(rng, n: int, band, dt: float, btype: str = "low") -> np.ndarray:
    """Band-limited random steer: white noise through a zero-phase 4th-order Butterworth filter.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws ``n`` standard normal samples.
    n : int
        Number of samples.
    band : float or (float, float)
        Cut-off [Hz] (``btype="low"``) or the pass band (``btype="band"``).
    dt : float
        Sample period [s].
    btype : {"low", "band"}
        Filter type (:func:`scipy.signal.butter`).

    Returns
    -------
    ndarray (n,)
        Not normalised.
    """
    return sosfiltfilt(butter(4, band, btype=btype, fs=1.0 / dt, output="sos"), rng.standard_normal(n))


def steer_for_peak_ay(vehicle, t, steer, speed, peak_ay: float) -> np.ndarray:
    """``steer`` scaled so that the *linear* model (no effects) peaks at ``peak_ay``.

    Parameters
    ----------
    vehicle : VehicleParams
    t, steer, speed : ndarray (T,)
        Times [s], the steer shape [rad], the speed [m/s].
    peak_ay : float
        Target peak |a_y| of the linear model [m/s^2].

    Returns
    -------
    ndarray (T,)
        The scaled steer [rad].
    """
    lin = simulate_models([(vehicle, [])], t, steer, speed)[0, :, 0]
    return steer * peak_ay / np.max(np.abs(lin))


@dataclass
class SynthData:
    """A synthetic measurement: inputs, noisy outputs ``y`` and noise-free ``truth`` (T, 3).

    Output columns are in the order of ``OUT`` (``ay`` [m/s^2], ``yaw_rate``,
    ``roll_rate`` [rad/s]).

    Parameters
    ----------
    t : ndarray (T,)
        Times [s], uniform, from 0.
    steer : ndarray (T,)
        Road-wheel angle [rad].
    speed : ndarray (T,)
        Forward speed [m/s].
    y : ndarray (T, 3)
        Noisy measurement.
    truth : ndarray (T, 3)
        Noise-free plant output.
    hidden : dict
        The hidden effects used, name -> parameters (SI), as given.
    """

    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    y: np.ndarray
    truth: np.ndarray
    hidden: dict

    def signals(self) -> dict:
        """Canonical signals of the measurement.

        Returns
        -------
        dict
            Name -> (T,) array: ``speed``, ``steer`` and the noisy outputs.
        """
        return {"speed": self.speed, "steer": self.steer, **{k: self.y[:, i] for i, k in enumerate(OUT)}}

    def noise_floor(self, start_fraction: float = 0.0) -> dict:
        """NRMSE of the noisy data against the noise-free truth, per signal and ``overall``.

        Parameters
        ----------
        start_fraction : float
            Score only the samples after this share of the record, in [0, 1)
            (0.7 = the held-out window of ``explain``).

        Returns
        -------
        dict
            Output name -> NRMSE (``||y - truth|| / ||y - mean(y)||``), and
            ``overall``, their mean.
        """
        k0 = int(round(start_fraction * self.t.size))
        out = {}
        for i, k in enumerate(OUT):
            y, d = self.y[k0:, i], self.truth[k0:, i]
            out[k] = float(np.linalg.norm(y - d) / np.linalg.norm(y - y.mean()))
        out["overall"] = float(np.mean([out[k] for k in OUT]))
        return out

    def to_csv(self, path) -> None:
        """Write the canonical CSV (SI units).

        Parameters
        ----------
        path : str or path-like
            File to write (overwritten); columns ``time, speed, steer, ay,
            yaw_rate, roll_rate``.
        """
        cols = {"time": self.t, **self.signals()}
        names = ["time", "speed", "steer", "ay", "yaw_rate", "roll_rate"]
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(",".join(names) + "\n")
            for row in zip(*(cols[n] for n in names)):
                fh.write(",".join(f"{x:.9g}" for x in row) + "\n")


def make_measurement(vehicle, hidden: dict | None = None, duration: float = 40.0, dt: float = 0.01,
                     peak_ay: float = 2.0, speed=(20.0, 28.0), bandwidth: float = 1.5, noise=None,
                     seed: int = 0) -> SynthData:
    """Measurement of the nonlinear plant with ``hidden`` effects (name -> params, SI).

    Unless ``hidden`` sets ``tire_saturation``, the tyres saturate at
    ``vehicle.friction``.  The steer ramps in over the first second.

    Parameters
    ----------
    vehicle : VehicleParams
        The simulated vehicle.
    hidden : dict, optional
        Effect name -> parameters (SI), e.g. ``{"steering_dead_time": {"dead_time": 0.08}}``;
        see :data:`CATALOGUE_CASES`.
    duration : float
        Record length [s].
    dt : float
        Sample period [s].
    peak_ay : float
        Target peak |a_y| of the linear model for the generated steer [m/s^2]
        (about 2 keeps the tyres linear; 7 drives them into saturation).
    speed : (lo, hi)
        Speed varies slowly (one period over the record) between these [m/s].
    bandwidth : float
        Steer content up to this frequency [Hz].
    noise : dict, optional
        White-noise standard deviation per output (SI); default :data:`DEFAULT_NOISE`.
    seed : int
        Seed of the steer and the noise.

    Returns
    -------
    SynthData
        Same ``seed`` and arguments, same data.
    """
    hidden = dict(hidden or {})
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7,)))
    t = np.arange(int(round(duration / dt)) + 1) * dt
    raw = band_limited_steer(rng, t.size, bandwidth, dt)
    ramp = np.clip(t / 1.0, 0, 1)  # start from straight running
    steer = raw / np.max(np.abs(raw)) * ramp
    lo, hi = speed
    spd = slow_speed(t, duration, lo, hi)
    steer = steer_for_peak_ay(vehicle, t, steer, spd, peak_ay)
    effs = dict(hidden)
    effs.setdefault("tire_saturation", {"friction": vehicle.friction})
    truth = simulate_models([(vehicle, effects_of(effs))], t, steer, spd)[0]
    noise = DEFAULT_NOISE if noise is None else noise
    y = truth + np.stack([noise[k] * rng.standard_normal(t.size) for k in OUT], axis=-1)
    return SynthData(t=t, steer=steer, speed=spd, y=y, truth=truth, hidden=hidden)
