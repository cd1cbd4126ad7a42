"""What every format reader returns (:class:`RawTable`, columns in file units) and the size limit each checks."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from diagbench.core.errors import DataError

__all__ = ["RawTable", "MAX_MEASUREMENT_BYTES", "check_size"]

#: largest measurement file read [bytes] (a text log is read in blocks, never whole: see .text_blocks)
MAX_MEASUREMENT_BYTES = 2 << 30


@dataclass
class RawTable:
    """What a reader returns: column data in file units, before any mapping.

    Parameters
    ----------
    columns : dict
        Name -> float array (None for a lazily loaded channel).
    units : dict
        Name -> unit string from the file.
    aliases : dict
        Other spelling (full header, long name) -> name.
    lines : ndarray, optional
        File line of each row (text formats).
    notes : list of str
        How the data were read.
    loader : callable, optional
        Lazy reader ``loader(names) -> {name: array}`` (it sets the time base).
    warnings : list of str
        Metadata of the file that could not be used (e.g. an unmatched units section).
    """

    columns: dict
    units: dict = field(default_factory=dict)
    aliases: dict = field(default_factory=dict)
    lines: np.ndarray | None = None
    notes: list = field(default_factory=list)
    loader: Callable | None = None
    warnings: list = field(default_factory=list)

    def load(self, names) -> dict:
        """Columns by name (``{name: array}``), through the lazy loader if there is one.

        Parameters
        ----------
        names : iterable of str

        Returns
        -------
        dict
        """
        if self.loader is not None:
            return self.loader(list(names))
        return {n: self.columns[n] for n in names}


def check_size(path: Path) -> None:
    """Refuse a measurement file larger than :data:`MAX_MEASUREMENT_BYTES`.

    Parameters
    ----------
    path : Path

    Raises
    ------
    DataError
        The file is larger than the limit (the message names the file, its size and the limit).
    """
    size = Path(path).stat().st_size
    if size > MAX_MEASUREMENT_BYTES:
        raise DataError(f"{path}: measurement file is {_size(size)}, larger than the {_size(MAX_MEASUREMENT_BYTES)} "
                        "limit; cut it (e.g. export a time window) first")


def _size(n: int) -> str:
    return f"{n / 2**30:.3g} GiB" if n >= 2**30 else f"{n / 2**20:.3g} MiB" if n >= 2**20 else f"{n} bytes"
