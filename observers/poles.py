"""The observers' poles: defaults, parsing from a config, validation, the poles of the extra states.

Pole rules (:func:`check_poles`): one pole per state, all with negative real
part, complex ones in conjugate pairs, all distinct (a single-output pair can
place each pole once only: multiplicity <= rank C_i = 1), and for the discrete
design ``|Im p| dt < pi`` (no aliasing of ``exp(p dt)``).

Poles of the extra states (:func:`observer_poles`)
    With model effects the observer model has ``n = 4 + k`` states (steering
    lag, Padé dead time, lagged slips).  The user gives 4 poles (the body) or
    all ``n``.  For 4, each extra state gets a fixed fast real pole from
    ``-30, -33, -36, ...`` 1/s (:data:`EXTRA_POLE_START`, :data:`EXTRA_POLE_STEP`),
    skipping candidates closer than :data:`EXTRA_POLE_GAP` to a user pole.
    Why not the extra state's own open-loop eigenvalue (``-1/tau``,
    ``-2/T_d``, ``-v_x/sigma``)?  It varies with speed (the lagged slips:
    -6 1/s at 3 m/s, -140 1/s at 70 m/s for sigma = 0.5 m) and may coincide
    with another pole, which single-output placement forbids; fixed distinct
    poles faster than the body poles are simple and robust, and keep the
    error of the fast input states from dominating the body estimates.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from diagbench.core.errors import ConfigError
from vehicle_models.linear import STATES

__all__ = [
    "DEFAULT_POLES",
    "check_poles",
    "format_poles",
    "EXTRA_POLE_START",
    "EXTRA_POLE_STEP",
    "default_extra_poles",
    "observer_poles",
    "parse_pole",
    "parse_poles",
]

#: Default continuous observer poles [1/s], per observer (the paper leaves them open).
#:
#: How they were chosen (``benchmarks/pole_study.py`` repeats the study): for
#: random pole sets we measured the peak cross-estimation error of each
#: observer on the fault-free ISO 3888-1 lane change of the shipped sedan at
#: 85 km/h (must stay well inside the thresholds) and at 100 km/h.  Poles near
#: the vehicle's own yaw/lateral mode (-4.6±8.2j, -9.1±7.5j at 85 km/h) make the
#: a_y- and yaw-rate-based observers follow the *model* rather than chase their
#: one sensor: their estimates stay within about 0.4-0.5 of the thresholds at
#: 85 km/h, and the tyre saturation at 100 km/h still shows as model mismatch.
#: Fast poles (-15 .. -35) let the innovation of a single sensor corrupt the
#: other states (a_y observer's roll-rate estimate off by ~9 deg/s at 85 km/h).
#: The roll-rate observer prefers one slow and three fast real poles.  All are
#: distinct, as single-output placement requires.
DEFAULT_POLES: dict[str, tuple[complex, ...]] = {
    "ay": (complex(-5.0, 9.0), complex(-5.0, -9.0), -8.0, -14.0),
    "yaw_rate": (complex(-5.0, 9.0), complex(-5.0, -9.0), -8.0, -14.0),
    "roll_rate": (-4.5, -10.0, -27.0, -41.0),
}

#: First default pole [1/s] of the extra (effect) states and the spacing of the next ones.
EXTRA_POLE_START = -30.0
EXTRA_POLE_STEP = -3.0
#: A default extra pole keeps at least this distance [1/s] from every user pole.
EXTRA_POLE_GAP = 1.5
#: Number of body states (the user's poles per observer).
N_BODY = len(STATES)


def parse_pole(p, at: str = "pole") -> complex:
    """One pole from a config value: a number or a complex string (``'-10+5j'``, ``'-10 + 5i'``).

    Parameters
    ----------
    p : int, float or str
        The value as written in YAML [1/s].
    at : str
        Where it was given, for the message.

    Returns
    -------
    complex

    Raises
    ------
    ConfigError
        For anything else (a bool, a list, text that is not a complex number).

    Examples
    --------
    >>> parse_pole("-5 + 9i")
    (-5+9j)
    """
    if isinstance(p, bool):
        raise ConfigError(f"{at}: expected a number or a complex string like '-10+5j', got {p!r}")
    if isinstance(p, (int, float)):
        return complex(float(p), 0.0)
    if isinstance(p, str):
        try:
            return complex(p.replace(" ", "").replace("i", "j"))
        except ValueError:
            pass
    raise ConfigError(f"{at}: expected a number or a complex string like '-10+5j' (1/s), got {p!r}")


def parse_poles(raw, at: str = "poles") -> list:
    """A list of poles from a config value (see :func:`parse_pole`); counts are checked by :func:`observer_poles`.

    Parameters
    ----------
    raw : list
        The poles as written in YAML.
    at : str
        Where they were given, for the message.

    Returns
    -------
    list of complex

    Raises
    ------
    ConfigError
        If ``raw`` is not a list of at least 4 poles or a pole does not parse.
    """
    if not isinstance(raw, (list, tuple)) or len(raw) < N_BODY:
        raise ConfigError(f"{at}: expected a list of {N_BODY} poles in 1/s (the body states; one more per extra "
                          f"state of the vehicle's effects is optional), e.g. [-15, -18, '-20+4j', '-20-4j'], "
                          f"got {raw!r}")
    return [parse_pole(p, f"{at}[{i}]") for i, p in enumerate(raw)]


def format_poles(poles, digits: int = 2) -> str:
    """``-3.2±4.1j, -20`` for a set of poles (conjugate pairs written once).

    Parameters
    ----------
    poles : array_like of complex
        Poles [1/s], any shape (flattened).
    digits : int
        Significant digits of each real and imaginary part (``:g`` format;
        larger numbers switch to exponent notation, ``-1.4e+02``).

    Returns
    -------
    str
        Comma-separated, in the given order; a complex pole without its
        conjugate is written as ``a+bj`` / ``a-bj``.

    Examples
    --------
    >>> format_poles([-5 + 9j, -5 - 9j, -8, -14])
    '-5±9j, -8, -14'
    """
    poles = np.asarray(poles, dtype=complex).ravel()
    out, used = [], np.zeros(poles.size, bool)
    for i, s in enumerate(poles):
        if used[i]:
            continue
        used[i] = True
        re, im = f"{s.real:.{digits}g}", abs(s.imag)
        if im <= 1e-12 * max(1.0, abs(s)):
            out.append(re)
            continue
        partner = [j for j in range(i + 1, poles.size) if not used[j] and abs(poles[j] - np.conj(s)) <= 1e-8 * max(1.0, abs(s))]
        if partner:
            used[partner[0]] = True
            out.append(f"{re}±{im:.{digits}g}j")
        else:
            out.append(f"{re}{'+' if s.imag > 0 else '-'}{im:.{digits}g}j")
    return ", ".join(out)


def check_poles(poles, n: int, where: str = "poles", dt: float | None = None) -> np.ndarray:
    """Validate continuous observer poles; return them as a complex array.

    Parameters
    ----------
    poles : array_like of complex
        Continuous poles [1/s], any nesting (flattened).
    n : int
        Required number of poles (the observer's states).
    where : str
        Location for error messages.
    dt : float, optional
        Sample time [s]; if given, also require ``|Im p| dt < pi``.

    Returns
    -------
    ndarray (n,) of complex
        The poles; imaginary parts below ``1e-12 max(1, max |p|)`` set to 0.

    Raises
    ------
    ConfigError
        Unless there are ``n`` finite poles, all with negative real part,
        distinct, complex ones in conjugate pairs, and (if ``dt`` is given)
        ``|Im p| dt < pi``.
    """
    try:
        p = np.asarray([complex(x) for x in np.ravel(np.asarray(poles, dtype=object))], dtype=complex)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a list of {n} numbers (1/s), got {poles!r}") from None
    if p.size != n:
        raise ConfigError(f"{where}: expected {n} poles (one per state), got {p.size}")
    if not np.all(np.isfinite(p)):
        raise ConfigError(f"{where}: poles must be finite, got {format_poles(p)}")
    if np.any(p.real >= 0):
        raise ConfigError(f"{where}: all poles must have negative real part (a stable observer), got {format_poles(p)}")
    scale = max(1.0, float(np.max(np.abs(p))))
    for i in range(n):
        for j in range(i + 1, n):
            if abs(p[i] - p[j]) <= 1e-6 * scale:
                raise ConfigError(
                    f"{where}: poles must be distinct (a single-output observer can place each pole once: "
                    f"multiplicity <= rank C = 1), got {format_poles(p)}"
                )
    for s in p[np.abs(p.imag) > 1e-12 * scale]:
        if not np.any(np.abs(p - np.conj(s)) <= 1e-8 * scale):
            raise ConfigError(f"{where}: complex poles must come in conjugate pairs; {s:.4g} has no partner")
    if dt is not None:
        z = np.exp(p * dt)
        zs = max(1e-300, float(np.max(np.abs(z))))
        for i in range(n):
            for j in range(i + 1, n):
                if abs(z[i] - z[j]) <= 1e-6 * max(zs, 1e-3):
                    raise ConfigError(
                        f"{where}: poles {p[i]:.4g} and {p[j]:.4g} are too fast for dt = {dt:g} s: their discrete "
                        f"images exp(p dt) coincide ({abs(z[i]):.3g}); keep |Re p| dt below about 10 "
                        f"(|Re p| < {10 / dt:.3g} 1/s)")
    if dt is not None and np.any(np.abs(p.imag) * dt >= np.pi):
        raise ConfigError(
            f"{where}: |Im p| must be below pi/dt = {np.pi / dt:.4g} rad/s at dt = {dt:g} s (exp(p dt) aliases)"
        )
    # make conjugate pairs exact
    p = np.where(np.abs(p.imag) > 1e-12 * scale, p, p.real + 0j)
    return p


def default_extra_poles(k: int, taken=()) -> np.ndarray:
    """``k`` default poles of the extra states: ``-30, -33, -36, ...`` 1/s, away from ``taken``.

    Parameters
    ----------
    k : int
        Number of poles wanted (>= 0).
    taken : sequence of complex
        Poles already used [1/s]; a candidate closer than
        :data:`EXTRA_POLE_GAP` to any of them is skipped.

    Returns
    -------
    ndarray (k,) of complex
        Real poles [1/s], from :data:`EXTRA_POLE_START` in steps of
        :data:`EXTRA_POLE_STEP`.

    Examples
    --------
    >>> default_extra_poles(2, taken=[-31.0]).real.tolist()
    [-33.0, -36.0]
    """
    taken = np.asarray(list(taken), dtype=complex)
    out, s = [], EXTRA_POLE_START
    while len(out) < k:
        if taken.size == 0 or np.min(np.abs(taken - s)) >= EXTRA_POLE_GAP:
            out.append(s)
        s += EXTRA_POLE_STEP
    return np.asarray(out, dtype=complex)


def observer_poles(poles, states: Sequence[str], where: str = "poles", dt: float | None = None) -> np.ndarray:
    """All ``n = len(states)`` poles of one observer, validated (:func:`check_poles`).

    Parameters
    ----------
    poles : sequence of complex
        Continuous poles [1/s]: either the 4 body poles (the extra states then
        get :func:`default_extra_poles`) or exactly ``n`` poles.
    states : sequence of str
        The observer's state names (``n = len(states)``, the 4 body states first).
    where : str
        Location for error messages.
    dt : float, optional
        Sample time [s], for the aliasing check of :func:`check_poles`.

    Returns
    -------
    ndarray (n,) of complex
        The body poles first, then those of the extra states.

    Raises
    ------
    ConfigError
        Wrong number of poles, or poles that :func:`check_poles` rejects.
    """
    n = len(states)
    if n == N_BODY:
        return check_poles(poles, n, where, dt)
    try:
        count = len(np.ravel(np.asarray(poles, dtype=object)))
    except TypeError:
        count = -1
    if count == N_BODY:
        body = check_poles(poles, N_BODY, where, dt)
        return check_poles(np.concatenate([body, default_extra_poles(n - N_BODY, body)]), n, where, dt)
    if count == n:
        return check_poles(poles, n, where, dt)
    extra = ", ".join(states[N_BODY:])
    raise ConfigError(f"{where}: expected {N_BODY} poles (the body states; the {n - N_BODY} extra state(s) "
                      f"{extra} get defaults) or {n} (one per observer state), got {count if count >= 0 else poles!r}")
