"""Text logs read in blocks of whole lines, and the numbers of a block parsed at once.

A text log is never read whole into memory: :func:`text_blocks` reads it :data:`CHUNK_BYTES` at a time,
cut after the last line end of each read, decodes each block and splits it into lines exactly as the
whole text would be (``str.splitlines``: a block ends after a ``\\n``, so no line end is split), numbering
the lines from 1 across blocks, and says after each block how many bytes it has read (the progress
display).  A file that is not UTF-8 is read as Latin-1 from the start, as a whole read would decide
(:class:`NotUtf8` asks the caller to start again).  A UTF-16 file (its byte-order mark) is read whole.

:func:`parse_block` turns the data lines of a block into a float array with numpy's C reader
(``np.loadtxt``) when every cell is a plain number, and otherwise says so (``None``): the caller then
splits and converts cell by cell, which names the first bad cell.  Both agree on every cell both read
(correctly rounded decimal to binary conversion).
"""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from diagbench.core.errors import DataError

__all__ = ["CHUNK_BYTES", "NotUtf8", "text_blocks", "drain", "content_lines", "parse_block", "Columns", "cell_error"]

#: bytes read at a time from a text log (a block is cut after the last line end of each read)
CHUNK_BYTES = 4 << 20
_HEAD = 8192  #: bytes judged by the binary-file check


class NotUtf8(Exception):
    """The file is not UTF-8: read it again as Latin-1."""


def text_blocks(path: Path, check: Callable, encoding: str = "utf-8", progress: Callable | None = None,
                chunk: int | None = None) -> Iterator[tuple[int, list]]:
    """The lines of a text file, a block at a time.

    Parameters
    ----------
    path : Path
    check : callable
        ``check(path, head)`` with the file's first 8 kB (refuses a binary file).
    encoding : {"utf-8", "latin-1"}
        ``"utf-8"`` (a BOM at the start is dropped) raises :class:`NotUtf8` at the first block that is not.
    progress : callable, optional
        ``progress(bytes_read, file_size)`` before the first block and after each one.
    chunk : int, optional
        Bytes per read (default :data:`CHUNK_BYTES`).

    Yields
    ------
    (int, list of str, str)
        The number of the block's first line (from 1), its lines and its text.
    """
    size = path.stat().st_size
    chunk = max(1, min(int(chunk or CHUNK_BYTES), size + 1))
    with path.open("rb") as f:
        head = f.read(_HEAD)
        if progress:
            progress(0, size)
        if head[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 with its byte-order mark ("Unicode text" exports)
            raw = head + f.read()
            try:
                text = raw.decode("utf-16")
            except UnicodeDecodeError:
                check(path, raw)
                text = _decode(raw, encoding, True)
            if progress:
                progress(size, size)
            yield 1, text.splitlines(), text
            return
        check(path, head)
        f.seek(0)
        line, done, first, rest = 1, 0, True, b""
        while True:
            data = f.read(chunk)
            cut = data.rfind(b"\n") + 1 if data else len(data)
            if data and not cut:
                rest += data
                continue
            block, rest = rest + data[:cut], data[cut:]
            if not block and not data:
                break
            text = _decode(block, encoding, first)
            lines = text.splitlines()
            done += len(block)
            if progress:
                progress(done, size)
            yield line, lines, text
            line, first = line + len(lines), False


def drain(blocks) -> None:
    """Read the rest of the blocks (a UTF-8 read raises :class:`NotUtf8` if the rest of the file is not).

    Parameters
    ----------
    blocks : iterator
        From :func:`text_blocks`.
    """
    for _ in blocks:
        pass


def _decode(raw: bytes, encoding: str, first: bool) -> str:
    if encoding == "latin-1":
        return raw.decode("latin-1")
    try:
        return raw.decode("utf-8-sig" if first else "utf-8")
    except UnicodeDecodeError:
        raise NotUtf8() from None


def content_lines(start: int, lines: list, comments: bool = True) -> tuple[list, np.ndarray]:
    """The lines that carry data (not blank, not a ``#`` comment when ``comments``) and their numbers.

    Parameters
    ----------
    start : int
        Number of the first line.
    lines : list of str
    comments : bool
        Lines starting with ``#`` are comments.

    Returns
    -------
    (list of str, int ndarray)
    """
    keep = [i for i, s in enumerate(lines) if s.strip() and not (comments and s.lstrip().startswith("#"))]
    return [lines[i] for i in keep], np.asarray(keep, dtype=int) + start


def parse_block(lines: list, ncols: int, delimiter: str | None) -> np.ndarray | None:
    """The numbers of lines (rows x ``ncols``), or None when a line is blank or a comment, a cell is not a
    plain number or a row has another number of fields (the caller then finds which, cell by cell).

    Parameters
    ----------
    lines : list of str
    ncols : int
        Fields per line.
    delimiter : str or None
        None: white space.

    Returns
    -------
    ndarray (len(lines), ncols) or None
    """
    if not lines:
        return np.empty((0, ncols))
    if delimiter is not None and '"' in lines[0]:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": blank lines only
            a = np.loadtxt(lines, delimiter=delimiter, dtype=float, comments=None, ndmin=2, quotechar=None)
    except ValueError:
        return None
    return a if a.shape == (len(lines), ncols) else None


class Columns:
    """The columns of a table gathered a block at a time, joined at the end one column after the other
    (the blocks are let go as they are joined: memory stays about the table's size).

    Parameters
    ----------
    ncols : int
        Columns of the table.
    """

    def __init__(self, ncols: int):
        self.ncols, self.blocks, self.lines = ncols, [], []

    def add(self, values: np.ndarray, lines: np.ndarray) -> None:
        """A block's values (rows x columns) and the file line of each row.

        Parameters
        ----------
        values : ndarray (n, ncols)
        lines : int ndarray (n,)
        """
        if len(values):
            self.blocks.append([np.ascontiguousarray(values[:, j]) for j in range(self.ncols)])
            self.lines.append(np.asarray(lines, dtype=int))

    def finish(self) -> tuple[list, np.ndarray]:
        """The whole columns and the line of each row.

        Returns
        -------
        (list of ndarray, int ndarray)
        """
        cols = []
        for j in range(self.ncols):
            cols.append(np.concatenate([b[j] for b in self.blocks]) if self.blocks else np.empty(0))
            for b in self.blocks:
                b[j] = None
        lines = np.concatenate(self.lines) if self.lines else np.zeros(0, dtype=int)
        self.blocks, self.lines = [], []
        return cols, lines


def cell_error(path, line: int, name: str, cell: str) -> DataError:
    """The error of a cell that is not a number (``err.cell`` keeps the cell for the decimal-comma hint).

    Parameters
    ----------
    path : Path
    line : int
    name : str
        Its column.
    cell : str

    Returns
    -------
    DataError
    """
    err = DataError(f"{path}: line {line}, column '{name}': cannot read {cell.strip()!r} as a number")
    err.cell = cell
    return err
