"""The Dask executor on a real LocalCluster (2 worker processes): same entries as the local
executor, failures and skips, and a worker SIGKILLed in the middle of a task."""
import json
import os
import signal
import sys
import time

import pytest

pytest.importorskip("distributed")

from conftest import RECORDINGS  # noqa: E402

CHAIN = [(s, r) for s in ("ingest", "smooth", "lift") for r in RECORDINGS] + [("pool", "demo")]


def _manifests(cache):
    """{(stage, key): {file: checksum}} of every published entry."""
    out = {}
    for m in cache.glob("objects/*/*/*/manifest.json"):
        data = json.loads(m.read_text())
        out[(m.parent.parent.parent.name, m.parent.name)] = {f: v[1] for f, v in data["files"].items()}
    return out


def test_dask_run_matches_the_local_executor_and_then_is_cached(toy):
    dask_dir, local_dir = toy.root / "cache-dask", toy.root / "cache-local"
    first = toy.run_json("-j", "2", "executor.name=dask", f"cache.dir={dask_dir}")
    assert toy.executed(first) == set(CHAIN)
    assert all(o["status"] == "done" for o in first["outcomes"])
    toy.run_json("-j", "2", f"cache.dir={local_dir}")
    via_dask, via_local = _manifests(dask_dir), _manifests(local_dir)
    assert len(via_dask) == len(CHAIN)
    assert via_dask.keys() == via_local.keys()
    for entry, files in via_dask.items():
        assert files == via_local[entry], entry
    # the ledger got a row per executed job (on_start was called for every job)
    history = toy.aina("history", f"cache.dir={dask_dir}").stdout
    assert "pool" in history and "smooth" in history
    again = toy.run_json("-j", "2", "executor.name=dask", f"cache.dir={dask_dir}")
    assert toy.executed(again) == set()


def test_a_failing_item_under_dask_fails_alone_and_skips_its_dependents(toy):
    summary = toy.run_json("-j", "2", "executor.name=dask", "smooth.fail_items=[rec-1]", expect_rc=1)
    by = {(o["stage"], o["item"]): o for o in summary["outcomes"]}
    assert by[("smooth", "rec-1")]["status"] == "failed"
    assert "broken on purpose" in by[("smooth", "rec-1")]["error"]
    assert "rec-1" in open(by[("smooth", "rec-1")]["log"]).read()
    assert by[("lift", "rec-1")]["status"] == "skipped"
    assert "smooth[rec-1]" in by[("lift", "rec-1")]["error"]
    assert by[("pool", "demo")]["status"] == "skipped"
    for r in ("rec-0", "rec-2", "scene-0"):
        for stage in ("ingest", "smooth", "lift"):
            assert by[(stage, r)]["status"] == "done", (stage, r)
    assert by[("ingest", "rec-1")]["status"] == "done"


def _run_killing_one_worker(toy, monkeypatch, retries):
    """Run the toy pipeline in-process on DaskExecutor(2) and SIGKILL the worker process running
    the first smooth task 0.5 s after it started (each smooth task runs ~2.4 s)."""
    from aina_pipe.engine.executors.dask import DaskExecutor
    from aina_pipe.engine.runner import run_pipeline

    for k, v in toy.env.items():
        if k.startswith("AINA_") or k == "XDG_CACHE_HOME":
            monkeypatch.setenv(k, v)
    monkeypatch.chdir(toy.root)
    monkeypatch.setattr(sys, "path", list(sys.path))  # Context puts the toy project on sys.path
    from aina_pipe.engine.project import Context

    ctx = Context(["smooth.sleep_s=0.2"])
    dask = DaskExecutor(2, retries=retries)
    killed = []

    class KillingExecutor:
        def execute(self, jobs, deps, on_start, on_result):
            def start(spec):
                on_start(spec)
                where = dask.where.get(spec.label)
                if spec.stage == "smooth" and not killed and where:
                    time.sleep(0.5)
                    os.kill(where["pid"], signal.SIGKILL)
                    killed.append((spec.label, where["pid"]))

            dask.execute(jobs, deps, start, on_result)

    t0 = time.perf_counter()
    summary = run_pipeline(ctx.pipeline, ctx.store, ctx.root, KillingExecutor(), quiet=True)
    elapsed = time.perf_counter() - t0
    assert killed, "no smooth task was seen starting"
    label, pid = killed[0]
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert elapsed < 30
    return summary, dask, label, pid


def test_a_worker_killed_mid_task_is_retried_and_the_run_completes(toy, monkeypatch):
    summary, dask, label, pid = _run_killing_one_worker(toy, monkeypatch, retries=2)
    by = {(o.stage, o.item): o for o in summary.outcomes}
    assert {k: o.status for k, o in by.items()} == {k: "done" for k in CHAIN}, [o.error for o in summary.outcomes]
    assert summary.exit_code == 0
    assert dask.where[label]["pid"] != pid  # the job ran again, on another worker process
    verify = toy.aina("verify")
    assert f"verified {len(CHAIN)} entries: {len(CHAIN)} intact, 0 corrupt" in verify.stdout, verify.stdout
    # and everything is cached now
    assert toy.executed(toy.run_json("smooth.sleep_s=0.2")) == set()


def test_a_worker_death_beyond_the_retries_fails_that_job_and_skips_its_dependents(toy, monkeypatch):
    summary, _, label, _ = _run_killing_one_worker(toy, monkeypatch, retries=0)
    item = label[len("smooth["):-1]
    by = {(o.stage, o.item): o for o in summary.outcomes}
    assert len(by) == len(CHAIN)
    assert by[("smooth", item)].status == "failed"
    assert "worker died" in by[("smooth", item)].error
    assert summary.exit_code == 1
    failure = json.loads((toy.cache / "failures" / "demo" / "smooth" / f"{item}.json").read_text())
    assert "worker died" in failure["error"]
    # Dask also blames a task that was only waiting on the dead worker (see executors/dask.py's
    # docstring): every failure is a worker death, its dependents are skipped, the rest is done
    failed = {k for k, o in by.items() if o.status == "failed"}
    assert all("worker died" in by[k].error for k in failed)
    assert {k[0] for k in failed} == {"smooth"}
    failed_items = {k[1] for k in failed}
    for (stage, it), o in by.items():
        if stage == "lift" and it in failed_items:
            assert o.status == "skipped" and f"smooth[{it}]" in o.error
        elif stage == "pool":
            assert o.status == "skipped"
        elif (stage, it) not in failed:
            assert o.status == "done", (stage, it, o.status, o.error)
