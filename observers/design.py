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

The poles themselves (defaults, parsing, the rules they must follow, the
poles of the extra effect states) are :mod:`observers.poles`.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from diagbench.core.errors import ObservabilityError
from vehicle_models.linear import STATES
from vehicle_models.lti import discretise  # re-exported: the one ZOH of the project

from observers.poles import check_poles, format_poles

__all__ = [
    "ObservabilityReport",
    "observability_report",
    "check_observable",
    "place_observer_gain",
    "discretise",
    "discrete_observer_gain",
    "placement_gain",
]

#: Relative tolerance of the PBH test: a mode is unobservable when the smallest
#: singular value of ``[s I - A; C]`` is below ``PBH_TOL * ||A||``.
PBH_TOL = 1e-9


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
        ``n`` continuous poles [1/s] (rules of :func:`~observers.poles.check_poles`).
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
        :func:`~observers.poles.check_poles`, including ``|Im p| dt < pi``).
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


def placement_gain(Ad, C, poles, dt: float, name: str, speed: float, form: str = "M") -> np.ndarray:
    """Gain of the pole placement at one scheduling speed: predictor ``L`` or current-estimator ``M = Ad^-1 L``.

    :func:`discrete_observer_gain`, with the speed quoted in its error message.

    Parameters
    ----------
    Ad : (n, n) array
        ZOH state matrix at that speed.
    C : (1, n) array
        The sensor's output row.
    poles : sequence of complex
        ``n`` continuous poles [1/s].
    dt : float
        Sample time [s].
    name : str
        Sensor name, for error messages.
    speed : float
        The speed [m/s], for error messages.
    form : {'M', 'L'}
        Which gain to return.

    Returns
    -------
    ndarray (n, 1)
        ``M`` (default) or ``L``.

    Raises
    ------
    ObservabilityError
        The placement failed at that speed.
    """
    try:
        L = discrete_observer_gain(Ad, C, poles, dt, name)
    except ObservabilityError as err:
        raise ObservabilityError(f"{err} (at v_x = {speed:.3g} m/s)") from None
    return L if form == "L" else np.linalg.solve(Ad, L)
