"""Output folders (``--out DIR``) written whole: :class:`atomic_output_dir`; the overview of ``outputs_*``.

Every command that writes a folder goes through these modules:

* :func:`~diagbench.reporting.outputs_check.check_output` refuses, before any
  work, a place that must never be replaced: an empty path, a file, an
  unwritable place, the working folder or the home folder (or a folder above
  them), a folder that holds an input, an existing non-empty folder without
  ``force``, and with ``force`` a folder that diagbench did not write (it has
  no :data:`~diagbench.reporting.outputs_marker.MARKER` file).
* :class:`~diagbench.reporting.outputs_claim.claim_output` claims the folder
  for this process: an exclusive create of a lock file beside it
  (:data:`~diagbench.reporting.outputs_claim.LOCK_SUFFIX`), held (``flock``)
  until the command ends.  A second process is refused at once ("DIR is being
  written by another diagbench process (pid N)"); the lock of a process that
  died (killed, power loss) is recognised and taken over.  Re-entrant within
  one process.
* :class:`atomic_output_dir` (this module) stages the files in a hidden folder
  next to ``DIR``, writes the marker, syncs every file and the folder to disk
  and only then puts the staging folder in place of ``DIR``;
  :func:`~diagbench.reporting.outputs_write.write_atomic`, the one atomic file
  writer, does the same for one file (a sweep folder's files).

The marker (``DIR/.diagbench-output``, :mod:`~diagbench.reporting.outputs_marker`)
is a small JSON file naming the diagbench version and the command that wrote the folder.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from diagbench.reporting.outputs_check import check_output
from diagbench.reporting.outputs_claim import claim_output, hidden_prefix
from diagbench.reporting.outputs_marker import write_marker
from diagbench.reporting.outputs_write import current_umask, fsync_dir, fsync_tree

__all__ = ["atomic_output_dir"]


class atomic_output_dir:
    """Context manager: write into a staging folder, put it in place of ``out`` on success only.

    ``with atomic_output_dir(out) as tmp:`` claims ``out`` (:class:`claim_output`)
    and gives the staging folder, a new hidden folder next to ``out``
    (``.<name>.diagbench-staging-*``).  On success the marker (:data:`MARKER`) is added, every file and the folder
    are synced to disk, and the staging folder becomes ``out``: a new folder,
    or (``force``) the whole old folder is replaced, so no stale file of an
    older run stays beside the new ones.  On an exception (Ctrl-C included)
    nothing in ``out`` changes.  The staging folder never outlives the call;
    what a writer killed with SIGKILL left (its staging folder, an older
    ``out`` it had moved aside) is cleaned up, or put back, by the next one.

    Parameters
    ----------
    out : str or Path
        The output folder.
    force : bool
        Replace an existing non-empty folder written by diagbench (see :func:`check_output`).
    command : str, optional
        The command written into the marker (default this process's command line).

    Raises
    ------
    ConfigError
        On entry, as :func:`check_output` and :class:`claim_output`.
    """

    def __init__(self, out, force: bool = False, command: str | None = None):
        self.out = Path(out)
        self.force = bool(force)
        self.command = command

    def __enter__(self) -> Path:
        check_output(self.out, force=self.force)
        self.claim = claim_output(self.out).acquire()
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
            check_output(self.out, force=self.force)  # as it is now that it is ours
            self.tmp = Path(tempfile.mkdtemp(prefix=self._prefix("staging"), dir=self.out.parent))
        except BaseException:
            self.claim.release()
            raise
        return self.tmp

    def _prefix(self, kind: str) -> str:
        return hidden_prefix(self.out, kind)

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is not None:
                shutil.rmtree(self.tmp, ignore_errors=True)
                return False
            self._commit()
        finally:
            self.claim.release()
        return False

    def _commit(self) -> None:
        old = None
        try:
            write_marker(self.tmp, self.command)
            os.chmod(self.tmp, 0o777 & ~current_umask())  # a folder as mkdir would make it, not mkdtemp's 0700
            fsync_tree(self.tmp)
            if self.out.exists():
                old = Path(tempfile.mkdtemp(prefix=self._prefix("old"), dir=self.out.parent))
                os.replace(self.out, old / "out")
            os.replace(self.tmp, self.out)
            fsync_dir(self.out.parent)
        except BaseException:
            if old is not None and not self.out.exists():
                os.replace(old / "out", self.out)  # put the old folder back
            raise
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
