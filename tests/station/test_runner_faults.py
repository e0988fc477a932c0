"""Faults in the local batch runner: a killed worker fails only its own task; workers exit
when the process that runs the batch dies."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from station.runner import run_batch

REPO = Path(__file__).resolve().parents[2]


def kill_own_worker_on(doomed, index):
    """Task: the worker running task ``doomed`` kills itself (as an OOM kill would)."""
    if index == doomed:
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.1)
    return index * 10


def write_pid_then_beat(folder, index):
    """Task: write this worker's pid, then append a heartbeat every 0.1 s for 60 s."""
    folder = Path(folder)
    (folder / f"pid_{index}").write_text(str(os.getpid()))
    with open(folder / f"beat_{index}", "a") as f:
        for _ in range(600):
            f.write(".")
            f.flush()
            time.sleep(0.1)
    return index


def test_a_killed_worker_fails_only_its_task_and_the_rest_succeed():
    res = run_batch(kill_own_worker_on, 2, 6, workers=2, progress=False)
    assert [r.index for r in res.failures] == [2]
    assert "WorkerDied" in res.failures[0].error
    assert [r.value for r in res.results if r.ok] == [0, 10, 30, 40, 50]


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for its reaper counts as exited)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_batch_process_is_killed(tmp_path):
    code = (
        "from station.runner import run_batch\n"
        "from tests.station.test_runner_faults import write_pid_then_beat\n"
        f"run_batch(write_pid_then_beat, {str(tmp_path)!r}, 2, workers=2, progress=False)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), *sys.path])}
    parent = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, env=env)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("pid_*"))) < 2:
            assert parent.poll() is None, "the batch process ended early"
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.1)
        pids = [int(p.read_text()) for p in tmp_path.glob("pid_*")]
        assert all(_alive(p) for p in pids)
    finally:
        parent.kill()
        parent.wait()
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    try:
        assert not any(_alive(p) for p in pids), "workers outlived the batch process"
        sizes = [p.stat().st_size for p in tmp_path.glob("beat_*")]
        time.sleep(0.5)
        assert [p.stat().st_size for p in tmp_path.glob("beat_*")] == sizes  # no more writes
    finally:
        for p in pids:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
