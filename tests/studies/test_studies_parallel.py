"""Parallel sweeps: local worker processes and a dask LocalCluster give the table of one process, resumably."""
import concurrent.futures as cf
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from diagbench.cli.main import main
from diagbench.studies import load_study, load_sweep, run_sweep
from diagbench.studies.executors import SMALL_SWEEP_S, THREAD_ENV, resolve_workers, run_batches
from diagbench.studies.runner import plan_batches
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"

#: 120 runs of 2 s at two speeds (two designs), 20 batches of 6: random faults, fault-free runs, thresholds
STUDY = {
    "name": "par", "scenario": str(SCEN / "paper_dlc_85kmh.yaml"), "seed": 11, "runs": 120, "batch_size": 6,
    "axes": {
        "speed": ["70 km/h", "85 km/h"], "duration": ["2 s"],
        "fault.sensor": {"choice": ["none", "ay", "yaw_rate", "roll_rate"], "weights": [2, 1, 1, 1]},
        "fault.kind": ["bias"],
        "fault.magnitude": {"ay": {"choice": ["0.5 m/s^2", "2 m/s^2"]}, "yaw_rate": {"choice": ["2 deg/s", "6 deg/s"]},
                            "roll_rate": {"uniform": ["1 deg/s", "6 deg/s"]}},
        "fault.start": {"uniform": ["0.5 s", "1.5 s"]},
        "thresholds.yaw_rate": {"uniform": ["1 deg/s", "5 deg/s"]},
    },
    "tune": {"horizon": "0.5 s"},
}
FILES = ("results.csv", "sweep.json", "study.json")


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """The study file and one sweep of it in this process (``workers=1``)."""
    tmp = tmp_path_factory.mktemp("par")
    path = tmp / "study.yaml"
    path.write_text(yaml.safe_dump(STUDY, sort_keys=False))
    run_sweep(load_study(path), tmp / "ref", workers=1)
    return path, tmp / "ref"


def assert_same_sweep(out, ref_out):
    for f in FILES:
        assert (out / f).read_bytes() == (ref_out / f).read_bytes(), f
    a, b = load_sweep(out), load_sweep(ref_out)
    for k in ("run", "ff_peak", "ff_time", "det", "iso"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def run_cli(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_dask_local_cluster_gives_the_same_table(ref, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    path, ref_out = ref
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cl:
        code, out, err = run_cli(["sweep", path, "--out", tmp_path / "out", "--scheduler", cl.scheduler_address],
                                 capsys)
        assert code == 0 and "120 runs (120 simulated" in out, err
        assert_same_sweep(tmp_path / "out", ref_out)
        with distributed.Client(cl) as client:  # a connected client works too (and is left open)
            s = run_sweep(load_study(path), tmp_path / "out2", batch_size=50, scheduler=client)
            assert s["simulated"] == 120 and client.status == "running"
    assert_same_sweep(tmp_path / "out2", ref_out)


def test_two_local_workers_interrupted_and_resumed_give_the_table_of_one_process(ref, tmp_path):
    path, ref_out = ref
    st, out = load_study(path), tmp_path / "out"

    def ctrl_c(done):  # Ctrl-C in this process once the second batch is written
        if done >= 12:
            raise KeyboardInterrupt

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        run_sweep(st, out, workers=2, progress=ctrl_c)
    assert time.monotonic() - t0 < 30 and not multiprocessing.active_children()
    kept = load_sweep(out)
    assert len(kept.rows) == 12 and not (out / "sweep.json").exists()
    first = {p.name for p in (out / "parts").glob("part-*.npz")}
    assert len(first) == 2
    s = run_sweep(st, out, workers=2, batch_size=17)  # another batch size too: the same table
    assert s["simulated"] == 108
    assert_same_sweep(out, ref_out)
    assert first < {p.name for p in (out / "parts").glob("part-*.npz")}  # the kept batches are not run again
    assert not multiprocessing.active_children()  # the workers are gone


#: six designs and 600 ten-second runs in batches of 3: the sweep is still running, seconds from its
#: end, when its first batch is written (with 120 short runs it could finish before SIGINT arrived)
STUDY_SLOW = {**STUDY, "runs": 600, "batch_size": 50,
              "axes": {**STUDY["axes"], "duration": ["10 s"],
                       "speed": ["60 km/h", "65 km/h", "70 km/h", "75 km/h", "80 km/h", "85 km/h"]}}


def test_ctrl_c_on_a_terminal_stops_workers_and_the_same_command_continues(tmp_path, capsys):
    path, ref_out, out = tmp_path / "study.yaml", tmp_path / "ref", tmp_path / "out"
    path.write_text(yaml.safe_dump(STUDY_SLOW, sort_keys=False))
    run_sweep(load_study(path), ref_out, workers=1)
    cmd = [sys.executable, "-m", "diagbench.cli.main", "sweep", str(path), "--out", str(out), "--workers", "2",
           "--batch-size", "3"]
    # a new process group, as a shell gives a job: SIGINT goes to the command and its workers alike
    # the child starts as from a terminal: SIGINT at its default (an ignored SIGINT is inherited across
    # exec, and Python then installs no KeyboardInterrupt handler), none of this process's thread settings
    env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV}
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 40
        while not list(out.glob("parts/part-*.npz")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert stderr.count("\n") == 1 and stderr.startswith("diagbench: interrupted after ") and \
        "run the same command again" in stderr, stderr  # no worker traceback
    done = int(stderr.split("after ")[1].split(" ")[0])
    assert 0 < done < 600 and len(load_sweep(out).rows) == done
    code, text, err = run_cli(["sweep", path, "--out", out, "--workers", 1], capsys)  # continued in one process
    assert code == 0 and f"({600 - done} simulated" in text, err
    assert_same_sweep(out, ref_out)


def test_bad_workers_and_scheduler_give_one_line_errors(ref, tmp_path, capsys, monkeypatch):
    path, _ = ref
    for bad in ("0", "-1", "two"):
        code, _, err = run_cli(["sweep", path, "--out", tmp_path / "o", "--workers", bad], capsys)
        assert code == 2 and err.count("\n") == 1 and "--workers: expected an integer >= 1" in err, err
    code, _, err = run_cli(["tune", path, "--out", tmp_path / "o", "--workers", 2, "--scheduler", "tcp://x:1"], capsys)
    assert code == 2 and "give one of them" in err and err.count("\n") == 1
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    dask = pytest.importorskip("dask")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        for addr in (f"tcp://127.0.0.1:{port}", "nonsense://a:b"):
            code, _, err = run_cli(["sweep", path, "--out", tmp_path / "o", "--scheduler", addr], capsys)
            assert code == 2 and err.count("\n") == 1 and f"--scheduler {addr}: cannot reach" in err, err
    monkeypatch.setitem(sys.modules, "distributed", None)  # dask not installed
    code, _, err = run_cli(["sweep", path, "--out", tmp_path / "o", "--scheduler", "tcp://127.0.0.1:8786"], capsys)
    assert code == 2 and err.count("\n") == 1 and 'pip install "diagbench[dask]"' in err, err
    assert not (tmp_path / "o").exists()  # nothing written


def test_auto_workers_stay_in_process_for_a_small_sweep(ref, tmp_path):
    path, _ = ref
    st = load_study(path).with_runs(480)
    batches = plan_batches(st, range(st.runs))
    assert 240 * 2.0 < SMALL_SWEEP_S <= 480 * 2.0 and resolve_workers("auto", st, batches) == min(2, os.cpu_count())
    assert resolve_workers("auto", st, batches[:30]) == 1  # 180 runs of 2 s
    assert resolve_workers("auto", st, batches[:1]) == 1 and resolve_workers(8, st, batches[:3]) == 3
    assert resolve_workers("3", st, batches) == 3


def test_workers_are_spawned_with_one_thread_each_and_without_ctrl_c(monkeypatch):
    from diagbench.studies.executors import THREAD_ENV, _spawn_env

    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # a user's own setting is kept
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    before = signal.getsignal(signal.SIGINT)
    with _spawn_env(1):
        assert os.environ["OMP_NUM_THREADS"] == "1" and os.environ["MKL_NUM_THREADS"] == "3"
        assert all(os.environ[k] for k in THREAD_ENV) and signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    assert "OMP_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "3"
    assert signal.getsignal(signal.SIGINT) == before


class FakePool:
    """Two workers that finish each batch at once; records who ran what."""

    def __init__(self, slots=2):
        self.ran, self.closed, self.n = [], False, slots

    def slots(self):
        return dict.fromkeys(range(self.n), 1)

    def submit(self, worker, batch):
        self.ran.append((worker, batch))
        f = cf.Future()
        f.set_result(batch)
        return f

    def wait(self, futures):
        return set(futures)

    def result(self, future):
        return future.result()

    def close(self, abort=False, futures=()):
        self.closed = True


def test_each_design_stays_on_the_worker_that_holds_it():
    batches = [("a", i) for i in range(4)] + [("b", i) for i in range(3)]
    got = []
    pool = FakePool()
    run_batches(pool, batches, lambda b: b[0], lambda b, r: got.append(r))
    assert sorted(got) == sorted(batches) and pool.closed
    owner = {}
    for w, b in pool.ran:
        assert owner.setdefault(b[0], w) == w, pool.ran  # one worker per design
    assert len(set(owner.values())) == 2
    one = FakePool()  # a single design: the idle worker takes part of it (nothing measured yet)
    run_batches(one, [("a", i) for i in range(4)], lambda b: b[0], lambda b, r: None)
    assert {w for w, _ in one.ran} == {0, 1}


def test_an_error_in_a_batch_reaches_the_caller_and_closes_the_pool():
    pool = FakePool()

    def boom(b, r):
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        run_batches(pool, [("a", 0), ("a", 1)], lambda b: b[0], boom)
    assert pool.closed
