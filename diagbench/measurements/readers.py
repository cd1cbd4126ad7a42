"""The format readers by name (:data:`READERS`): text formats in :mod:`.text_formats`, binary ones in
:mod:`.binary_formats`, each returning a :class:`~.raw_table.RawTable` in file units."""
from __future__ import annotations

from typing import Callable

from diagbench.measurements.binary_formats import read_mat_table, read_mdf_table, read_npy_dir
from diagbench.measurements.raw_table import RawTable
from diagbench.measurements.text_formats import read_csv_table, read_vbo_table

__all__ = ["READERS"]

#: format name -> reader(path, mapping, progress=None) -> RawTable (``progress(done, total)`` as it reads)
READERS: dict[str, Callable[..., RawTable]] = {
    "csv": read_csv_table, "vbo": read_vbo_table, "mdf": read_mdf_table, "mat": read_mat_table,
    "npy": read_npy_dir,
}
