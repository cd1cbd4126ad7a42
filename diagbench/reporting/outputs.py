"""Output folders (``--out DIR``): validated before any work, claimed by one process, marked, written whole.

Every command that writes a folder goes through this module:

* :func:`check_output` refuses, before any work, a place that must never be
  replaced: an empty path, a file, an unwritable place, the working folder or
  the home folder (or a folder above them), a folder that holds an input, an
  existing non-empty folder without ``force``, and with ``force`` a folder that
  diagbench did not write (it has no :data:`MARKER` file).
* :class:`claim_output` claims the folder for this process: an exclusive
  create of a lock file beside it (:data:`LOCK_SUFFIX`), held (``flock``)
  until the command ends.  A second process is refused at once ("DIR is being
  written by another diagbench process (pid N)"); the lock of a process that
  died (killed, power loss) is recognised and taken over.  Re-entrant within
  one process.
* :class:`atomic_output_dir` stages the files in a hidden folder next to
  ``DIR``, writes the marker, syncs every file and the folder to disk and
  only then puts the staging folder in place of ``DIR``;
  :func:`write_atomic` does the same for one file (a sweep folder's files).

The marker (``DIR/.diagbench-output``) is a small JSON file naming the
diagbench version and the command that wrote the folder.
"""
from __future__ import annotations

import json
import os
import shlex
import shutil
import socket
import sys
import tempfile
from pathlib import Path

from diagbench.core.errors import ConfigError

__all__ = ["MARKER", "LOCK_SUFFIX", "check_output", "claim_output", "atomic_output_dir", "write_atomic",
           "write_marker", "is_diagbench_output", "set_command", "fsync_tree"]

#: the file every output folder diagbench writes holds (``--force`` replaces only such a folder)
MARKER = ".diagbench-output"
#: ``DIR`` is claimed by the file ``.<name>.diagbench-lock`` beside it while a command writes it
LOCK_SUFFIX = ".diagbench-lock"
#: a sweep folder of a diagbench older than the marker: its manifest and parts (still recognised)
_LEGACY_SWEEP = ("study.json", "parts")

_COMMAND: list = []


def set_command(argv) -> None:
    """Record the command line written into the markers of this process's output folders.

    Parameters
    ----------
    argv : list of str
        Arguments without the program name (``main``'s ``argv``).
    """
    _COMMAND[:] = ["diagbench", *[str(a) for a in argv]]


def _command_text() -> str:
    return shlex.join(_COMMAND or [Path(sys.argv[0]).name or "python", *sys.argv[1:]])


# --------------------------------------------------------------------------- durable writes
def _fsync_dir(path: Path) -> None:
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
        _fsync_dir(Path(dirpath))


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
        os.chmod(tmp, 0o666 & ~_umask())  # as open() would make it, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_marker(folder, command: str | None = None) -> Path:
    """Write :data:`MARKER` into ``folder`` (the version and the command that wrote it).

    Parameters
    ----------
    folder : str or Path
    command : str, optional
        Default: this process's command line (:func:`set_command`).

    Returns
    -------
    Path
    """
    from diagbench import __version__

    doc = {"written_by": "diagbench", "version": __version__, "command": command or _command_text()}
    path = Path(folder) / MARKER
    write_atomic(path, json.dumps(doc) + "\n")
    return path


def is_diagbench_output(folder) -> bool:
    """Whether ``folder`` was written by diagbench (it holds :data:`MARKER`, or is an older sweep folder).

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    bool
    """
    folder = Path(folder)
    marker = folder / MARKER
    if marker.is_file() and not marker.is_symlink():
        return True
    manifest, parts = (folder / n for n in _LEGACY_SWEEP)
    return manifest.is_file() and parts.is_dir()


# --------------------------------------------------------------------------- validation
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
        if (out / _LEGACY_SWEEP[0]).is_file():
            return out  # a sweep: continued if it is the same study (run_sweep compares them)
        raise ConfigError(f"{out}: --out exists and is not empty and holds no sweep; choose a new folder, "
                          "or --force to start again")
    raise ConfigError(f"{out}: --out exists and is not empty; choose a new folder, or --force to replace it whole")


# --------------------------------------------------------------------------- the claim
_HELD: dict = {}  # lock path -> [count, fd]


def _prefix(out: Path, kind: str) -> str:
    """Name prefix of :class:`atomic_output_dir`'s hidden folders beside ``out`` (``staging``, ``old``)."""
    return f".{Path(out).name}.diagbench-{kind}-"


def _recover(out: Path) -> None:
    """Clean up after a writer of ``out`` that was killed (the caller holds the claim: none is alive).

    Its staging folder is removed; an older ``out`` it had moved aside to replace it
    (killed between the two renames) is put back if nothing took its place.
    """
    parent = Path(out).parent
    if not parent.is_dir():
        return
    for p in sorted(parent.glob(_prefix(out, "old") + "*")):
        if (p / "out").is_dir() and not Path(out).exists():
            os.replace(p / "out", out)
        shutil.rmtree(p, ignore_errors=True)
    for p in parent.glob(_prefix(out, "staging") + "*"):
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
        return (json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "command": _command_text()})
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


# --------------------------------------------------------------------------- whole folders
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
        return _prefix(self.out, kind)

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
            os.chmod(self.tmp, 0o777 & ~_umask())  # a folder as mkdir would make it, not mkdtemp's 0700
            fsync_tree(self.tmp)
            if self.out.exists():
                old = Path(tempfile.mkdtemp(prefix=self._prefix("old"), dir=self.out.parent))
                os.replace(self.out, old / "out")
            os.replace(self.tmp, self.out)
            _fsync_dir(self.out.parent)
        except BaseException:
            if old is not None and not self.out.exists():
                os.replace(old / "out", self.out)  # put the old folder back
            raise
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)

