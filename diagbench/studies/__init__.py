"""Studies at scale: sweeps over scenario axes, threshold tuning, study reports.

``diagbench sweep STUDY.yaml --out DIR`` and ``diagbench tune STUDY.yaml --out
DIR`` are thin layers over :func:`load_study`, :func:`sweep` (also named ``run_sweep``) and
:func:`tune`.
"""
from __future__ import annotations

from diagbench.studies.study import RunSpec, Study
from diagbench.studies.studyfile import load_study, study_from_dict

__all__ = ["Study", "RunSpec", "load_study", "study_from_dict", "sweep", "run_sweep", "tune", "load_sweep"]


def __getattr__(name):
    if name in ("sweep", "run_sweep", "load_sweep"):
        from diagbench.studies import runner

        return getattr(runner, name)
    if name == "tune":
        from diagbench.studies.tune import tune

        return tune
    raise AttributeError(name)
