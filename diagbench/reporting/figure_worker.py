"""The figures of ``diagbench run`` drawn by a worker process, which imports matplotlib while the run simulates.

Importing matplotlib's figure and Agg canvas takes about half a second, as long as
the simulation of a shipped scenario; on a machine with two cores or more the CLI
forks a worker before it simulates (:meth:`FigureWorker.start`): the worker imports
matplotlib meanwhile, then receives the result (pickled, through a pipe), draws the
figures with :func:`~diagbench.reporting.run.run_figures` (the same code as in
process: the same bytes) and sends the PNG files back; the parent writes them with
the other outputs (:func:`~diagbench.reporting.run.write_run_outputs`), all at once.

Anything that goes wrong in the worker (it cannot start, dies, or raises) makes
:meth:`FigureWorker.draw` return None, and the parent draws the figures itself: the
worker saves time, never changes a result.  ``DIAGBENCH_FIGURE_WORKER=0`` turns it
off; it is not used without ``os.fork`` (Windows), on one core, or where threads
already run (a fork copies only the calling thread).
"""
from __future__ import annotations

import os
import pickle
import threading

__all__ = ["FigureWorker", "enabled"]


def enabled() -> bool:
    """Whether a worker may be forked here: ``os.fork``, two cores or more, one thread, not switched off.

    Returns
    -------
    bool
    """
    if os.environ.get("DIAGBENCH_FIGURE_WORKER", "").strip().lower() in ("0", "off", "no", "false"):
        return False
    return hasattr(os, "fork") and (os.cpu_count() or 1) >= 2 and _single_threaded()


def _single_threaded() -> bool:
    return threading.active_count() == 1


def _read_all(fd: int) -> bytes:
    chunks = []
    while True:
        b = os.read(fd, 1 << 20)
        if not b:
            return b"".join(chunks)
        chunks.append(b)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _serve(jobs: int, answers: int) -> None:
    """The worker: import matplotlib, wait for ``(result, i)``, answer ``("ok", pngs)`` or ``("error", text)``."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401 - the import this worker exists for
        import matplotlib.figure  # noqa: F401

        from diagbench.reporting.run import run_figures

        job = _read_all(jobs)
        if not job:  # the parent stopped before the figures (an error, or no worker needed)
            return
        result, i = pickle.loads(job)
        answer = ("ok", run_figures(result, i))
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which then draws itself
        answer = ("error", f"{type(err).__name__}: {err}")
    try:
        _write_all(answers, pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL))
    except OSError:
        pass


class FigureWorker:
    """A forked process that draws a run's figures; use :meth:`start`, then :meth:`draw` once, then :meth:`close`.

    Parameters
    ----------
    pid : int
        The worker's process id.
    jobs, answers : int
        This side's ends of the two pipes (write the job, read the answer).
    """

    def __init__(self, pid: int, jobs: int, answers: int):
        self.pid, self._jobs, self._answers = pid, jobs, answers
        #: why the worker's figures were not used (None when they were, or before :meth:`draw`)
        self.error: str | None = None

    @classmethod
    def start(cls) -> "FigureWorker | None":
        """Fork the worker now (it starts importing matplotlib), or None where :func:`enabled` is false.

        Returns
        -------
        FigureWorker or None
        """
        if not enabled():
            return None
        job_r, job_w = os.pipe()
        ans_r, ans_w = os.pipe()
        try:
            pid = os.fork()
        except OSError:
            for fd in (job_r, job_w, ans_r, ans_w):
                os.close(fd)
            return None
        if pid == 0:  # the worker: never returns into the caller's code
            code = 0
            try:
                os.close(job_w)
                os.close(ans_r)
                _serve(job_r, ans_w)
            except BaseException:  # noqa: BLE001
                code = 1
            finally:
                os._exit(code)  # no atexit handlers, no flush of the parent's copied buffers
        os.close(job_r)
        os.close(ans_w)
        return cls(pid, job_w, ans_r)

    def draw(self, result, i: int = 0) -> dict | None:
        """The worker's figures of run ``i`` (file name -> PNG bytes), or None if it failed (see :attr:`error`).

        Parameters
        ----------
        result : BatchResult
            The simulated batch.
        i : int
            Index of the run.

        Returns
        -------
        dict or None
        """
        if self._jobs is None:
            self.error = "the worker was closed"
            return None
        try:
            data = pickle.dumps((result, i), protocol=pickle.HIGHEST_PROTOCOL)
            _write_all(self._jobs, data)
        except (OSError, pickle.PicklingError, TypeError, AttributeError) as err:
            self.error = f"cannot send the result: {err}"
            return None
        finally:
            os.close(self._jobs)
            self._jobs = None
        try:
            status, value = pickle.loads(_read_all(self._answers))
        except Exception as err:  # noqa: BLE001 - a dead worker: no answer, or a cut one
            self.error = f"no answer ({type(err).__name__})"
            return None
        if status != "ok":
            self.error = value
            return None
        return value

    def close(self) -> None:
        """Close the pipes and wait for the worker to exit (it exits at once without a job)."""
        for name in ("_jobs", "_answers"):
            fd = getattr(self, name)
            if fd is not None:
                os.close(fd)
                setattr(self, name, None)
        if self.pid:
            try:
                os.waitpid(self.pid, 0)
            except ChildProcessError:
                pass
            self.pid = 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
