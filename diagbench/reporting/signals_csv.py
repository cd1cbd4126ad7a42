"""``signals.csv`` of ``run`` and ``diagnose``: every signal a column, the decision by name, 9 significant digits."""
from __future__ import annotations

import csv
import io

import numpy as np

from diagbench.diagnosis.residuals import DECISIONS

__all__ = ["named_decisions", "csv_text"]


def named_decisions(signals: dict) -> dict:
    """``signals`` with the ``decision`` column as names (:data:`~diagbench.diagnosis.residuals.DECISIONS`).

    Parameters
    ----------
    signals : dict
        Column name -> values; a ``decision`` column holds decision codes.

    Returns
    -------
    dict
        The same columns, ``decision`` as names (``signals`` itself without one).
    """
    if "decision" in signals:
        codes = np.asarray(signals["decision"]).astype(int)
        signals = {**signals, "decision": [DECISIONS[c] for c in codes]}
    return signals


def csv_text(signals: dict) -> str:
    """The CSV text of ``signals``: a header of the column names, floats with 9 significant digits.

    Parameters
    ----------
    signals : dict
        Column name -> values, all of one length.

    Returns
    -------
    str
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(signals)
    w.writerow(names)
    cols = [np.asarray(signals[n]) for n in names]
    for row in zip(*cols):
        w.writerow([f"{x:.9g}" if isinstance(x, (float, np.floating)) else str(x) for x in row])
    return buf.getvalue()
