"""The marker of every output folder diagbench writes (:data:`MARKER`) and the command line it names.

``DIR/.diagbench-output`` is a small JSON file naming the diagbench version and the command that
wrote the folder; ``--force`` replaces only a folder that holds it (:func:`is_diagbench_output`).
"""
from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

from diagbench.reporting.outputs_write import write_atomic

__all__ = ["MARKER", "LEGACY_SWEEP", "set_command", "command_text", "write_marker", "is_diagbench_output"]

#: the file every output folder diagbench writes holds (``--force`` replaces only such a folder)
MARKER = ".diagbench-output"
#: a sweep folder of a diagbench older than the marker: its manifest and parts (still recognised)
LEGACY_SWEEP = ("study.json", "parts")

_COMMAND: list = []


def set_command(argv) -> None:
    """Record the command line written into the markers of this process's output folders.

    Parameters
    ----------
    argv : list of str
        Arguments without the program name (``main``'s ``argv``).
    """
    _COMMAND[:] = ["diagbench", *[str(a) for a in argv]]


def command_text() -> str:
    """The command line of this process, as written into markers and lock files (:func:`set_command`).

    Returns
    -------
    str
    """
    return shlex.join(_COMMAND or [Path(sys.argv[0]).name or "python", *sys.argv[1:]])


def write_marker(folder, command: str | None = None) -> Path:
    """Write :data:`MARKER` into ``folder`` (the version and the command that wrote it).

    Parameters
    ----------
    folder : str or Path
    command : str, optional
        Default: this process's command line (:func:`set_command`).

    Returns
    -------
    Path
    """
    from diagbench import __version__

    doc = {"written_by": "diagbench", "version": __version__, "command": command or command_text()}
    path = Path(folder) / MARKER
    write_atomic(path, json.dumps(doc) + "\n")
    return path


def is_diagbench_output(folder) -> bool:
    """Whether ``folder`` was written by diagbench (it holds :data:`MARKER`, or is an older sweep folder).

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    bool
    """
    folder = Path(folder)
    marker = folder / MARKER
    if marker.is_file() and not marker.is_symlink():
        return True
    manifest, parts = (folder / n for n in LEGACY_SWEEP)
    return manifest.is_file() and parts.is_dir()
