"""Validation of an output folder (``--out DIR``) before any work: :func:`check_output`."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from diagbench.core.errors import ConfigError
from diagbench.reporting.outputs_marker import LEGACY_SWEEP, MARKER, is_diagbench_output

__all__ = ["check_output"]


def _protected(res: Path) -> str | None:
    """Why the resolved folder ``res`` may never be an output folder (or None)."""
    places = []
    try:
        places.append(("the current folder", Path.cwd().resolve()))
    except OSError:  # pragma: no cover - the working folder was removed
        pass
    home = os.path.expanduser("~")
    if home and home != "~":
        places.append(("your home folder", Path(home).resolve()))
    for what, p in places:
        if res == p:
            return f"is {what}"
    if res == Path(res.anchor):
        return "is the root of the file system"
    for what, p in places:
        if res in p.parents:
            return f"holds {what} ({p})"
    return None


def check_output(out, inputs=(), force: bool = False, resumable: bool = False) -> Path:
    """Validate an output folder before any work.

    Parameters
    ----------
    out : str or Path
        The output folder (``--out``).
    inputs : iterable of str or Path
        Every file the command reads (scenario, study, vehicle, data, mapping, baseline).
    force : bool
        Allow an existing non-empty folder that diagbench wrote (it is then
        replaced whole, or a sweep starts again: ``--force``).
    resumable : bool
        A sweep folder: an existing folder holding a sweep (``study.json``) is
        accepted without ``force`` (it is continued; :func:`~diagbench.studies.run_sweep`
        checks that it is the same study).

    Returns
    -------
    Path

    Raises
    ------
    ConfigError
        An empty path, a file in the way, a place that cannot be written, the
        working or home folder (or one above them), a folder that holds an
        input, a non-empty folder without ``force`` (for a sweep: one that
        holds no sweep), or with ``force`` a folder without :data:`MARKER`.
    """
    if out is None or not str(out).strip():
        raise ConfigError("--out: give an output folder (an empty path would write into the working directory)")
    out = Path(out)
    res = out.resolve()
    why = _protected(res)
    if why:
        raise ConfigError(f"{out}: --out {why}; diagbench replaces its --out folder whole: give a new folder "
                          "for the outputs")
    for anc in [out, *out.parents]:
        if anc.exists() and not anc.is_dir():
            what = "a file of that name exists" if anc == out else f"'{anc}' is a file, not a folder"
            raise ConfigError(f"{out}: --out must be a folder, but {what}")
        if anc.exists():
            try:  # a probe, not os.access: root passes access() on read-only mounts such as /proc
                os.rmdir(tempfile.mkdtemp(prefix=".diagbench-probe-", dir=anc))
            except OSError:
                raise ConfigError(f"{out}: --out cannot be created: '{anc}' is not writable") from None
            break
    for f in inputs:
        if f is None:
            continue
        p = Path(f).resolve()
        if p == res or res in p.parents:
            raise ConfigError(f"{out}: --out holds the input {f}; the outputs would replace or remove it: "
                              "choose another folder")
    if not (out.is_dir() and any(out.iterdir())):
        return out
    if force:
        if not is_diagbench_output(out):
            raise ConfigError(f"{out} was not written by diagbench (no {MARKER}); refusing to replace it: move or "
                              "delete it yourself, or choose another --out")
        return out
    if resumable:
        if (out / LEGACY_SWEEP[0]).is_file():
            return out  # a sweep: continued if it is the same study (run_sweep compares them)
        raise ConfigError(f"{out}: --out exists and is not empty and holds no sweep; choose a new folder, "
                          "or --force to start again")
    raise ConfigError(f"{out}: --out exists and is not empty; choose a new folder, or --force to replace it whole")
