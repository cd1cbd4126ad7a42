"""Structural analysis of a model: matching, Dulmage-Mendelsohn decomposition, detectability, isolability.

A structural model (:class:`StructuralModel`) says only which unknowns each
equation contains, which known signals it reads and which faults enter it; no
parameter values.  Differential constraints ``dx = d/dt x`` are ordinary
equations in ``dx`` and ``x`` (mixed causality, as the Fault Diagnosis Toolbox
of Frisk et al. treats them in its structural analysis).

With a maximum matching of equations to unknowns (:func:`maximum_matching`,
augmenting paths), the Dulmage-Mendelsohn decomposition (:func:`dm_decomposition`)
splits the equations into

    M+  over-determined: reached by alternating paths from an unmatched equation
    M-  under-determined: reached by alternating paths from an unmatched unknown
    M0  just-determined: the rest

and the structural redundancy of a set of equations is ``|M| - nu(M)``
(``nu`` the size of a maximum matching).  Definitions (Krysander, Frisk):

- a fault is *structurally detectable* iff it enters an equation of ``M+``;
- ``f_i`` is *structurally isolable* from ``f_j`` iff ``f_i`` is detectable in the
  model without the equations ``f_j`` enters (:func:`isolability_matrix`);
- from a fault signature matrix (residual x fault), ``f_i`` is isolable from
  ``f_j`` iff some residual is sensitive to ``f_i`` and not to ``f_j``
  (:func:`signature_isolability`); two faults whose columns are equal cannot be
  told apart by those residuals at all.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from diagbench.core.errors import ConfigError

__all__ = [
    "StructuralModel",
    "DMDecomposition",
    "maximum_matching",
    "dm_decomposition",
    "structural_redundancy",
    "detectable_faults",
    "isolability_matrix",
    "signature_isolability",
    "identical_columns",
]


@dataclass(frozen=True)
class StructuralModel:
    """Which unknowns, knowns and faults each equation holds.

    Parameters
    ----------
    unknowns : dict equation -> tuple of str
        The unknown variables of each equation, in equation order (states,
        their derivatives and internal signals).
    knowns : dict equation -> tuple of str
        The known (measured or commanded) signals each equation reads.
    faults : dict fault -> tuple of str
        The equations each fault enters.
    text : dict equation -> str
        A one-line statement of each equation.
    """

    unknowns: Mapping[str, tuple]
    knowns: Mapping[str, tuple] = field(default_factory=dict)
    faults: Mapping[str, tuple] = field(default_factory=dict)
    text: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        for f, eqs in self.faults.items():
            bad = [e for e in eqs if e not in self.unknowns]
            if bad or not eqs:
                raise ConfigError(f"structural model: fault {f!r} enters unknown equations {bad or '(none)'}")
        for e in self.knowns:
            if e not in self.unknowns:
                raise ConfigError(f"structural model: knowns of unknown equation {e!r}")

    @property
    def equations(self) -> tuple:
        """The equation names, in order."""
        return tuple(self.unknowns)

    @property
    def variables(self) -> tuple:
        """The unknown variables, in order of first appearance."""
        return tuple(dict.fromkeys(x for xs in self.unknowns.values() for x in xs))

    def without(self, equations) -> "StructuralModel":
        """The model without some equations (faults entering only those are dropped).

        Parameters
        ----------
        equations : iterable of str

        Returns
        -------
        StructuralModel
        """
        drop = set(equations)
        keep = {e: xs for e, xs in self.unknowns.items() if e not in drop}
        faults = {f: tuple(e for e in eqs if e not in drop) for f, eqs in self.faults.items()}
        return StructuralModel(keep, {e: k for e, k in self.knowns.items() if e in keep},
                               {f: eqs for f, eqs in faults.items() if eqs},
                               {e: t for e, t in self.text.items() if e in keep})


@dataclass(frozen=True)
class DMDecomposition:
    """The three parts of the Dulmage-Mendelsohn decomposition.

    Parameters
    ----------
    over, just, under : tuple of str
        Equations of ``M+``, ``M0`` and ``M-``, in model order.
    over_unknowns, just_unknowns, under_unknowns : tuple of str
        Unknowns of ``X+``, ``X0`` and ``X-``.
    matching : dict equation -> unknown
        The maximum matching the parts were built from.
    """

    over: tuple
    just: tuple
    under: tuple
    over_unknowns: tuple
    just_unknowns: tuple
    under_unknowns: tuple
    matching: dict

    @property
    def redundancy(self) -> int:
        """Structural redundancy ``|M+| - |X+|`` (= ``|M| - nu(M)``)."""
        return len(self.over) - len(self.over_unknowns)


def maximum_matching(unknowns: Mapping[str, tuple]) -> dict:
    """A maximum matching of equations to unknowns (augmenting paths, Kuhn's algorithm).

    Parameters
    ----------
    unknowns : dict equation -> iterable of str
        The unknowns of each equation.

    Returns
    -------
    dict equation -> unknown
        Each matched equation and its unknown; no unknown appears twice.
    """
    var_of = {}  # unknown -> equation
    for e in unknowns:
        seen = set()
        stack = [(e, iter(unknowns[e]))]  # depth-first search for an augmenting path from e
        path = []  # (equation, unknown) pairs to re-match if the search succeeds
        while stack:
            eq, it = stack[-1]
            x = next((v for v in it if v not in seen), None)
            if x is None:
                stack.pop()
                if path:
                    path.pop()
                continue
            seen.add(x)
            path.append((eq, x))
            if x not in var_of:
                for pe, px in path:
                    var_of[px] = pe
                break
            stack.append((var_of[x], iter(unknowns[var_of[x]])))
    return {e: x for x, e in var_of.items()}


def _alternating(start, step, matched):
    """Nodes reached from ``start`` by alternating paths: ``step`` an edge, ``matched`` back along the matching."""
    seen_a, seen_b, todo = set(start), set(), list(start)
    while todo:
        for b in step(todo.pop()):
            if b not in seen_b:
                seen_b.add(b)
                a = matched.get(b)
                if a is not None and a not in seen_a:
                    seen_a.add(a)
                    todo.append(a)
    return seen_a, seen_b


def dm_decomposition(model: StructuralModel | Mapping[str, tuple]) -> DMDecomposition:
    """The Dulmage-Mendelsohn decomposition (module docstring) from a maximum matching.

    Parameters
    ----------
    model : StructuralModel or dict equation -> tuple of unknowns

    Returns
    -------
    DMDecomposition
    """
    unknowns = model.unknowns if isinstance(model, StructuralModel) else model
    eqs = tuple(unknowns)
    xs = tuple(dict.fromkeys(x for e in eqs for x in unknowns[e]))
    m = maximum_matching(unknowns)
    eq_of = {x: e for e, x in m.items()}
    has = {x: [e for e in eqs if x in unknowns[e]] for x in xs}
    over_e, over_x = _alternating([e for e in eqs if e not in m], lambda e: unknowns[e], eq_of)
    under_x, under_e = _alternating([x for x in xs if x not in eq_of], lambda x: has[x], m)
    just_e = set(eqs) - over_e - under_e
    just_x = set(xs) - over_x - under_x

    def order(items, s):
        return tuple(i for i in items if i in s)

    return DMDecomposition(order(eqs, over_e), order(eqs, just_e), order(eqs, under_e), order(xs, over_x),
                           order(xs, just_x), order(xs, under_x), m)


def structural_redundancy(unknowns: Mapping[str, tuple]) -> int:
    """``|M| - nu(M)``: equations less the size of a maximum matching.

    Parameters
    ----------
    unknowns : dict equation -> iterable of str

    Returns
    -------
    int
    """
    return len(unknowns) - len(maximum_matching(unknowns))


def detectable_faults(model: StructuralModel) -> tuple:
    """The structurally detectable faults: those entering an equation of ``M+``.

    Parameters
    ----------
    model : StructuralModel

    Returns
    -------
    tuple of str
        In the model's fault order.
    """
    over = set(dm_decomposition(model).over)
    return tuple(f for f, eqs in model.faults.items() if over & set(eqs))


def isolability_matrix(model: StructuralModel) -> dict:
    """Structural isolability: ``im[fi][fj]`` is True iff ``fi`` is isolable from ``fj``.

    ``fi`` is isolable from ``fj`` iff ``fi`` is detectable in the model with
    the equations of ``fj`` removed; a fault is never isolable from itself.

    Parameters
    ----------
    model : StructuralModel

    Returns
    -------
    dict fault -> dict fault -> bool
    """
    faults = tuple(model.faults)
    im = {fi: {fj: False for fj in faults} for fi in faults}
    for fj in faults:
        seen = set(detectable_faults(model.without(model.faults[fj])))
        for fi in faults:
            im[fi][fj] = fi != fj and fi in seen
    return im


def signature_isolability(fsm: Mapping[str, Mapping[str, int]]) -> dict:
    """Isolability from a fault signature matrix: ``fi`` from ``fj`` iff a residual sees ``fi`` and not ``fj``.

    Parameters
    ----------
    fsm : dict residual -> dict fault -> 0 or 1

    Returns
    -------
    dict fault -> dict fault -> bool
        False on the diagonal.
    """
    faults = tuple(next(iter(fsm.values()))) if fsm else ()
    return {fi: {fj: any(row[fi] and not row[fj] for row in fsm.values()) for fj in faults} for fi in faults}


def identical_columns(fsm: Mapping[str, Mapping[str, int]]) -> list:
    """Groups of two or more faults with equal columns: no residual of the set tells them apart.

    Parameters
    ----------
    fsm : dict residual -> dict fault -> 0 or 1

    Returns
    -------
    list of tuple of str
        Each group in fault order.
    """
    faults = tuple(next(iter(fsm.values()))) if fsm else ()
    groups = {}
    for f in faults:
        groups.setdefault(tuple(int(row[f]) for row in fsm.values()), []).append(f)
    return [tuple(g) for g in groups.values() if len(g) > 1]
