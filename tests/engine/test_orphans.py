"""A SIGKILLed parallel run leaves no process behind: its workers, the forkserver and the
resource tracker exit, and the pipes to the caller close (a CI harness reading them ends)."""
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _session_pids(sid: int) -> list[int]:
    """Live processes of session `sid` (the run started with its own session, so these are the
    run's process and every process it started, reparented or not)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[3]) == sid:  # fields after the name: state, ppid, pgrp, session
            pids.append(int(stat.parent.name))
    return pids


def _wait_until(predicate, timeout: float) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_sigkill_of_a_parallel_run_leaves_no_process_and_closes_the_callers_pipes(toy):
    # 12 frames at 1 s: each smooth job runs well past the 10 s the run's processes get to exit
    proc = subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", "run", "-q", "-j", "2", "smooth.sleep_s=1.0"],
                            cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        writing = lambda: sum((d / "points" / "zarr.json").exists() for d in (toy.cache / "staging").glob("*")) == 2
        assert _wait_until(writing, 60), "two smooth jobs never ran at once"
        assert len(_session_pids(proc.pid)) >= 4, "expected the run, its forkserver, tracker and two workers"
        os.kill(proc.pid, signal.SIGKILL)  # the run's process alone, as an OOM killer or a harness would
        proc.wait(timeout=10)
        assert _wait_until(lambda: not _session_pids(proc.pid), 10), \
            f"processes of the killed run still running after 10 s: {_session_pids(proc.pid)}"
        proc.communicate(timeout=5)  # EOF on stdout and stderr: no process holds them any more
    finally:
        for pid in _session_pids(proc.pid):  # a failed run's leftovers: this test's processes only
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        proc.kill()
        proc.communicate()
