"""Isolability analysed before anything runs: the vehicle model's structure, the six residuals, the table.

The structural model (:func:`vehicle_structure`) is the linear 3-DOF handling
model of :mod:`vehicle_models.linear` and its inputs and sensors, written as
equations between unknowns (no parameter values)::

    e1  M (vy' + vx r) - Ms hs p' = Yv vy + Yr r + Yphi phi + Ydelta delta    lateral force balance
    e2  Izz r' - Ixz p' = Nv vy + Nr r + Nphi phi + Ndelta delta               yaw moment
    e3  Ixx p' - Ixz r' - Ms hs (vy' + vx r) = (Ms g hs - ks) phi - cs p       roll moment
    e4  phi' = p                                                               roll kinematics
    d1..d4  vy' = d/dt vy, r' = d/dt r, p' = d/dt p, phi' = d/dt phi          differential constraints
    m_ay        ay = vy' + vx r          fault ay
    m_yaw_rate  yaw_rate = r             fault yaw_rate
    m_roll_rate roll_rate = p            fault roll_rate
    m_steer     steer = delta_cmd        fault steer (the steer sensor: an input, not a diagnosed sensor)
    a_steer     delta = G_act(delta_cmd) fault steering_actuator (dead time, lag: the road-wheel angle)
    m_speed     speed = vx               fault speed

(the stability derivatives ``Y_*``, ``N_*`` depend on ``vx``).  Unknowns:
the four states, their derivatives, ``delta``, ``delta_cmd`` and ``vx``;
knowns: the logged ``ay, yaw_rate, roll_rate, steer, speed``.

Observer ``i`` (:mod:`observers`) is driven by steer, speed and sensor ``i``:
it uses e1-e4, d1-d4, m_steer, a_steer, m_speed and ``m_i``.  Residual
``(j, i)`` of :data:`~diagbench.diagnosis.residuals.RESIDUALS` compares sensor
``j`` with observer ``i``'s estimate: it adds ``m_j``.  A residual is
sensitive to a fault iff the fault enters an equation it uses (the fault
signature matrix).  Faults entering every residual (steer, actuator, speed)
are detected by the residual set but never told apart from each other.

The signature table (:data:`~diagbench.diagnosis.residuals.SIGNATURE_TABLE`)
is then applied to each fault's column: the decision when every residual of
the column fires, and every decision some part of the column firing can give.
"""
from __future__ import annotations

import itertools

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS
from diagbench.diagnosis.residuals import DECISIONS, RESIDUALS, SUMS, signature_matches
from diagbench.diagnosis.structure import StructuralModel, dm_decomposition, detectable_faults, \
    identical_columns, isolability_matrix, signature_isolability

__all__ = [
    "FAULTS",
    "INPUT_FAULTS",
    "DYNAMICS",
    "INPUTS",
    "vehicle_structure",
    "observer_equations",
    "residual_equations",
    "fault_signature_matrix",
    "columns_differ",
    "table_decisions",
    "table_isolation",
    "isolability_analysis",
]

#: faults on the inputs of the model: the steer sensor, the steering actuator, the speed sensor
INPUT_FAULTS = ("steer", "steering_actuator", "speed")
#: every fault of the structural model: the three diagnosed sensors, then the inputs
FAULTS = SENSORS + INPUT_FAULTS
#: the 3-DOF model's dynamic equations and differential constraints
DYNAMICS = ("e1", "e2", "e3", "e4", "d1", "d2", "d3", "d4")
#: the input equations every observer uses
INPUTS = ("m_steer", "a_steer", "m_speed")

_EQUATIONS = {  # equation -> (unknowns, knowns, statement)
    "e1": (("dvy", "vx", "r", "dp", "vy", "phi", "delta"), (),
           "M (vy' + vx r) - Ms hs p' = Yv vy + Yr r + Yphi phi + Ydelta delta (lateral force balance)"),
    "e2": (("dr", "dp", "vy", "r", "phi", "delta", "vx"), (),
           "Izz r' - Ixz p' = Nv vy + Nr r + Nphi phi + Ndelta delta (yaw moment)"),
    "e3": (("dp", "dr", "dvy", "vx", "r", "phi", "p"), (),
           "Ixx p' - Ixz r' - Ms hs (vy' + vx r) = (Ms g hs - ks) phi - cs p (roll moment)"),
    "e4": (("dphi", "p"), (), "phi' = p (roll kinematics)"),
    "d1": (("dvy", "vy"), (), "vy' = d/dt vy"),
    "d2": (("dr", "r"), (), "r' = d/dt r"),
    "d3": (("dp", "p"), (), "p' = d/dt p"),
    "d4": (("dphi", "phi"), (), "phi' = d/dt phi"),
    "m_ay": (("dvy", "vx", "r"), ("ay",), "ay = vy' + vx r (lateral acceleration sensor)"),
    "m_yaw_rate": (("r",), ("yaw_rate",), "yaw_rate = r (yaw-rate sensor)"),
    "m_roll_rate": (("p",), ("roll_rate",), "roll_rate = p (roll-rate sensor)"),
    "m_steer": (("delta_cmd",), ("steer",), "steer = delta_cmd (steer sensor)"),
    "a_steer": (("delta", "delta_cmd"), (), "delta = G_act(delta_cmd) (steering actuator: dead time, lag)"),
    "m_speed": (("vx",), ("speed",), "speed = vx (speed sensor)"),
}
_FAULT_EQUATIONS = {"ay": ("m_ay",), "yaw_rate": ("m_yaw_rate",), "roll_rate": ("m_roll_rate",),
                    "steer": ("m_steer",), "steering_actuator": ("a_steer",), "speed": ("m_speed",)}


def vehicle_structure() -> StructuralModel:
    """The structural model of the 3-DOF vehicle, its inputs and its sensors (module docstring).

    Returns
    -------
    StructuralModel
        14 equations, 11 unknowns, the faults of :data:`FAULTS`.
    """
    return StructuralModel({e: u for e, (u, _, _) in _EQUATIONS.items()},
                           {e: k for e, (_, k, _) in _EQUATIONS.items() if k},
                           {f: _FAULT_EQUATIONS[f] for f in FAULTS},
                           {e: t for e, (_, _, t) in _EQUATIONS.items()})


def observer_equations(sensor: str) -> tuple:
    """The equations observer ``sensor`` uses: the dynamics, the inputs and its own sensor's measurement.

    Parameters
    ----------
    sensor : {'ay', 'yaw_rate', 'roll_rate'}

    Returns
    -------
    tuple of str
    """
    return DYNAMICS + INPUTS + (f"m_{sensor}",)


def residual_equations() -> dict:
    """The equations each residual of :data:`~diagbench.diagnosis.residuals.RESIDUALS` uses.

    Returns
    -------
    dict residual -> tuple of str
        Observer ``i``'s equations plus the measurement of the compared sensor ``j``.
    """
    return {name: observer_equations(obs) + (f"m_{meas}",) for name, (meas, obs) in RESIDUALS.items()}


def fault_signature_matrix(model: StructuralModel, residuals: dict) -> dict:
    """Residual x fault: 1 where the fault enters an equation the residual uses.

    Parameters
    ----------
    model : StructuralModel
    residuals : dict residual -> iterable of equation names

    Returns
    -------
    dict residual -> dict fault -> int
    """
    return {r: {f: int(bool(set(eqs) & set(model.faults[f]))) for f in model.faults}
            for r, eqs in residuals.items()}


def columns_differ(fsm: dict) -> dict:
    """Which faults the residual set tells apart when each fault fires all its residuals: their columns differ.

    Parameters
    ----------
    fsm : dict residual -> dict fault -> int

    Returns
    -------
    dict fault -> dict fault -> bool
        Symmetric, False on the diagonal.
    """
    faults = tuple(next(iter(fsm.values())))
    col = {f: tuple(row[f] for row in fsm.values()) for f in faults}
    return {fi: {fj: col[fi] != col[fj] for fj in faults} for fi in faults}


def _decisions(fired: np.ndarray, residuals: tuple) -> list:
    """Decision names for rows of residual bits ``fired`` (k, len(residuals))."""
    bits = {r: fired[:, k] for k, r in enumerate(residuals)}
    sums = {s: bits.get(a, 0) + bits.get(b, 0) for s, (a, b) in SUMS.items()}
    return [DECISIONS[c] for c in signature_matches(sums)]


def table_decisions(fsm: dict) -> dict:
    """The signature table's decision for each fault's column of the fault signature matrix.

    Parameters
    ----------
    fsm : dict residual -> dict fault -> int
        Over the residuals of :data:`~diagbench.diagnosis.residuals.RESIDUALS`.

    Returns
    -------
    dict fault -> dict
        ``all_fire``: the decision when every residual of the column fires (a
        large fault); ``possible``: every decision that some non-empty part of
        the column firing gives, in :data:`~diagbench.diagnosis.residuals.DECISIONS` order.
    """
    names = tuple(fsm)
    out = {}
    for f in next(iter(fsm.values())):
        col = np.array([fsm[r][f] for r in names], dtype=int)
        on = np.flatnonzero(col)
        subsets = np.array([[int(k in s) for k in range(len(names))] for n in range(1, len(on) + 1)
                            for s in itertools.combinations(on, n)], dtype=int).reshape(-1, len(names))
        possible = set(_decisions(subsets, names)) if len(subsets) else {"none"}
        out[f] = {"all_fire": _decisions(col[None, :], names)[0],
                  "possible": [d for d in DECISIONS if d in possible]}
    return out


def table_isolation(decisions: dict) -> dict:
    """Which faults the signature table isolates: ``f_i`` from ``f_j`` iff it names ``f_i`` and ``f_j`` never so.

    ``f_i`` is isolated from ``f_j`` iff the decision when every residual of
    ``f_i``'s column fires (:func:`table_decisions` ``all_fire``) is ``f_i``
    itself (a sensor of the table), and no part of ``f_j``'s column firing
    (``possible``) makes the table name ``f_i``.  A fault outside the table
    (steer, actuator, speed) is isolated from nothing.

    Parameters
    ----------
    decisions : dict fault -> dict
        From :func:`table_decisions`.

    Returns
    -------
    dict fault -> dict fault -> bool
    """
    return {fi: {fj: fi != fj and decisions[fi]["all_fire"] == fi and fi not in decisions[fj]["possible"]
                 for fj in decisions} for fi in decisions}


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" else "a"


def _sentences(fsm, model_iso, res_iso, groups, decisions) -> list:
    """Plain statements of what the residual set and the table can and cannot do."""
    out = [f"{', '.join(g)} enter the same residuals ({', '.join(r for r in fsm if fsm[r][g[0]])}): detectable, "
           "not isolable from each other by these residuals" for g in groups]
    for a in res_iso:
        weak = [b for b in res_iso if b != a and not res_iso[a][b]]
        could = [b for b in weak if model_iso[a][b]]
        if not weak:
            continue
        text = f"no residual sees {a} without {' or '.join(weak)}"
        if could:
            text += f" (the model's structure would allow one without {' or '.join(could)})"
        apart = [b for b in weak if fsm and any(fsm[r][a] != fsm[r][b] for r in fsm)]
        if apart:
            text += f"; {a} is told apart from {', '.join(apart)} only when every residual of the fault fires"
        out.append(text)
    series = [(a, b) for a, b in itertools.combinations(res_iso, 2) if not model_iso[a][b] and not model_iso[b][a]]
    if series:
        out.append("not isolable in the model's structure at all (no residual can see one without the other): "
                   + ", ".join(f"{a} and {b}" for a, b in series))
    for f, d in decisions.items():
        wrong = [x for x in d["possible"] if x in SENSORS and x != f]
        if f in SENSORS and not wrong:
            out.append(f"{_article(f)} {f} fault is never named as another sensor by the table (decisions "
                       f"{', '.join(d['possible'])})")
        elif wrong:
            out.append(f"{_article(f)} {f} fault is named {d['all_fire']} when all its residuals fire, and may be "
                       f"named {', '.join(wrong)} when only part of them fire")
    return out


def isolability_analysis(injected=()) -> dict:
    """Everything the ``isolability`` command prints and ``run``'s report shows, as plain data.

    Parameters
    ----------
    injected : iterable of str
        The faulty signals of a scenario, among :data:`FAULTS` (marked beside the matrix).

    Returns
    -------
    dict
        ``faults``, ``injected``, ``equations`` (name -> statement, unknowns,
        knowns), ``fault_equations``, ``model`` (``redundancy``,
        ``over_determined``, ``just_determined``, ``under_determined``,
        ``detectable``, ``isolable`` fault -> fault -> bool),
        ``residuals`` (name -> sensor, observer, equations), ``signature_matrix``
        (residual -> fault -> 0/1), ``residual_isolable`` (fault -> fault ->
        bool: a residual sees the first and not the second), ``columns_differ``,
        ``not_told_apart`` (groups of equal columns), ``table`` (fault ->
        ``all_fire``, ``possible``), ``table_isolates`` and ``notes``.

    Raises
    ------
    ConfigError
        An injected signal is not among :data:`FAULTS`.
    """
    model = vehicle_structure()
    dm = dm_decomposition(model)
    res = residual_equations()
    fsm = fault_signature_matrix(model, res)
    injected = list(dict.fromkeys(injected))
    unknown = [f for f in injected if f not in FAULTS]
    if unknown:
        raise ConfigError(f"isolability: no fault of the structural model on {unknown}; expected among {list(FAULTS)}")
    model_iso, res_iso = isolability_matrix(model), signature_isolability(fsm)
    groups, decisions = identical_columns(fsm), table_decisions(fsm)
    return {
        "faults": list(next(iter(fsm.values()))),
        "injected": injected,
        "equations": {e: {"statement": model.text[e], "unknowns": list(model.unknowns[e]),
                          "knowns": list(model.knowns.get(e, ()))} for e in model.equations},
        "fault_equations": {f: list(eqs) for f, eqs in model.faults.items()},
        "model": {"redundancy": dm.redundancy, "over_determined": list(dm.over),
                  "just_determined": list(dm.just), "under_determined": list(dm.under),
                  "detectable": list(detectable_faults(model)), "isolable": model_iso},
        "residuals": {r: {"sensor": RESIDUALS[r][0], "observer": RESIDUALS[r][1], "equations": list(eqs)}
                      for r, eqs in res.items()},
        "signature_matrix": fsm,
        "residual_isolable": res_iso,
        "columns_differ": columns_differ(fsm),
        "not_told_apart": [list(g) for g in groups],
        "table": decisions,
        "table_isolates": table_isolation(decisions),
        "notes": _sentences(fsm, model_iso, res_iso, groups, decisions),
    }
