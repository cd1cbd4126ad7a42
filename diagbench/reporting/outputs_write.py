"""Durable writes: one file written whole or not at all (:func:`write_atomic`), files and folders synced to disk.

The one atomic file writer of diagbench: a sweep's files, the ``tune`` outputs and the
marker of every output folder go through :func:`write_atomic`; whole output folders
(:class:`~diagbench.reporting.outputs.atomic_output_dir`) are synced with :func:`fsync_tree`.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["write_atomic", "fsync_tree", "fsync_dir", "current_umask"]


def fsync_dir(path) -> None:
    """Flush the folder ``path`` itself (its entries: a rename into it) to disk, where the platform can.

    Parameters
    ----------
    path : str or Path
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - a platform that cannot open folders (Windows)
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - a file system without folder sync
        pass
    finally:
        os.close(fd)


def fsync_tree(root) -> None:
    """Flush every file and folder under ``root`` (``root`` included) to disk.

    Parameters
    ----------
    root : str or Path
    """
    root = Path(root)
    for dirpath, _, files in os.walk(root):
        for name in files:
            p = Path(dirpath) / name
            if p.is_symlink() or not p.is_file():
                continue
            with open(p, "rb") as fh:
                os.fsync(fh.fileno())
        fsync_dir(Path(dirpath))


def write_atomic(path, data) -> None:
    """Write one file whole or not at all: a hidden temporary beside it, synced, then renamed over it.

    Parameters
    ----------
    path : str or Path
    data : bytes or str
        ``str`` is written as UTF-8.
    """
    path = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~current_umask())  # as open() would make it, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def current_umask() -> int:
    """This process's umask (read without changing it).

    Returns
    -------
    int
    """
    mask = os.umask(0)
    os.umask(mask)
    return mask
