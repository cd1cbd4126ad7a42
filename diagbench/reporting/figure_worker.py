"""The figures of ``diagbench run`` drawn by worker processes, which import matplotlib while the run simulates.

Importing matplotlib's figure and Agg canvas takes about half a second, and so does
drawing the first figure of a process (fonts, caches).  With
``DIAGBENCH_FIGURE_WORKERS=N`` (N >= 1; default 0, none) the CLI forks N workers
before it simulates (:func:`start_workers`): each imports matplotlib and draws a
throw-away figure meanwhile, then receives the result (pickled, through a pipe),
draws its share of the figures with :func:`~diagbench.reporting.run.run_figures`
(the same code as in process: the same bytes) and sends the PNG files back; the
parent writes them with the other outputs
(:func:`~diagbench.reporting.run.write_run_outputs`), all at once.

Off by default: on the shared 2-core machine it was measured on
(``benchmarks/run_startup.py``), the other core was seldom free, and one or two
workers made a run no faster (the worker's own start costs CPU).  On an idle
machine with a free core it hides matplotlib's start.

Anything that goes wrong in a worker (it cannot start, dies, or raises) leaves its
figures to the parent (:func:`draw_figures`): a worker saves time, never changes a
result.  No worker is forked without ``os.fork`` (Windows), on one core, or where
threads already run (a fork copies only the calling thread).
"""
from __future__ import annotations

import os
import pickle
import threading

__all__ = ["FigureWorker", "enabled", "workers_wanted", "start_workers", "draw_figures"]


def enabled() -> bool:
    """Whether a worker may be forked here: ``os.fork``, two cores or more, and this process's only thread.

    Returns
    -------
    bool
    """
    return hasattr(os, "fork") and (os.cpu_count() or 1) >= 2 and _single_threaded()


def _single_threaded() -> bool:
    return threading.active_count() == 1


#: parent-side pipe ends of the live workers: a worker forked later closes them (else it would hold
#: another worker's pipes open)
_PARENT_ENDS: set = set()


def _read_message(fd: int) -> bytes:
    """One message: an 8-byte length, then that many bytes (b"" at end of file or on a cut message)."""
    head = _read_exactly(fd, 8)
    return _read_exactly(fd, int.from_bytes(head, "little")) if len(head) == 8 else b""


def _read_exactly(fd: int, n: int) -> bytes:
    chunks, got = [], 0
    while got < n:
        b = os.read(fd, min(n - got, 1 << 20))
        if not b:
            return b""
        chunks.append(b)
        got += len(b)
    return b"".join(chunks)


def _write_message(fd: int, data: bytes) -> None:
    view = memoryview(len(data).to_bytes(8, "little") + data)
    while view:
        view = view[os.write(fd, view):]


def _warm_up() -> None:
    """Draw a throw-away figure with what the run's figures use: matplotlib loads its fonts and fills its
    caches while the parent simulates (the first figure of a process otherwise takes about 0.5 s longer)."""
    from diagbench.reporting.figures import new_figure, png_bytes
    from diagbench.reporting.run_plots import OUTSIDE

    fig, axes = new_figure(2, 1, figsize=(4, 3), sharex=True)
    for ax in axes:
        ax.plot([0.0, 1.0], [1.0, 2.0], label="line")
        ax.step([0.0, 0.5, 1.0], [1.0, 2.0, 1.5], where="post")
        ax.axvspan(0.2, 0.4, label="span", alpha=0.2)
        ax.axhline(1.5, ls="--")
        ax.set_ylabel("a_y [m/s²] (deg/s)")
        ax.set_title("title", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(**OUTSIDE)
    axes[1].set_yscale("log")
    axes[1].set_xlabel("time [s]")
    fig.suptitle("suptitle", fontsize=9)
    png_bytes(fig)


def _serve(jobs: int, answers: int) -> None:
    """The worker: import matplotlib, wait for ``(result, i)``, answer ``("ok", pngs)`` or ``("error", text)``."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401 - the import this worker exists for
        import matplotlib.figure  # noqa: F401

        from diagbench.reporting.run import run_figures

        _warm_up()
        job = _read_message(jobs)
        if not job:  # the parent stopped before the figures (an error, or no worker needed)
            return
        result, i, only = pickle.loads(job)
        answer = ("ok", run_figures(result, i, only))
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which then draws itself
        answer = ("error", f"{type(err).__name__}: {err}")
    try:
        _write_message(answers, pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL))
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
                for fd in (job_w, ans_r, *_PARENT_ENDS):
                    os.close(fd)
                _serve(job_r, ans_w)
            except BaseException:  # noqa: BLE001
                code = 1
            finally:
                os._exit(code)  # no atexit handlers, no flush of the parent's copied buffers
        os.close(job_r)
        os.close(ans_w)
        _PARENT_ENDS.update((job_w, ans_r))
        return cls(pid, job_w, ans_r)

    def draw(self, result, i: int = 0, only=None) -> dict | None:
        """The worker's figures of run ``i`` (file name -> PNG bytes), or None if it failed (see :attr:`error`).

        :meth:`send`, then :meth:`receive`.

        Parameters
        ----------
        result : BatchResult
            The simulated batch.
        i : int
            Index of the run.
        only : collection of str, optional
            Only these files (:func:`~diagbench.reporting.run.run_figures`).

        Returns
        -------
        dict or None
        """
        return self.receive() if self.send(result, i, only) else None

    def send(self, result, i: int = 0, only=None) -> bool:
        """Send the job (the worker starts drawing); False if it cannot be sent (see :attr:`error`).

        Parameters
        ----------
        result : BatchResult
        i : int
        only : collection of str, optional

        Returns
        -------
        bool
        """
        if self._jobs is None:
            self.error = "the worker was closed"
            return False
        try:
            _write_message(self._jobs, pickle.dumps((result, i, None if only is None else sorted(only)),
                                                protocol=pickle.HIGHEST_PROTOCOL))
        except (OSError, pickle.PicklingError, TypeError, AttributeError) as err:
            self.error = f"cannot send the result: {err}"
            return False
        finally:
            os.close(self._jobs)
            _PARENT_ENDS.discard(self._jobs)
            self._jobs = None
        return True

    def receive(self) -> dict | None:
        """The figures of the job sent (file name -> PNG bytes), or None (see :attr:`error`).

        Returns
        -------
        dict or None
        """
        if self._answers is None:
            self.error = "the worker was closed"
            return None
        try:
            status, value = pickle.loads(_read_message(self._answers))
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
                _PARENT_ENDS.discard(fd)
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


def workers_wanted() -> int:
    """``DIAGBENCH_FIGURE_WORKERS`` (default 0: the figures are drawn in process).

    Returns
    -------
    int
    """
    try:
        return max(0, int(os.environ.get("DIAGBENCH_FIGURE_WORKERS", "0") or 0))
    except ValueError:
        return 0


def start_workers(n: int = 2) -> list:
    """Fork up to ``n`` workers (fewer on fewer cores; none where :func:`enabled` is false).

    Parameters
    ----------
    n : int
        The most workers wanted.

    Returns
    -------
    list of FigureWorker
    """
    workers = []
    for _ in range(max(0, min(n, os.cpu_count() or 1))):
        w = FigureWorker.start()
        if w is None:
            break
        workers.append(w)
    return workers


def draw_figures(workers, result, i: int = 0) -> dict:
    """Run ``i``'s figures, spread over ``workers`` (round robin), and any a worker failed to draw drawn here.

    Parameters
    ----------
    workers : list of FigureWorker
        From :func:`start_workers` (empty: everything is drawn here).
    result : BatchResult
    i : int

    Returns
    -------
    dict file name -> PNG bytes
        In :func:`~diagbench.reporting.run.run_figures`' order.
    """
    from diagbench.reporting.run import LIMITS_FIGURE, RUN_FIGURES, run_figures

    files = list(RUN_FIGURES.values()) + ([LIMITS_FIGURE[1]] if result.residuals.limits is not None else [])
    shares = [files[k::len(workers)] for k in range(len(workers))]
    sent = [w.send(result, i, share) for w, share in zip(workers, shares)]
    got: dict = {}
    for w, ok in zip(workers, sent):
        answer = w.receive() if ok else None
        got.update(answer or {})
    missing = [f for f in files if f not in got]
    if missing:
        got.update(run_figures(result, i, missing))
    return {f: got[f] for f in files}
