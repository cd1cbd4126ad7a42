"""Output folders: claimed by one process, marked, replaced only when diagbench wrote them, synced to disk.

Issue 17 ("Hardening II"), items 4-6: two processes writing one ``--out``, ``--force`` on a folder
diagbench never wrote, ``--out .``, and sweep workers that outlive a killed sweep.
"""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from diagbench.cli.main import main
from tests.paths import ROOT

SCEN = ROOT / "fault_scenarios"
BUSY = "is being written by another diagbench process (pid "


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def cli(*args, **kw):
    """A diagbench process (not started: Popen)."""
    return subprocess.Popen([sys.executable, "-m", "diagbench.cli.main", *map(str, args)], cwd=kw.pop("cwd", ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.fixture()
def scenario(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"name": "s", "vehicle": "sedan", "duration": "1 s",
                                 "maneuver": {"kind": "straight", "speed": "20 m/s"}}))
    return p


@pytest.fixture()
def no_work(monkeypatch):
    """Records a simulation or a study load (a refusal must come before either)."""
    import diagbench.simulation.pipeline as batch
    import diagbench.studies as studies

    called = []
    for mod, name in ((batch, "simulate_plant"), (studies, "load_study")):
        real = getattr(mod, name)
        monkeypatch.setattr(mod, name, lambda *a, _r=real, _n=name, **k: called.append(_n) or _r(*a, **k))
    return called


def study_file(tmp_path, runs=4):
    data = {"name": "small", "scenario": str(SCEN / "paper_dlc_85kmh.yaml"), "seed": 1, "runs": runs,
            "batch_size": 2, "axes": {"duration": ["1 s"], "fault.sensor": {"choice": ["none", "yaw_rate"]},
                                      "fault.kind": ["bias"], "fault.magnitude": {"yaw_rate": {"choice": ["6 deg/s"]}},
                                      "fault.start": {"uniform": ["0.3 s", "0.6 s"]}},
            "tune": {"horizon": "0.3 s"}}
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in folder.rglob("*")}


# --------------------------------------------------------------------------- item 4: one writer per --out
def _assert_one_winner(procs, out):
    res = [(p.returncode, *p.communicate(timeout=300)) for p in procs]
    codes = sorted(r[0] for r in res)
    assert codes == [0, 2], res
    loser = next(r for r in res if r[0] == 2)
    assert loser[2].count("\n") == 1 and BUSY in loser[2] and "wait or choose another --out" in loser[2], loser[2]
    assert "Traceback" not in loser[2]
    winner = next(r for r in res if r[0] == 0)
    assert f"-> {out}/report.md" in winner[1]
    assert (out / "summary.json").is_file() and (out / ".diagbench-output").is_file()
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(".")]
    assert not leftovers, leftovers  # no lock file, no staging folder


@pytest.mark.parametrize("force", [False, True])
def test_two_processes_writing_one_new_out_the_second_is_refused(tmp_path, force):
    out = tmp_path / "out"
    scen = SCEN / "paper_dlc_85kmh.yaml"  # 10 s of driving: both commands overlap
    if force:  # an output folder of an earlier run, replaced with --force by two processes at once
        assert main(["run", str(scen), "--out", str(out)]) == 0
    extra = ["--force"] if force else []
    procs = [cli("run", scen, "--out", out, *extra) for _ in range(2)]
    for p in procs:
        p.wait(timeout=300)  # a few lines of output: the pipes cannot fill
    _assert_one_winner(procs, out)


HOLDER = textwrap.dedent("""
    import sys, time
    from diagbench.reporting.outputs_claim import claim_output
    claim_output(sys.argv[1]).acquire()
    print("held", flush=True)
    time.sleep(120)
""")


def _holder(out):
    p = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_live_claim_refuses_every_command_before_any_work_and_a_dead_one_is_taken_over(
        tmp_path, capsys, scenario, no_work):
    out, study = tmp_path / "out", study_file(tmp_path)
    holder = _holder(out)
    try:
        for argv in (["run", scenario, "--out", out], ["run", scenario, "--out", out, "--force"],
                     ["sweep", study, "--out", out], ["tune", study, "--out", out, "--force"]):
            code, _, err = run(argv, capsys)
            assert code == 2 and err == (f"diagbench: error: {out} is being written by another diagbench process "
                                         f"(pid {holder.pid}); wait or choose another --out\n"), err
        assert not no_work and not out.exists()
    finally:
        holder.kill()
        holder.wait()
    lock = tmp_path / ".out.diagbench-lock"
    assert lock.is_file() and json.loads(lock.read_text())["pid"] == holder.pid  # SIGKILL left it behind
    code, text, err = run(["run", scenario, "--out", out], capsys)
    assert code == 0, err  # the dead process's lock is taken over
    assert (out / "summary.json").is_file() and not lock.exists()


def test_a_lock_file_left_by_a_dead_pid_is_taken_over(tmp_path, capsys, scenario):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = tmp_path / ".o.diagbench-lock"
    lock.write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}) + "\n")
    code, _, err = run(["run", scenario, "--out", tmp_path / "o"], capsys)
    assert code == 0, err
    assert not lock.exists()


def test_what_a_killed_writer_left_is_put_back_or_cleaned_up_before_any_work(tmp_path, capsys, scenario, no_work):
    """A writer killed between its two renames had moved the older ``out`` aside: it is put back, not lost."""
    out = tmp_path / "o"
    assert run(["run", scenario, "--out", out], capsys)[0] == 0
    before = tree(out)
    aside = tmp_path / ".o.diagbench-old-x1"
    aside.mkdir()
    os.replace(out, aside / "out")
    (tmp_path / ".o.diagbench-staging-x2").mkdir()
    (tmp_path / ".o.diagbench-staging-x2" / "summary.json").write_text("{}")
    no_work.clear()
    code, _, err = run(["run", scenario, "--out", out], capsys)
    assert code == 2 and "--out exists and is not empty" in err, err  # the older results are back: kept
    assert not no_work and tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "s.yaml"]


# --------------------------------------------------------------------------- item 5: --force, --out ., marker
def test_force_refuses_a_folder_diagbench_did_not_write(tmp_path, capsys, scenario, no_work):
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "notes.md").write_text("my notes")
    (out / "sub" / "data.csv").write_text("1,2\n")
    (out / "study.json").write_text("{}")  # even one that looks like a sweep
    before = tree(out)
    study = study_file(tmp_path)
    for argv in (["run", scenario], ["sweep", study], ["tune", study]):
        code, _, err = run([*argv, "--out", out, "--force"], capsys)
        assert code == 2 and err == (f"diagbench: error: {out} was not written by diagbench (no "
                                     ".diagbench-output); refusing to replace it: move or delete it yourself, "
                                     "or choose another --out\n"), err
        assert tree(out) == before
    assert not no_work  # refused before any work
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "s.yaml", "study.yaml"]


def test_every_output_folder_carries_the_marker_and_force_replaces_only_such_a_folder(tmp_path, capsys, scenario):
    from diagbench import __version__
    from diagbench.reporting.outputs import atomic_output_dir

    out = tmp_path / "o"
    code, _, err = run(["run", scenario, "--out", out], capsys)
    assert code == 0, err
    marker = json.loads((out / ".diagbench-output").read_text())
    assert marker == {"written_by": "diagbench", "version": __version__,
                      "command": f"diagbench run {scenario} --out {out}"}
    (out / "stale.png").write_text("old")
    code, _, err = run(["run", scenario, "--out", out, "--force"], capsys)
    assert code == 0, err
    assert not (out / "stale.png").exists() and "--force" in (out / ".diagbench-output").read_text()
    study = study_file(tmp_path)
    code, _, err = run(["tune", study, "--out", tmp_path / "t"], capsys)
    assert code == 0, err
    assert (tmp_path / "t" / ".diagbench-output").is_file() and (tmp_path / "t" / "tune.json").is_file()
    code, _, err = run(["sweep", study, "--out", out, "--force"], capsys)  # a run folder: diagbench's, replaced
    assert code == 0, err
    assert not (out / "summary.json").exists() and (out / "study.json").is_file()
    with atomic_output_dir(tmp_path / "v", command="diagbench fit ...") as tmp:  # diagnose, compare, fit, explain
        (tmp / "fit.json").write_text("{}")
    assert json.loads((tmp_path / "v" / ".diagbench-output").read_text())["command"] == "diagbench fit ..."


def test_an_older_sweep_folder_without_the_marker_is_continued_and_marked(tmp_path, capsys):
    study = study_file(tmp_path)
    out = tmp_path / "o"
    assert run(["sweep", study, "--out", out, "--runs", 2], capsys)[0] == 0
    (out / ".diagbench-output").unlink()  # as an older diagbench wrote it
    code, text, err = run(["sweep", study, "--out", out], capsys)
    assert code == 0 and "(2 simulated" in text, err
    assert (out / ".diagbench-output").is_file()


@pytest.mark.parametrize("where, what", [(".", "is the current folder"), ("..", "is your home folder"),
                                         ("../..", "holds the current folder"), ("~", "is your home folder"),
                                         ("/", "is the root of the file system")])
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_out_dot_home_and_root_are_refused_before_any_work(tmp_path, capsys, monkeypatch, no_work, where, what,
                                                           command):
    home = tmp_path / "home"
    work = home / "work"
    work.mkdir(parents=True)
    (work / "notes.md").write_text("mine")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(work)
    src = study_file(tmp_path) if command == "sweep" else SCEN / "paper_dlc_85kmh.yaml"
    out = os.path.expanduser(where)
    for extra in ([], ["--force"]):
        code, _, err = run([command, src, "--out", out, *extra], capsys)
        assert code == 2 and err.count("\n") == 1 and f"{out}: --out {what}" in err, err
        assert "give a new folder" in err
    assert not no_work
    assert sorted(p.name for p in home.rglob("*")) == ["notes.md", "work"]


def test_an_out_that_holds_an_input_is_refused_before_any_work(tmp_path, capsys, no_work):
    folder = tmp_path / "proj"
    folder.mkdir()
    scen = folder / "s.yaml"
    data = yaml.safe_load((SCEN / "paper_dlc_85kmh.yaml").read_text())
    scen.write_text(yaml.safe_dump({**data, "vehicle": "sedan"}))
    for out in (folder, tmp_path):
        code, _, err = run(["run", scen, "--out", out, "--force"], capsys)
        assert code == 2 and "holds the input" in err, err
    assert not no_work and scen.is_file()


def test_outputs_are_synced_to_disk_before_they_are_put_in_place(tmp_path, capsys, scenario, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):
        synced.append(os.path.realpath(f"/proc/self/fd/{fd}"))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    out = tmp_path / "o"
    code, _, err = run(["run", scenario, "--out", out], capsys)
    assert code == 0, err
    names = {Path(p).name for p in synced}
    assert {p.name for p in out.iterdir()} <= names, names  # every file (in the staging folder)
    assert os.path.realpath(tmp_path) in synced  # the folder that now holds it
    synced.clear()
    study = study_file(tmp_path)
    code, _, err = run(["tune", study, "--out", tmp_path / "t"], capsys)
    assert code == 0, err
    written = {p.name for p in (tmp_path / "t").iterdir() if p.is_file() and p.name != ".lock"}
    assert all(any(Path(s).name.startswith(f".{n}.") or Path(s).name == n for s in synced) for n in written), \
        (written, synced)


# --------------------------------------------------------------------------- item 6: workers die with the sweep
def _children(pid: int) -> set:
    import psutil

    try:
        return {c.pid for c in psutil.Process(pid).children(recursive=True)}
    except psutil.NoSuchProcess:
        return set()


def _alive(pid: int) -> bool:
    import psutil

    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_workers_die_when_the_sweep_is_killed_and_the_sweep_resumes_right(tmp_path, capsys):
    pytest.importorskip("psutil")
    from tests.studies.test_studies_parallel import STUDY, assert_same_sweep

    from diagbench.studies import load_study, run_sweep

    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump({**STUDY, "runs": 160, "batch_size": 3,
                                    "axes": {**STUDY["axes"], "duration": ["3 s"]}}, sort_keys=False))
    out = tmp_path / "out"
    proc = cli("sweep", path, "--out", out, "--workers", 2, "--batch-size", 3, start_new_session=True)
    workers = set()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:  # both workers started and working
            workers = {c for c in _children(proc.pid) if _alive(c)}
            spawned = [c for c in workers if "spawn_main" in " ".join(_cmdline(c))]
            if len(spawned) >= 2 and list(out.glob("parts/part-*.npz")):
                workers = set(spawned)
                break
            time.sleep(0.05)
        assert proc.poll() is None and len(workers) >= 2, (workers, proc.poll())
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.05)
        left = [w for w in workers if _alive(w)]
        assert not left, f"worker processes {left} outlived the killed sweep"
    finally:
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    st = load_study(path)
    run_sweep(st, tmp_path / "ref", workers=1)
    code, text, err = run(["sweep", path, "--out", out, "--workers", 2], capsys)  # the dead lock is taken over
    assert code == 0, err
    assert_same_sweep(out, tmp_path / "ref")


def _cmdline(pid):
    import psutil

    try:
        return psutil.Process(pid).cmdline()
    except psutil.Error:
        return []
