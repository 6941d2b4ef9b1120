"""Execution of one (stage, item) node: the only place a stage function is called.

`run_job` runs wherever the executor puts it (this process, a pool worker, a
Dask worker): it opens the upstream entries read-only, calls the stage, writes
the result into staging, seals and publishes it, and returns a small picklable
`JobResult` — never arrays.
"""
from __future__ import annotations

import contextlib
import importlib
import os
import socket
import shutil
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from aina_pipe.engine.layout import check_name
from aina_pipe.engine.lease import Lease
from aina_pipe.engine.store import Store
from aina_pipe.engine.writer import EntryWriter


@dataclass
class JobSpec:
    stage: str
    item: str
    task: str
    key: str
    fn: str
    params: dict
    inputs: dict            # name -> ["one", stage, key] | ["many", stage, {item: key}]
    context: dict           # extra keyword arguments: recording / task records
    wants_out: bool
    record: dict            # the key record, stored in the manifest
    cache_root: str
    codec: str = "auto"
    run_id: str = "manual"
    replace: bool = False   # --force: replace an existing entry with the same key
    project_root: str | None = None  # put on sys.path so stage modules import in any worker
    remote: dict | None = None       # remote tier spec: upload what this job publishes
    lease_ttl_s: float = 30.0        # see lease.py

    @property
    def label(self) -> str:
        return f"{self.stage}[{self.item}]"


@dataclass
class JobResult:
    stage: str
    item: str
    key: str
    status: str             # "done" | "failed"
    seconds: float = 0.0
    peak_rss_mb: float = float("nan")
    host: str = field(default_factory=socket.gethostname)
    error: str | None = None
    log: str | None = None
    published: bool = False  # False for "done" means an identical entry was published first
    nbytes: int = 0
    remote_error: str | None = None  # the upload failed (the local entry is fine)


class StageOutputError(TypeError):
    pass


def _reset_peak_rss() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def _peak_rss_mb() -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@contextlib.contextmanager
def captured_output(log: Path):
    """Send everything written to file descriptors 1 and 2 (Python and native
    libraries alike) to `log` while the stage runs."""
    log.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log, "ab") as fh:
        os.dup2(fh.fileno(), 1)
        os.dup2(fh.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


class CodeChanged(RuntimeError):
    """The code on disk is not the code the entry's key was computed from."""


_LOADED: dict[str, str] = {}  # module -> fingerprint of the source this process imported it from


def load_stage_function(spec: JobSpec):
    """Import the stage function, making sure the code that runs is the code in the key:
    the files must still match the planned fingerprints, and modules this (long-lived,
    e.g. Dask) process imported from an older version are reloaded first."""
    from aina_pipe.engine.fingerprint import CodeFingerprinter

    module, _, name = spec.fn.partition(":")
    wanted = spec.record["code"]["modules"]
    if spec.project_root:
        current = CodeFingerprinter(spec.project_root, Store(spec.cache_root).layout.memo / "code.json").module_hashes(module)
        changed = sorted(m for m in set(wanted) | set(current) if wanted.get(m) != current.get(m))
        if changed:
            raise CodeChanged(f"{', '.join(changed)} changed on disk after the run was planned; run again")
    stale = [m for m in wanted if m in sys.modules and _LOADED.get(m, wanted[m]) != wanted[m]]
    for m in sorted(stale, key=lambda m: m == module):  # helpers first, the stage module last
        importlib.reload(sys.modules[m])
    fn = getattr(importlib.import_module(module), name, None)
    if fn is None:
        raise ImportError(f"{module} has no function {name!r}")
    _LOADED.update(wanted)
    return fn


def open_inputs(store: Store, inputs: dict) -> dict:
    opened = {}
    for name, (kind, stage, ref) in inputs.items():
        if kind == "one":
            opened[name] = store.open_entry(stage, ref)
        else:
            opened[name] = {item: store.open_entry(stage, key) for item, key in ref.items()}
    return opened


def _store_result(writer: EntryWriter, result, label: str) -> None:
    if result is None:
        return
    attrs = {}
    if isinstance(result, tuple) and len(result) == 2 and isinstance(result[0], dict):
        result, attrs = result
    if not isinstance(result, dict):
        raise StageOutputError(f"{label} returned {type(result).__name__}; a stage returns "
                               "{name: array | (array, attrs)}, optionally with a dict of attrs: (arrays, attrs)")
    for name, value in result.items():
        check_name("array", name)
        if isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], dict):
            writer.write(name, value[0], **value[1])
        else:
            writer.write(name, value)
    writer.set_attrs(**(attrs or {}))


def _upload(spec: JobSpec, store: Store) -> str | None:
    """Write-through to the remote tier; returns the error text if it failed."""
    if not spec.remote:
        return None
    from aina_pipe.engine.remote import tier_from_spec

    try:
        tier = tier_from_spec(spec.remote)
        if not tier.available:
            return tier.warning
        tier.upload(spec.stage, spec.key, store)
        return None
    except Exception as exc:  # the entry is safe locally; the runner warns once
        return f"upload of {spec.label} to the remote cache failed: {type(exc).__name__}: {exc}"


def run_job(spec: JobSpec) -> JobResult:
    """Run one node; the stage's own output (stdout/stderr, native libraries included)
    goes to logs/<run>/<stage>/<item>.log, which is kept when non-empty or on failure."""
    store = Store(spec.cache_root)
    log = store.layout.log_path(spec.run_id, spec.stage, spec.item)
    t0 = time.perf_counter()
    lease = Lease(store.layout.lease_path(spec.stage, spec.key), ttl=spec.lease_ttl_s, run_id=spec.run_id)
    while not lease.try_acquire():  # someone else is computing this key: wait for their entry
        if store.has_entry(spec.stage, spec.key) and not spec.replace:
            return JobResult(spec.stage, spec.item, spec.key, "done", seconds=time.perf_counter() - t0,
                             published=False, remote_error=_upload(spec, store))
        if lease.is_stale():
            lease.break_stale()
            continue
        time.sleep(0.05)
    try:
        if store.has_entry(spec.stage, spec.key) and not spec.replace:  # published while we waited
            return JobResult(spec.stage, spec.item, spec.key, "done", seconds=time.perf_counter() - t0,
                             published=False, remote_error=_upload(spec, store))
        return _compute(spec, store, log)
    finally:
        lease.release()


def _compute(spec: JobSpec, store: Store, log: Path) -> JobResult:
    started = time.time()
    t0 = time.perf_counter()
    _reset_peak_rss()
    staging = None
    try:
        with captured_output(log):
            if spec.project_root and spec.project_root not in sys.path:
                sys.path.insert(0, spec.project_root)
            fn = load_stage_function(spec)
            kwargs = dict(open_inputs(store, spec.inputs))
            kwargs.update(spec.params)
            kwargs.update(spec.context)
            staging = store.new_staging_dir()
            checkpoints = store.layout.checkpoint_dir(spec.stage, spec.key)
            writer = EntryWriter(staging, codec=spec.codec, checkpoint_dir=checkpoints)
            if spec.wants_out:
                kwargs["out"] = writer
            _store_result(writer, fn(**kwargs), spec.label)
            written = writer.finish()
        seconds = time.perf_counter() - t0
        manifest = store.seal(staging, {
            "stage": spec.stage, "key": spec.key, "record": spec.record,
            "produced_for": {"task": spec.task, "item": spec.item, "run_id": spec.run_id},
            "arrays": writer.arrays, "file_dirs": writer.file_dirs, "attrs": writer.attrs,
            "timings": {"started": started, "seconds": seconds, "stage": writer.timings}, "peak_rss_mb": _peak_rss_mb(),
        }, written)
        published = store.publish(staging, spec.stage, spec.key, replace=spec.replace)
        staging = None
        shutil.rmtree(checkpoints, ignore_errors=True)
        if log.stat().st_size == 0:
            log.unlink()
        return JobResult(spec.stage, spec.item, spec.key, "done", seconds=seconds, peak_rss_mb=manifest["peak_rss_mb"],
                         published=published, nbytes=sum(s for s, _ in manifest["files"].values()),
                         remote_error=_upload(spec, store))
    except Exception as exc:  # a failing stage must not stop the other items
        with open(log, "a") as fh:
            fh.write(f"\nstage {spec.stage}, item {spec.item}, key {spec.key}\n\n{traceback.format_exc()}")
        return JobResult(spec.stage, spec.item, spec.key, "failed", seconds=time.perf_counter() - t0,
                         peak_rss_mb=_peak_rss_mb(), error=f"{type(exc).__name__}: {exc}", log=str(log))
    finally:
        if staging is not None:
            store.discard_staging(staging)
