"""The figure worker of ``diagbench run`` (``diagbench.reporting.figure_worker``): the same bytes as drawn in
process, and a failing or unused worker that changes nothing."""
import os
import threading

import pytest

import diagbench.reporting.figure_worker as fw
from diagbench.reporting.figure_worker import FigureWorker, draw_figures, enabled, start_workers, workers_wanted
from diagbench.reporting.run import RUN_FIGURES, run_figures
from diagbench.simulation.pipeline import simulate
from diagbench.simulation.scenario import load_scenario
from tests.paths import SCENARIOS

pytestmark = pytest.mark.skipif(not hasattr(os, "fork") or (os.cpu_count() or 1) < 2,
                                reason="the worker is used with os.fork on 2 cores or more")


@pytest.fixture(autouse=True)
def one_thread(monkeypatch):
    """As in the CLI, where the worker is forked before any thread starts (this test process may run some)."""
    monkeypatch.setattr(fw, "_single_threaded", lambda: True)
    monkeypatch.delenv("DIAGBENCH_FIGURE_WORKERS", raising=False)


@pytest.fixture(scope="module")
def result():
    return simulate(load_scenario(SCENARIOS / "paper_yaw_rate_fault.yaml").replace(duration=4.0), 1, with_linear=True)


def _gone(pid):
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_the_workers_figures_are_the_ones_drawn_here(result):
    with FigureWorker.start() as worker:
        pid = worker.pid
        pngs = worker.draw(result)
    _gone(pid)
    assert worker.error is None
    here = run_figures(result)
    assert list(pngs) == list(here) == list(RUN_FIGURES.values())
    assert all(pngs[k] == here[k] for k in here)  # byte for byte
    assert all(v.startswith(b"\x89PNG") for v in pngs.values())


def test_a_worker_that_fails_returns_none_and_says_why():
    worker = FigureWorker.start()
    assert worker.draw(object()) is None  # the worker's run_figures raises on this
    assert "AttributeError" in worker.error
    worker.close()
    worker = FigureWorker.start()
    assert worker.draw(lambda: 0) is None  # cannot be sent
    assert "cannot send" in worker.error
    worker.close()


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_figures_spread_over_workers_are_the_ones_drawn_here(result, n):
    workers = start_workers(n)
    assert len(workers) == min(n, os.cpu_count())
    try:
        pngs = draw_figures(workers, result)
    finally:
        for w in workers:
            w.close()
    here = run_figures(result)
    assert list(pngs) == list(here) and all(pngs[k] == here[k] for k in here)
    assert all(w.error is None for w in workers)


def test_a_failed_workers_share_is_drawn_here(result, monkeypatch):
    workers = start_workers(2)
    os.kill(workers[0].pid, 9)  # dies before its job
    os.waitpid(workers[0].pid, 0)
    workers[0].pid = 0
    try:
        pngs = draw_figures(workers, result)
    finally:
        for w in workers:
            w.close()
    assert workers[0].error is not None and workers[1].error is None
    here = run_figures(result)
    assert list(pngs) == list(here) and all(pngs[k] == here[k] for k in here)


def test_an_unused_worker_exits_when_closed():
    worker = FigureWorker.start()
    pid = worker.pid
    worker.close()
    _gone(pid)
    assert worker.draw(None) is None and worker.error == "the worker was closed"


def test_the_count_and_a_running_thread(monkeypatch):
    assert enabled() and workers_wanted() == 0  # off by default
    monkeypatch.setenv("DIAGBENCH_FIGURE_WORKERS", "2")
    assert workers_wanted() == 2
    monkeypatch.setenv("DIAGBENCH_FIGURE_WORKERS", "two")
    assert workers_wanted() == 0
    monkeypatch.undo()  # the real thread count from here
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not enabled()  # a fork would copy this thread's locks, not the thread
    finally:
        stop.set()
        t.join()


def test_run_writes_the_same_files_with_and_without_the_worker(tmp_path, monkeypatch):
    from diagbench.cli.main import main

    sc = SCENARIOS / "paper_yaw_rate_fault.yaml"
    drawn, receive = [], FigureWorker.receive

    def spy(self):
        out = receive(self)
        drawn.append(out is not None)
        return out

    monkeypatch.setattr(FigureWorker, "receive", spy)
    monkeypatch.setenv("DIAGBENCH_FIGURE_WORKERS", "1")
    assert main(["run", str(sc), "--out", str(tmp_path / "a")]) == 0
    monkeypatch.setenv("DIAGBENCH_FIGURE_WORKERS", "0")
    assert main(["run", str(sc), "--out", str(tmp_path / "b")]) == 0
    # every file but the marker, which names the command line (its --out)
    a = {p.name: p.read_bytes() for p in (tmp_path / "a").iterdir() if p.name != ".diagbench-output"}
    b = {p.name: p.read_bytes() for p in (tmp_path / "b").iterdir() if p.name != ".diagbench-output"}
    assert drawn == [True]  # the first run's figures came from the worker, the second's from this process
    assert a.keys() == b.keys() and set(RUN_FIGURES.values()) <= set(a)
    assert all(a[k] == b[k] for k in a), [k for k in a if a[k] != b[k]]
