"""Doing the bad thing: SIGKILL mid-write, flipped bytes, concurrent publishes."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from aina_pipe.engine.store import Store


def _all_entries_have_manifests(cache):
    for d in (cache / "objects").glob("*/*/*"):
        assert (d / "manifest.json").is_file(), f"published entry without manifest: {d}"


def test_sigkill_during_a_write_publishes_nothing_and_the_next_run_completes(toy):
    proc = subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", "run", "-q", "smooth.sleep_s=0.3"],
                            cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    staging = toy.cache / "staging"
    deadline = time.time() + 60
    # wait until smooth is writing (its staging group exists) — ingest entries are already published then
    while time.time() < deadline:
        if any((d / "points" / "zarr.json").exists() for d in staging.glob("*")) and \
                len(list((toy.cache / "objects").glob("ingest/*/*"))) == 4:
            break
        time.sleep(0.01)
    else:
        proc.kill()
        pytest.fail("smooth never started writing")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    _all_entries_have_manifests(toy.cache)
    assert not list((toy.cache / "objects").glob("lift/*/*")) and not list((toy.cache / "objects").glob("pool/*/*"))
    assert any(staging.iterdir()), "the killed write should have left garbage in staging"
    summary = toy.run_json("smooth.sleep_s=0.05")
    assert {o["status"] for o in summary["outcomes"]} <= {"done", "cached"}
    assert toy.aina("verify", "--keep").returncode == 0
    gc = toy.aina("gc", "--grace", "0").stdout
    assert "staging leftover" in gc and not any(staging.iterdir())
    assert toy.executed(toy.run_json("smooth.sleep_s=0.05")) == set()


def _chunk_files(cache, stage, item):
    ref = json.loads((cache / "refs" / "demo" / stage / f"{item}.json").read_text())
    d = cache / "objects" / stage / ref["key"][:2] / ref["key"]
    return [p for p in d.rglob("*") if p.is_file() and "/c/" in p.as_posix()]


def _flip_byte(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_flipped_byte_is_caught_by_verify_and_by_the_next_run_that_reads_it(toy):
    toy.run_json()
    _flip_byte(_chunk_files(toy.cache, "smooth", "rec-0")[0])
    out = toy.aina("verify", "--keep", check=False)
    assert out.returncode == 1 and "fails its checksum" in out.stdout and "1 corrupt" in out.stdout
    summary = toy.run_json("lift.offset=0.7")  # lift reads smooth: the corrupt entry is caught and recomputed
    assert any("smooth" in c and "checksum" in c for c in summary["corrupt"])
    assert ("smooth", "rec-0") in toy.executed(summary)
    assert toy.aina("verify").returncode == 0


def test_verify_sets_a_corrupt_entry_aside_so_the_next_run_recomputes_it(toy):
    toy.run_json()
    _flip_byte(_chunk_files(toy.cache, "pool", "demo")[0])
    out = toy.aina("verify", check=False)
    assert out.returncode == 1 and "set aside" in out.stdout
    assert toy.executed(toy.run_json()) == {("pool", "demo")}
    assert toy.aina("verify").returncode == 0


def test_two_publishes_of_one_key_first_wins_atomically(tmp_path):
    store = Store(tmp_path / "cache")
    key = "ab" * 32
    dirs = []
    for payload in (b"first", b"second"):
        d = store.new_staging_dir()
        (d / "data.bin").write_bytes(payload)
        store.seal(d, {"stage": "s", "key": key, "record": {}, "arrays": {}, "attrs": {}})
        dirs.append(d)
    assert store.publish(dirs[0], "s", key) is True
    assert store.publish(dirs[1], "s", key) is False
    assert (store.layout.entry_dir("s", key) / "data.bin").read_bytes() == b"first"
    assert not dirs[1].exists() and store.verify_entry("s", key) == []


def test_a_forced_replace_never_leaves_the_entry_absent(tmp_path, monkeypatch):
    """--force publishes over an existing entry; a kill at any rename must leave a readable entry."""
    store = Store(tmp_path / "cache")
    key = "cd" * 32
    for payload, replace in ((b"old", False), (b"new", True)):
        d = store.new_staging_dir()
        (d / "data.bin").write_bytes(payload)
        store.seal(d, {"stage": "s", "key": key, "record": {}, "arrays": {}, "attrs": {}})
        if replace:
            seen, rename = [], os.rename
            monkeypatch.setattr(os, "rename", lambda a, b: (seen.append(store.read_manifest("s", key) is not None),
                                                            rename(a, b)))
        store.publish(d, "s", key, replace=replace)
    assert all(seen), "an os.rename of the replace ran while the entry had no manifest (a kill there loses it)"
    assert (store.layout.entry_dir("s", key) / "data.bin").read_bytes() == b"new"
    assert store.verify_entry("s", key) == [] and not list(store.layout.staging.glob("replaced-*"))


def test_two_runs_on_one_cache_at_once_both_succeed_and_compute_each_entry_once(toy):
    cmd = [sys.executable, "-m", "aina_pipe.cli", "run", "--json", "smooth.sleep_s=0.02"]
    procs = [subprocess.Popen(cmd, cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert toy.aina("verify").returncode == 0
    import pyarrow.parquet as pq

    rows = [r for f in (toy.cache / "ledger").glob("*.parquet") for r in pq.read_table(f).to_pylist()]
    published = [(r["stage"], r["item"]) for r in rows if r["published"]]
    assert sorted(published) == sorted(set(published)) and len(published) == 13  # the per-key lease: once each
    assert toy.executed(toy.run_json("smooth.sleep_s=0.02")) == set()


def test_a_dead_holders_lease_is_broken(toy):
    from aina_pipe.engine.lease import Lease

    toy.run_json()
    summary = toy.run_json("lift.offset=0.25")
    key = next(o["key"] for o in summary["outcomes"] if o["stage"] == "lift" and o["item"] == "rec-0")
    # a lease left by a process that no longer exists, for an entry that must be recomputed
    store = Store(toy.cache)
    store.quarantine("lift", key)
    lease = store.layout.lease_path("lift", key)
    lease.parent.mkdir(parents=True, exist_ok=True)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    import socket

    lease.write_text(json.dumps({"host": socket.gethostname(), "pid": int(dead.stdout), "run_id": "gone"}))
    assert Lease(lease).is_stale()
    t = time.time()
    again = toy.run_json("lift.offset=0.25")
    assert ("lift", "rec-0") in toy.executed(again) and time.time() - t < 20
    assert not lease.exists()


def test_a_tampered_manifest_is_not_trusted(tmp_path):
    store = Store(tmp_path / "cache")
    key = "cd" * 32
    d = store.new_staging_dir()
    store.seal(d, {"stage": "s", "key": key, "record": {"params": {"a": 1}}, "arrays": {}, "attrs": {}})
    store.publish(d, "s", key)
    m = store.layout.manifest_path("s", key)
    m.write_text(m.read_text().replace('"a": 1', '"a": 2'))
    assert store.read_manifest("s", key) is None
    assert "manifest" in store.verify_entry("s", key)[0]


def test_sigterm_to_a_parallel_run_stops_its_workers_and_loses_nothing(toy):
    """A batch scheduler pre-empts with SIGTERM to the run's process alone: the workers must not
    go on computing as orphans, and the next run completes from what was published."""
    import psutil

    proc = subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", "run", "-q", "-j", "2", "smooth.sleep_s=0.5"],
                            cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    staging = toy.cache / "staging"
    deadline = time.time() + 60
    while time.time() < deadline and not any((d / "points" / "zarr.json").exists() for d in staging.glob("*")):
        time.sleep(0.02)
    workers = psutil.Process(proc.pid).children(recursive=True)
    assert workers, "the run should have started worker processes"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and b"interrupted" in err
    gone, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive, f"workers still running after the run ended: {[p.pid for p in alive]}"
    _all_entries_have_manifests(toy.cache)
    summary = toy.run_json("smooth.sleep_s=0.0")
    assert {o["status"] for o in summary["outcomes"]} <= {"done", "cached"}
