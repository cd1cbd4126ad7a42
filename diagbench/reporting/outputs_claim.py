"""The claim of an output folder by one process: a lock file beside it (:class:`claim_output`).

An exclusive create of ``.<name>.diagbench-lock`` (:data:`LOCK_SUFFIX`) beside ``DIR``,
held (``flock``) until the command ends.  A second process is refused at once ("DIR is being
written by another diagbench process (pid N)"); the lock of a process that died (killed,
power loss) is recognised and taken over, and what its writer left beside ``DIR`` is cleaned
up or put back.  Re-entrant within one process.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
from pathlib import Path

from diagbench.core.errors import ConfigError
from diagbench.reporting.outputs_marker import command_text

__all__ = ["LOCK_SUFFIX", "claim_output", "hidden_prefix"]

#: ``DIR`` is claimed by the file ``.<name>.diagbench-lock`` beside it while a command writes it
LOCK_SUFFIX = ".diagbench-lock"

_HELD: dict = {}  # lock path -> [count, fd]


def hidden_prefix(out, kind: str) -> str:
    """Name prefix of the hidden folders a writer of ``out`` makes beside it.

    Parameters
    ----------
    out : str or Path
        The output folder.
    kind : str
        ``"staging"`` (the new folder being written) or ``"old"`` (the folder it replaces, moved aside).

    Returns
    -------
    str
        ``.<name>.diagbench-<kind>-``.
    """
    return f".{Path(out).name}.diagbench-{kind}-"


def _recover(out: Path) -> None:
    """Clean up after a writer of ``out`` that was killed (the caller holds the claim: none is alive).

    Its staging folder is removed; an older ``out`` it had moved aside to replace it
    (killed between the two renames) is put back if nothing took its place.
    """
    parent = Path(out).parent
    if not parent.is_dir():
        return
    for p in sorted(parent.glob(hidden_prefix(out, "old") + "*")):
        if (p / "out").is_dir() and not Path(out).exists():
            os.replace(p / "out", out)
        shutil.rmtree(p, ignore_errors=True)
    for p in parent.glob(hidden_prefix(out, "staging") + "*"):
        shutil.rmtree(p, ignore_errors=True)


def _lock_path(out) -> Path:
    res = Path(out).resolve()
    return res.parent / f".{res.name}{LOCK_SUFFIX}"


def _flock(fd) -> bool:
    """Take the lock on ``fd`` without waiting: True if taken (or the platform has no flock)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: the pid decides
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    except OSError:  # pragma: no cover - a file system without locks (some NFS): the pid decides
        return True


def _pid_alive(pid) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    try:  # a zombie (killed, its parent has not reaped it) is dead
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (OSError, IndexError):
        return True


def _read_info(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text(encoding="utf-8") or "{}")
        return doc if isinstance(doc, dict) else {}
    except (OSError, ValueError):
        return {}


class claim_output:
    """Context manager: claim ``out`` for this process (its lock file beside it), released on exit.

    The lock file ``.<name>.diagbench-lock`` (:data:`LOCK_SUFFIX`) is made
    under a temporary name, locked (``flock``), filled with this process's
    pid and command and then linked into place, which fails if it exists: so
    exactly one process holds it.  A lock file that nobody holds any more
    (its process died: its ``flock`` is gone, or without ``flock`` its pid is
    no longer alive on this host) is taken over, and what its writer left
    beside ``out`` is cleaned up (a staging folder) or put back (an older
    ``out`` moved aside).  Claims are counted within a process (the CLI
    claims, then the writer claims again).

    Parameters
    ----------
    out : str or Path
        The output folder (it need not exist; missing parents are made).

    Raises
    ------
    ConfigError
        Another live process holds the claim, or the lock cannot be made.
    """

    def __init__(self, out):
        self.out = Path(out)
        self.path = _lock_path(out)
        self.held = False

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()
        return False

    def acquire(self) -> "claim_output":
        """Take the claim (see the class).

        Returns
        -------
        claim_output
        """
        if self.held:
            return self
        key = str(self.path)
        if key in _HELD:
            _HELD[key][0] += 1
            self.held = True
            return self
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = self._take()
        except OSError as err:
            raise ConfigError(f"{self.out}: --out cannot be claimed: {err.strerror or err} "
                              f"({err.filename or self.path})") from None
        _HELD[key] = [1, fd]
        self.held = True
        try:
            _recover(self.out)
        except BaseException:
            self.release()
            raise
        return self

    def release(self) -> None:
        """Give the claim back (the lock file is removed when this process's last claim ends)."""
        if not self.held:
            return
        self.held = False
        key = str(self.path)
        entry = _HELD.get(key)
        if entry is None:  # pragma: no cover
            return
        entry[0] -= 1
        if entry[0] > 0:
            return
        del _HELD[key]
        try:
            self.path.unlink(missing_ok=True)  # still locked: a waiting process sees it gone, not free
        finally:
            os.close(entry[1])

    def _info(self) -> bytes:
        return (json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "command": command_text()})
                + "\n").encode()

    def _take(self) -> int:
        for _ in range(50):
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", dir=self.path.parent)
            try:
                _flock(fd)
                os.write(fd, self._info())
                os.fsync(fd)
                try:
                    os.link(tmp, self.path)  # atomic: fails if a lock file is there
                    return fd
                except FileExistsError:
                    pass
            except BaseException:
                os.close(fd)
                raise
            finally:
                os.unlink(tmp)
            os.close(fd)
            fd = self._take_over()
            if fd is not None:
                return fd
        raise ConfigError(f"{self.out}: --out cannot be claimed: its lock file {self.path} keeps changing")

    def _take_over(self):
        """The lock file's fd if its owner is dead (now ours), None if it vanished (try again); else refuse."""
        try:
            fd = os.open(self.path, os.O_RDWR)
        except FileNotFoundError:
            return None
        try:
            info = _read_info(self.path)
            free = _flock(fd)
            try:
                import fcntl  # noqa: F401
                has_flock = True
            except ImportError:  # pragma: no cover
                has_flock = False
            same_host = info.get("host") in (None, socket.gethostname())
            if free and not has_flock and same_host and _pid_alive(info.get("pid")):  # pragma: no cover
                free = False
            if not free:
                os.close(fd)
                pid = info.get("pid", "?")
                raise ConfigError(f"{self.out} is being written by another diagbench process (pid {pid}); wait or "
                                  "choose another --out")
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:  # released (and maybe claimed again) while we looked: start over
                os.close(fd)
                return None
            os.ftruncate(fd, 0)  # the dead owner's lock is ours now
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, self._info())
            os.fsync(fd)
            return fd
        except ConfigError:
            raise
        except BaseException:
            os.close(fd)
            raise
