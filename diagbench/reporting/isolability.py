"""The isolability report: the terminal text, ``isolability.md`` and ``isolability.json``, and the run report's section.

Reads the plain data of :func:`~diagbench.diagnosis.isolability.isolability_analysis`
(and, optionally, :func:`~diagbench.studies.regimes.minimal_detectable_regimes`);
computes nothing.  Each table is built once as rows of strings and drawn
either aligned for a terminal or as Markdown.
"""
from __future__ import annotations

import json
from pathlib import Path

from diagbench.core.signals import DISPLAY_UNITS, SENSORS
from diagbench.reporting.outputs import atomic_output_dir

__all__ = ["isolability_tables", "isolability_text", "isolability_markdown", "isolability_section",
           "write_isolability_outputs"]


def _pairs(matrix: dict) -> list:
    faults = list(matrix)
    return [[fi, *("-" if fi == fj else str(int(matrix[fi][fj])) for fj in faults)] for fi in faults]


def isolability_tables(analysis: dict, regimes: dict | None = None) -> list:
    """The report's tables as ``(title, header, rows)`` of strings.

    Parameters
    ----------
    analysis : dict
        From :func:`~diagbench.diagnosis.isolability.isolability_analysis`.
    regimes : dict, optional
        From :func:`~diagbench.studies.regimes.minimal_detectable_regimes`.

    Returns
    -------
    list of tuple
        ``(title, header list, rows list of lists)``.
    """
    faults = analysis["faults"]
    mark = {f: f + ("*" if f in analysis["injected"] else "") for f in faults}
    fsm = analysis["signature_matrix"]
    out = [("Fault signature matrix (1 = the fault enters an equation the residual uses)",
            ["residual", "compares", *(mark[f] for f in faults)],
            [[r, f"{v['sensor']} vs {v['observer']} observer", *(str(fsm[r][f]) for f in faults)]
             for r, v in analysis["residuals"].items()]),
           ("Residual set: row isolable from column (1 = a residual sees the row fault and not the column one)",
            ["fault", *faults], _pairs(analysis["residual_isolable"])),
           ("Signature table (paper Table 2) on each fault's column",
            ["fault", "all its residuals fire", "part of them fire", "isolated from"],
            [[f, d["all_fire"], ", ".join(d["possible"]),
              ", ".join(g for g in faults if analysis["table_isolates"][f][g]) or "-"]
             for f, d in analysis["table"].items()]),
           (f"Model structure: row isolable from column (1 = the row fault is detectable without the column "
            f"fault's equations; redundancy {analysis['model']['redundancy']}, detectable: "
            f"{', '.join(analysis['model']['detectable'])})", ["fault", *faults], _pairs(analysis["model"]["isolable"]))]
    if regimes:
        unit = {s: DISPLAY_UNITS[s] for s in SENSORS}
        out.append((f"Minimal detectable (isolated) bias, {regimes['method']} method, fault-free steady cornering at "
                    f"{regimes['speed'] * 3.6:.0f} km/h, {regimes['quantile']:.0%} of the instants "
                    "(- = false alarms without a fault)",
                    ["a_y [m/s^2]", "reached", *(f"{s} [{unit[s].ascii}]" for s in SENSORS)],
                    [[f"{row['ay']:g}", f"{row['ay_reached']:.2f}", *("-" if row["bias"][s] is None else f"{row['bias'][s] * unit[s].scale:.2f}"
                                         for s in SENSORS)] for row in regimes["rows"]]))
    return out


def _aligned(header, rows) -> list:
    w = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
    return ["  ".join(str(c).ljust(n) for c, n in zip(line, w)).rstrip() for line in (header, *rows)]


def _head(analysis: dict, name: str) -> str:
    inj = ", ".join(analysis["injected"]) or "none"
    return (f"{name}: isolability from the model's structure ({len(analysis['equations'])} equations, "
            f"{len({x for e in analysis['equations'].values() for x in e['unknowns']})} unknowns); "
            f"faults injected by the scenario (*): {inj}")


def isolability_text(analysis: dict, name: str, regimes: dict | None = None) -> str:
    """The terminal report of ``diagbench isolability``.

    Parameters
    ----------
    analysis : dict
        From :func:`~diagbench.diagnosis.isolability.isolability_analysis`.
    name : str
        The scenario's name.
    regimes : dict, optional
        From :func:`~diagbench.studies.regimes.minimal_detectable_regimes`.

    Returns
    -------
    str
    """
    lines = [_head(analysis, name), ""]
    for title, header, rows in isolability_tables(analysis, regimes):
        lines += [title, *_aligned(header, rows), ""]
    lines += ["Notes:", *(f"- {n}" for n in analysis["notes"])]
    return "\n".join(lines) + "\n"


def _md_table(header, rows) -> list:
    def row(cells):
        return "| " + " | ".join(str(c).replace("*", "\\*") for c in cells) + " |"

    return [row(header), "|" + "---|" * len(header), *(row(r) for r in rows)]


def isolability_section(analysis: dict, regimes: dict | None = None, level: int = 2) -> list:
    """Markdown lines of the isolability tables and notes (the run report's section).

    Parameters
    ----------
    analysis : dict
        From :func:`~diagbench.diagnosis.isolability.isolability_analysis`.
    regimes : dict, optional
        From :func:`~diagbench.studies.regimes.minimal_detectable_regimes`.
    level : int
        Heading level of the section (its tables one below).

    Returns
    -------
    list of str
    """
    h = "#" * level
    lines = [f"{h} Isolability (from the model's structure)", "",
             "Which faults each residual can see (the equations it uses), which pairs the residual set and the "
             "signature table tell apart; `*` marks the faults this scenario injects.  `diagbench isolability` "
             "prints the same, with the equations.", ""]
    for title, header, rows in isolability_tables(analysis, regimes):
        lines += [f"{h}# {title}", "", *_md_table(header, rows), ""]
    lines += [*(f"- {n}" for n in analysis["notes"]), ""]
    return lines


def isolability_markdown(analysis: dict, name: str, regimes: dict | None = None) -> str:
    """``isolability.md``: the tables, the notes and the structural model's equations.

    Parameters
    ----------
    analysis : dict
        From :func:`~diagbench.diagnosis.isolability.isolability_analysis`.
    name : str
        The scenario's name.
    regimes : dict, optional
        From :func:`~diagbench.studies.regimes.minimal_detectable_regimes`.

    Returns
    -------
    str
    """
    lines = [f"# diagbench isolability: {name}", "", _head(analysis, name), "",
             *isolability_section(analysis, regimes), "## The structural model", "",
             *_md_table(["equation", "statement", "unknowns", "knowns", "faults"],
                        [[e, v["statement"], " ".join(v["unknowns"]), " ".join(v["knowns"]) or "-",
                          " ".join(f for f, eqs in analysis["fault_equations"].items() if e in eqs) or "-"]
                         for e, v in analysis["equations"].items()]), ""]
    return "\n".join(lines)


def write_isolability_outputs(analysis: dict, name: str, out, regimes: dict | None = None,
                              force: bool = False) -> None:
    """Write ``isolability.json`` and ``isolability.md`` into ``out``, whole or not at all.

    Parameters
    ----------
    analysis : dict
        From :func:`~diagbench.diagnosis.isolability.isolability_analysis`.
    name : str
        The scenario's name.
    out : str or Path
        Output folder (:class:`~diagbench.reporting.outputs.atomic_output_dir`).
    regimes : dict, optional
        From :func:`~diagbench.studies.regimes.minimal_detectable_regimes`.
    force : bool
        Replace an existing output folder diagbench wrote.
    """
    data = {"scenario": name, **analysis, "minimal_detectable": regimes}
    with atomic_output_dir(Path(out), force=force) as tmp:
        (tmp / "isolability.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        (tmp / "isolability.md").write_text(isolability_markdown(analysis, name, regimes), encoding="utf-8")
