"""The ``data`` document of the result files: what the loader and the model inputs did to the logs."""
from __future__ import annotations

from pathlib import Path

__all__ = ["loader_doc"]


def loader_doc(ms, inp) -> dict:
    """``data``: what the loader and the model inputs did to the log(s), for the JSON and the report.

    Parameters
    ----------
    ms : list of Measurement
        The logs as loaded.
    inp : ModelInputs
        The model inputs of all of them (its segments, findings and log times).

    Returns
    -------
    dict
        ``findings`` (prefixed by the log's name when there are several), ``segments``
        (``log``, ``t0``, ``t1``, ``duration``, ``samples``), ``dropped``, ``quality``,
        ``held`` and ``invalid`` (per log name).
    """
    many = len(ms) > 1
    findings = [f"{Path(m.source).name}: {f}" if many else str(f) for m in ms for f in m.findings]
    findings += list(inp.findings)
    segs = [{"log": Path(inp.logs[int(inp.log_index[a])]).name, "t0": float(inp.log_time[a]),
             "t1": float(inp.log_time[b - 1]), "duration": float((b - a) * inp.dt), "samples": int(b - a)}
            for a, b in inp.segments]
    dropped = [{**d.to_dict(), "log": Path(m.source).name} for m in ms for d in getattr(m, "dropped", [])]
    return {"findings": findings, "segments": segs, "dropped": dropped,
            "quality": [m.quality.to_dict() for m in ms],
            "held": {Path(m.source).name: {k: h.to_dict() for k, h in m.held.items()} for m in ms},
            "invalid": {Path(m.source).name: dict(m.invalid) for m in ms}}
