"""Observer design: observability (PBH test), pole placement by duality, ZOH discretisation.

Continuous design
    ``x' = A x + B u``, ``y_i = C_i x + D_i u``; the observer gain ``L`` gives
    ``eig(A - L C_i) = poles``.  By duality ``L = place(A^T, C_i^T, p)^T``
    (:func:`place_observer_gain`).

Discrete design (what the ECU runs, :func:`discrete_observer_gain`)
    The user configures *continuous* poles ``p`` [1/s]; the discrete observer
    of the ZOH model ``(Ad, Bd)`` (:func:`discretise`) places
    ``eig(Ad - L C_i) = exp(p dt)``, so that the error of the sampled observer
    decays exactly like ``exp(p t)`` at the sample instants, whatever ``dt``.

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

from typing import NamedTuple, Sequence

import numpy as np

from diagbench.core.errors import ConfigError, ObservabilityError
from vehicle_models.linear import STATES
from vehicle_models.lti import discretise  # re-exported: the one ZOH of the project

__all__ = [
    "ObservabilityReport",
    "observability_report",
    "check_observable",
    "check_poles",
    "place_observer_gain",
    "discretise",
    "discrete_observer_gain",
    "format_poles",
    "EXTRA_POLE_START",
    "EXTRA_POLE_STEP",
    "default_extra_poles",
    "observer_poles",
    "parse_pole",
    "parse_poles",
]

#: Relative tolerance of the PBH test: a mode is unobservable when the smallest
#: singular value of ``[s I - A; C]`` is below ``PBH_TOL * ||A||``.
PBH_TOL = 1e-9
#: First default pole [1/s] of the extra (effect) states and the spacing of the next ones.
EXTRA_POLE_START = -30.0
EXTRA_POLE_STEP = -3.0
#: A default extra pole keeps at least this distance [1/s] from every user pole.
EXTRA_POLE_GAP = 1.5
#: Number of body states (the user's poles per observer).
N_BODY = len(STATES)


class ObservabilityReport(NamedTuple):
    """Result of :func:`observability_report` (unpacks as a 5-tuple).

    Attributes
    ----------
    ok : bool
        True if no mode is unobservable.
    rank : int
        ``n`` minus the number of unobservable eigenvalues (see
        :func:`observability_report`).
    unobservable : ndarray (k,) of complex
        Eigenvalues ``s`` [1/s] of ``A`` whose modes are unobservable.
    directions : ndarray (k, n) of complex
        Unit mode directions (PBH null vectors), one row per unobservable mode.
    message : str
        One line for the user, naming the dominant states of those modes.
    """

    ok: bool
    rank: int
    unobservable: np.ndarray  # complex eigenvalues s of the unobservable modes
    directions: np.ndarray  # (k, n) unit mode directions (PBH null vectors), one row per mode
    message: str


def _state_names(n: int, states: Sequence[str] | None) -> tuple[str, ...]:
    if states is not None and len(states) == n:
        return tuple(states)
    return STATES if n == len(STATES) else tuple(f"x{i}" for i in range(n))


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


def _dominant(direction: np.ndarray, names: Sequence[str], share: float = 0.05) -> list[str]:
    mag = np.abs(direction)
    order = np.argsort(-mag)
    return [names[i] for i in order if mag[i] >= share * mag[order[0]]]


def observability_report(A, C, name: str = "", states: Sequence[str] | None = None,
                         tol: float = PBH_TOL) -> ObservabilityReport:
    """Observability of ``(A, C)`` by the PBH (Popov-Belevitch-Hautus) test.

    A mode ``s`` (eigenvalue of ``A``) is unobservable when
    ``rank [s I - A; C] < n``; numerically, when the smallest singular value
    of that matrix (``C`` scaled to the norm of ``A``) is below
    ``tol * ||A||``.  Each eigenvalue is tested as :func:`numpy.linalg.eigvals`
    returns it, so a repeated one is counted once per repetition.  The rank
    returned is ``n`` minus the number of unobservable eigenvalues: the rank
    of the observability matrix when those eigenvalues are simple, but too
    low when an unobservable eigenvalue is repeated (``A = 0`` (2, 2),
    ``C = [1, 0]`` gives 0, not 1).

    Parameters
    ----------
    A : (n, n) array
        State matrix [1/s] (or a discrete ``Ad``).
    C : (p, n) array
        Output matrix.
    name : str
        Name of the output(s), used in the message.
    states : sequence of str, optional
        State names (default :data:`vehicle_models.linear.STATES` for
        ``n = 4``, else ``x0, x1, ...``).
    tol : float
        Relative tolerance of the test, default :data:`PBH_TOL`.

    Returns
    -------
    ObservabilityReport
        ``(ok, rank, unobservable, directions, message)``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    C = np.atleast_2d(np.asarray(C, dtype=float))
    n = A.shape[0]
    names = _state_names(n, states)
    scale = max(np.linalg.norm(A, 2), 1e-300)
    cnorm = np.linalg.norm(C, 2)
    if cnorm == 0.0:
        Cs = C
    else:
        Cs = C * (scale / cnorm)
    bad, dirs = [], []
    for s in np.linalg.eigvals(A):
        M = np.vstack([s * np.eye(n) - A, Cs.astype(complex)])
        _, sv, vh = np.linalg.svd(M)
        if sv[-1] < tol * scale:
            bad.append(s)
            dirs.append(np.conj(vh[-1]))
    unobs = np.array(bad, dtype=complex)
    directions = np.array(dirs, dtype=complex).reshape(len(dirs), n)
    rank = n - len(bad)
    label = f"C_{name}" if name else "C"
    if not bad:
        msg = f"pair (A, {label}) is observable (rank {n} of {n})"
    else:
        involved: list[str] = []
        for d in directions:
            involved += [s for s in _dominant(d, names) if s not in involved]
        msg = (f"pair (A, {label}) is not observable: rank {rank} of {n}; unobservable mode(s) at "
               f"s = {format_poles(unobs)}, mostly {'/'.join(involved)}")
    return ObservabilityReport(not bad, rank, unobs, directions, msg)


def check_observable(A, C, name: str = "", speed: float | None = None,
                     states: Sequence[str] | None = None, tol: float = PBH_TOL) -> ObservabilityReport:
    """Return the report of :func:`observability_report`, or raise if not observable.

    Parameters
    ----------
    A : (n, n) array
        State matrix [1/s].
    C : (p, n) array
        Output matrix (one row for a single-sensor observer).
    name : str
        Sensor name, used in the message (``C_<name>``).
    speed : float, optional
        Speed [m/s] the model belongs to, quoted in the message.
    states : sequence of str, optional
        State names, as for :func:`observability_report`.
    tol : float
        Relative tolerance of the PBH test, default :data:`PBH_TOL`.

    Returns
    -------
    ObservabilityReport
        With ``ok`` True.

    Raises
    ------
    ObservabilityError
        One line, e.g. ``observer 'yaw_rate': pair (A, C_yaw_rate) is not
        observable at v_x = 23.6 m/s: rank 2 of 4; unobservable mode(s) at
        s = -3.2±4.1j, mostly roll_rate/roll``.
    """
    rep = observability_report(A, C, name, states, tol)
    if not rep.ok:
        at = f" at v_x = {speed:.3g} m/s" if speed is not None else ""
        label = f"C_{name}" if name else "C"
        involved = rep.message.split("; ", 1)[1]
        raise ObservabilityError(
            f"observer '{name}': pair (A, {label}) is not observable{at}: rank {rep.rank} of "
            f"{A.shape[-1]}; {involved}"
        )
    return rep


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


def _place(A: np.ndarray, C: np.ndarray, targets: np.ndarray, name: str) -> np.ndarray:
    """Dual placement ``eig(A - L C) = targets``; checks the result."""
    from scipy.signal import place_poles  # here, not at import: scipy.signal takes about 0.4 s to import

    try:
        res = place_poles(A.T, C.T, targets)
    except ValueError as err:
        raise ObservabilityError(f"observer '{name}': pole placement failed ({err}); choose other poles") from None
    L = res.gain_matrix.T
    got = np.sort_complex(np.linalg.eigvals(A - L @ C))
    want = np.sort_complex(targets)
    err = np.max(np.abs(got - want)) / max(1.0, np.max(np.abs(want)))
    if not np.isfinite(err) or err > 1e-6:
        raise ObservabilityError(
            f"observer '{name}': pole placement failed (eigenvalue error {err:.2g}); the pair (A, C_{name}) "
            "is too close to unobservable for these poles"
        )
    return L


def place_observer_gain(A, C, poles, name: str = "") -> np.ndarray:
    """Continuous observer gain ``L`` (n, p) with ``eig(A - L C) = poles``.

    By duality: ``scipy.signal.place_poles(A.T, C.T, poles).gain_matrix.T``
    (python-control: ``control.place(A.T, C.T, poles).T``).

    Parameters
    ----------
    A : (n, n) array
        Continuous state matrix [1/s].
    C : (p, n) array
        Output matrix.
    poles : sequence of complex
        ``n`` continuous poles [1/s] (rules of :func:`check_poles`).
    name : str
        Sensor name, for error messages.

    Returns
    -------
    ndarray (n, p)
        The gain ``L``.

    Raises
    ------
    ConfigError
        Invalid poles.
    ObservabilityError
        The placement missed the poles (pair too close to unobservable).
    """
    A = np.asarray(A, dtype=float)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    p = check_poles(poles, A.shape[0], f"observer '{name}' poles" if name else "poles")
    return _place(A, C, p, name)


def discrete_observer_gain(Ad, C, poles, dt: float, name: str = "") -> np.ndarray:
    """Discrete observer gain ``L`` with ``eig(Ad - L C) = exp(poles dt)``.

    Parameters
    ----------
    Ad : (n, n) array
        ZOH state matrix for the step ``dt`` (:func:`discretise`).
    C : (p, n) array
        Output matrix.
    poles : sequence of complex
        ``n`` continuous poles [1/s], as the user configures them (rules of
        :func:`check_poles`, including ``|Im p| dt < pi``).
    dt : float
        Sample time [s].
    name : str
        Sensor name, for error messages.

    Returns
    -------
    ndarray (n, p)
        The predictor-form gain ``L`` (the current-estimator gain is
        ``M = Ad^-1 L``).

    Raises
    ------
    ConfigError
        Invalid poles.
    ObservabilityError
        The placement missed the poles (pair too close to unobservable).
    """
    Ad = np.asarray(Ad, dtype=float)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    p = check_poles(poles, Ad.shape[0], f"observer '{name}' poles" if name else "poles", dt=dt)
    return _place(Ad, C, np.exp(p * dt), name)
