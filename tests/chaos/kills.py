"""SIGKILL probes: a run killed at a chosen moment must leave no half-published entry, no process
behind, nothing published before it damaged, and a next run that completes with the same output."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from sandbox import Sandbox, has_traceback, parse_json, wait_for

KILLPOINT = Path(__file__).with_name("killpoint.py")
SLOW = "smooth.sleep_s=0.05"  # smooth streams 12 frames: ~0.6 s per recording, so moments can be hit


def _descendants(pid: int) -> list:
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _finish(sb: Sandbox, proc: subprocess.Popen, watched: list, before: set, reference, *,
            replaced: set = frozenset()) -> dict:
    """Wait for the killed run and its processes, then check what it left and that the next run recovers."""
    import numpy as np
    import psutil

    try:
        _, err = proc.communicate(timeout=15)  # returns only once every holder of its pipes is gone
        pipes_held = False
    except subprocess.TimeoutExpired:
        err, pipes_held = b"", True
    _, alive = psutil.wait_procs(watched, timeout=10)
    for p in alive:  # clean up after the probe; the probe still counts them
        p.kill()
    half = [e for e in (sb.cache / "objects").glob("*/*/*") if not (e / "manifest.json").is_file()]
    damaged = sb.entries() - sb.intact()
    lost = len((before - replaced) - sb.intact())
    rerun = sb.aina("run", "--json")
    again = parse_json(rerun.stdout)
    recovered = again is not None and {o["status"] for o in again["outcomes"]} <= {"done", "cached", "fetched"}
    output = sb.pooled()
    same = output is not None and np.array_equal(output, reference)
    gc = sb.aina("gc", "--grace", "0")
    staging_left = [p for p in (sb.cache / "staging").glob("*") if not p.name.endswith(".lock")] \
        if (sb.cache / "staging").is_dir() else []
    problems = [text for cond, text in (
        (alive, f"{len(alive)} process(es) of the run still alive after 10 s"), (pipes_held, "its pipes held open"),
        (half, f"{len(half)} entry dir(s) without manifest in objects/"), (damaged, f"{len(damaged)} damaged entries"),
        (not recovered, "the next run did not complete"), (not same, "the next run's output differs"),
        (gc.returncode != 0, "gc failed"), (staging_left, f"{len(staging_left)} staging leftover(s) after gc"))
        if cond]
    return {"survived": not problems, "lost": lost + (0 if same else 1),
            "traceback": has_traceback(rerun.stderr, gc.stderr), "note": "; ".join(problems)}


def killpoint_probe(point: str, *args: str, prepare=None, after_kill=None):
    """Run `aina run` in-process with a SIGKILL injected at `point` (tests/chaos/killpoint.py)."""
    def probe(sb: Sandbox, reference) -> dict:
        if prepare:
            prepare(sb)
        before = sb.intact()
        argv = [a.format(root=sb.root) for a in args]
        proc = subprocess.Popen([sys.executable, str(KILLPOINT), point, *argv], cwd=sb.root, env=sb.env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        proc.wait(timeout=120)
        if proc.returncode != -signal.SIGKILL:
            return {"survived": False, "lost": 0, "traceback": False,
                    "note": f"the kill point was never reached (exit {proc.returncode})"}
        replaced = {e for e in before if e[0] == "smooth"} if "--force" in args else set()
        early = after_kill(sb) if after_kill else None
        result = _finish(sb, proc, [], before, reference, replaced=replaced)
        if early:
            result.update(survived=False, note="; ".join(filter(None, [early, result["note"]])))
        return result
    return probe


def signal_probe(args: tuple[str, ...], moment, *, group: bool, delay_s: float = 0.0):
    """Start `aina run ARGS`, wait for `moment(sandbox)` (+ delay), SIGKILL the parent alone or its group."""
    def probe(sb: Sandbox, reference) -> dict:
        before = sb.intact()
        proc = sb.start("run", "-q", *args)
        reached = wait_for(lambda: moment(sb) or proc.poll() is not None) and proc.poll() is None
        time.sleep(delay_s)
        watched = _descendants(proc.pid)
        if group:
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            os.kill(proc.pid, signal.SIGKILL)
        result = _finish(sb, proc, watched, before, reference)
        if not reached:
            result["note"] = ("the run ended before the moment; " + result["note"]).rstrip("; ")
        return result
    return probe


def _writing(sb: Sandbox) -> bool:
    return any((d / "points" / "zarr.json").exists() for d in (sb.cache / "staging").glob("*"))


def _readable_before_rerun(sb: Sandbox) -> str | None:
    """Every ref still leads to an entry that reads (no rerun needed after a killed --force)."""
    proc = sb.aina("show", "smooth", "rec-0")
    return None if proc.returncode == 0 else "smooth[rec-0] unreadable until the next run"


def _prepare_cached(sb: Sandbox) -> None:
    sb.run_json()


def _prepare_unreachable(sb: Sandbox) -> None:
    """Entries no ref points to any more (gc has work to do), plus the current ones."""
    sb.run_json()
    for offset in (0.1, 0.2, 0.3, 0.4, 0.6):
        sb.run_json(f"lift.offset={offset}")


def probes() -> list[tuple[str, object]]:
    rng = random.Random(27)
    remote = "cache.remote=file://{root}/remote"
    out = [
        ("first chunk written", killpoint_probe("first-chunk-written", "run", "-q", SLOW)),
        ("mid-stream (frame 6 of 12)", killpoint_probe("mid-stream", "run", "-q", SLOW)),
        ("sealing: before the manifest", killpoint_probe("before-seal", "run", "-q")),
        ("sealed, before the publish rename", killpoint_probe("after-seal-before-publish", "run", "-q")),
        ("published, before its ref", killpoint_probe("after-publish-before-ref", "run", "-q")),
        ("--force while replacing the entry", killpoint_probe("force-replacing", "run", "-q", "--force",
                                                            "smooth", prepare=_prepare_cached,
                                                            after_kill=_readable_before_rerun)),
        ("before the ledger write", killpoint_probe("mid-ledger-write", "run", "-q")),
        ("gc between two deletions", killpoint_probe("mid-gc", "gc", "--grace", "0", prepare=_prepare_unreachable)),
        ("cache push after 3 entries", killpoint_probe("mid-push", "cache", "push", remote, prepare=_prepare_cached)),
        ("-j 2: the parent alone, workers busy", signal_probe(("-j", "2", SLOW), _writing, group=False)),
        ("-j 2: the whole process group", signal_probe(("-j", "2", SLOW), _writing, group=True)),
    ]
    for i in range(3):
        delay = round(rng.uniform(0.0, 1.5), 2)
        out.append((f"-j 2 at a random moment ({delay} s into smooth), {'group' if i % 2 else 'parent'}",
                    signal_probe(("-j", "2", SLOW), _writing, group=bool(i % 2), delay_s=delay)))
    return out
