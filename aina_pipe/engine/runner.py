"""The runner: plan the selected nodes, set aside the entries the plan found damaged,
verify the cached entries that will be read, hand the rest to an executor, record
refs / failures / ledger rows, summarise.

A failing item never stops the others; its dependents are skipped; nothing that
failed is published; the summary says what failed, why, and where the log is.
"""
from __future__ import annotations

import fnmatch
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from aina_pipe.engine.dag import Node, Pipeline, PipelineError
from aina_pipe.engine.executors import Executor
from aina_pipe.engine.job import JobResult, JobSpec
from aina_pipe.engine.ledger import LedgerWriter
from aina_pipe.engine.plan import Planner, PlannedNode, match_items
from aina_pipe.engine.store import Store
from aina_pipe.engine.writer import read_progress

if TYPE_CHECKING:
    from aina_pipe.engine.remote import RemoteTier


def new_run_id() -> str:
    return time.strftime("%Y%m%dT%H%M%S", time.gmtime()) + "-" + uuid.uuid4().hex[:6]


@dataclass
class Outcome:
    stage: str
    item: str
    key: str | None
    status: str                  # cached | fetched | done | failed | skipped
    seconds: float = 0.0
    error: str | None = None
    log: str | None = None
    environment: str | None = None   # the machine failed, not the item: "disk full at /data"


@dataclass
class RunSummary:
    run_id: str
    task: str
    outcomes: list[Outcome] = field(default_factory=list)
    corrupt: list[str] = field(default_factory=list)
    damaged: list[dict] = field(default_factory=list)  # {stage, item, key, problem}: set aside, not cached
    warnings: list[str] = field(default_factory=list)
    fetched_bytes: int = 0
    wall_seconds: float = 0.0

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == "failed"]

    @property
    def skipped(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == "skipped"]

    @property
    def executed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status in ("done", "failed")]

    @property
    def exit_code(self) -> int:
        return 1 if self.failed or self.skipped else 0

    def environment_failures(self) -> dict[str, list[Outcome]]:
        """{what failed ("disk full at /data"): the failures it caused}."""
        out: dict[str, list[Outcome]] = {}
        for o in self.failed:
            if o.environment:
                out.setdefault(o.environment, []).append(o)
        return out

    def warn(self, text: str) -> None:
        """Add a warning, once."""
        if text not in self.warnings:
            self.warnings.append(text)

    def counts(self) -> dict[str, dict[str, int]]:
        table: dict[str, dict[str, int]] = {}
        for o in self.outcomes:
            row = table.setdefault(o.stage, {"cached": 0, "fetched": 0, "done": 0, "failed": 0, "skipped": 0})
            row[o.status] += 1
        return table


def run_pipeline(pipeline: Pipeline, store: Store, project_root: Path, executor: Executor, *,
                 targets: list[str] | None = None, items: str | None = None, force: list[str] = (),
                 verify_all: bool = False, codec: str = "auto", quiet: bool = False,
                 remote: "RemoteTier | None" = None) -> RunSummary:
    """Plan, bring in what the tiers hold, execute the rest, record it: one run's summary."""
    from aina_pipe.engine.progress import StageProgress

    t0 = time.perf_counter()
    run_id = new_run_id()
    targets = list(targets or pipeline.stages)
    nodes = pipeline.select_nodes(targets, items)
    _check_items_glob(pipeline, targets, items)
    planned = Planner(pipeline, store, project_root).plan(nodes)
    summary = RunSummary(run_id, pipeline.task_name)
    wanted, forced = _wanted_and_forced(pipeline, nodes, targets, items, force, summary)
    _set_aside_damaged(store, nodes, planned, summary)
    to_run, fetched = _bring_in(nodes, planned, wanted | forced, forced, store, remote, verify_all, summary)
    remote_spec = remote.spec if remote is not None and remote.available else None
    jobs = {_job_id(n): _job_spec(pipeline, store, project_root, planned[n], run_id, codec, replace=n in forced,
                                  remote=remote_spec)
            for n in nodes if n in to_run}
    deps = {_job_id(n): {_job_id(d) for d in planned[n].deps if d in to_run} for n in to_run}

    totals = {s: sum(1 for n in nodes if n.stage == s) for s in pipeline.upstream_stages(targets)}
    with StageProgress(totals, quiet=quiet or not jobs) as progress:
        recorder = _Recorder(store, pipeline.task_name, run_id, planned, summary, progress, remote, jobs)
        for n in nodes:
            if n not in to_run:
                recorder.not_run(n, fetched=n in fetched)
        for stage in totals:
            progress.cached(stage, sum(1 for o in recorder.outcomes.values()
                                       if o.stage == stage and o.status in ("cached", "fetched")))
        _execute(executor, jobs, deps, recorder, store, progress)

    if remote is not None and remote.warning:
        summary.warn(remote.warning)
    summary.outcomes = [recorder.outcomes[n] for n in nodes if n in recorder.outcomes]
    summary.wall_seconds = time.perf_counter() - t0
    return summary


def _job_id(n: Node) -> str:
    return f"{n.stage}/{n.item}"


def _wanted_and_forced(pipeline: Pipeline, nodes: list[Node], targets: list[str], items: str | None,
                       force: list[str], summary: RunSummary) -> tuple[set[Node], set[Node]]:
    """The selected nodes of the targets, and those --force recomputes (a warning for a
    --force stage that --items leaves empty)."""
    forced: set[Node] = set()
    for stage in force:
        if stage not in pipeline.stages:
            raise PipelineError(f"--force names unknown stage {stage!r}; stages are: {', '.join(pipeline.stages)}")
        forced |= match_items(nodes, stage, items)
    wanted = {n for t in targets for n in match_items(nodes, t, items if pipeline.stages[t].per == "recording" else None)}
    for stage in force:
        if not any(n.stage == stage for n in forced):
            summary.warnings.append(f"--force {stage}: nothing selected (--items {items!r} matches none of its items)")
    return wanted, forced


def _bring_in(nodes: list[Node], planned: dict[Node, PlannedNode], need: set[Node], forced: set[Node],
              store: Store, remote, verify_all: bool, summary: RunSummary) -> tuple[set[Node], set[Node]]:
    """What to compute, and what was fetched from the remote: work out what to compute and what
    to fetch (the remote is listed only for stages with something to compute), then fetch remote
    hits (verified) and verify the cached entries the computation will read. A corrupt entry
    (either tier) is set aside, reported and recomputed, so repeat until nothing changes."""
    remote_keys: dict[str, set[str]] = {}
    fetched: set[Node] = set()
    verified: set[Node] = set()
    while True:
        to_run, to_fetch = _work(nodes, planned, need, forced, remote_keys)
        if _list_remote(remote, [n.stage for n in nodes if n in to_run and n not in forced], remote_keys, summary):
            continue
        changed = _take_fetched(remote, store, planned, to_fetch, remote_keys, fetched, summary)
        check = {d for n in to_run for d in planned[n].deps} | (set(planned) if verify_all else set())
        for n in sorted(check - to_run - fetched - verified, key=nodes.index):
            verified.add(n)
            p = planned[n]
            if p.cached and (problems := store.verify_entry(n.stage, p.key)):
                store.quarantine(n.stage, p.key, problems[0])
                summary.corrupt.extend(problems)
                p.cached = False
                changed = True
        if not changed:
            return to_run, fetched


def _take_fetched(remote, store: Store, planned: dict[Node, PlannedNode], to_fetch: list[Node],
                  remote_keys: dict[str, set[str]], fetched: set[Node], summary: RunSummary) -> bool:
    """Fetch `to_fetch`; a node fetched is cached, one that failed is dropped from the remote's
    keys (reported unless it was simply gone). Whether any failed."""
    changed = False
    for n, result in _fetch_all(remote, store, planned, to_fetch):
        if isinstance(result, Exception):
            from aina_pipe.engine.remote import RemoteCorrupt, RemoteUnavailable

            if isinstance(result, RemoteCorrupt):
                summary.corrupt.append(str(result))
            elif not isinstance(result, FileNotFoundError):
                summary.warn(str(result) if isinstance(result, RemoteUnavailable)
                             else f"{type(result).__name__}: {result}")
            remote_keys.get(n.stage, set()).discard(planned[n].key)
            changed = True
        else:
            planned[n].cached = True
            fetched.add(n)
            summary.fetched_bytes += result
    return changed


class _Recorder:
    """Records each node's outcome: refs and failures in the store, ledger rows for what ran,
    the progress display, and the summary's warnings (a remote that fails takes it off the
    jobs not yet started)."""

    def __init__(self, store: Store, task: str, run_id: str, planned: dict[Node, PlannedNode],
                 summary: RunSummary, progress, remote, jobs: dict[str, JobSpec]):
        self.store, self.task, self.run_id, self.planned = store, task, run_id, planned
        self.summary, self.progress, self.remote, self.jobs = summary, progress, remote, jobs
        self.outcomes: dict[Node, Outcome] = {}
        self.ledger = LedgerWriter(store.layout.ledger, run_id)
        self.running: dict[str, JobSpec] = {}  # label -> spec of the jobs running now

    def not_run(self, n: Node, fetched: bool) -> None:
        """A node with nothing to compute: failed at planning, or cached (or fetched)."""
        p = self.planned[n]
        if p.error is not None:
            self.outcomes[n] = Outcome(n.stage, n.item, None, "failed", error=p.error)
            self.store.write_failure(self.task, n.stage, n.item, {"key": None, "error": p.error, "run_id": self.run_id,
                                                                  "time": time.time()})
            self.progress.finished(n.stage, n.item, "failed", p.error, was_running=False)
        elif p.cached:
            self.outcomes[n] = Outcome(n.stage, n.item, p.key, "fetched" if fetched else "cached")
            _record_success(self.store, self.task, n, p, self.run_id)

    def on_start(self, spec: JobSpec) -> None:
        self.running[spec.label] = spec
        self.progress.started(spec.stage, spec.item)

    def on_result(self, result: JobResult) -> None:
        n = Node(result.stage, result.item)
        was_running = self.running.pop(f"{result.stage}[{result.item}]", None) is not None
        self.outcomes[n] = Outcome(n.stage, n.item, result.key, result.status, result.seconds, result.error,
                                   result.log, result.environment)
        if result.status == "done":
            _record_success(self.store, self.task, n, self.planned[n], self.run_id)
            for w in result.warnings:
                self.summary.warn(f"{n.stage}[{n.item}]: {w}")
        elif result.status == "failed":
            self.store.write_failure(self.task, n.stage, n.item, {"key": result.key, "error": result.error,
                                                                  "log": result.log, "run_id": self.run_id,
                                                                  "time": time.time()})
        if result.remote_error and self.remote is not None and self.remote.available:
            self.remote.available = False  # one warning; jobs not yet started stay local
            self.summary.warnings.append(result.remote_error)
            for spec in self.jobs.values():
                spec.remote = None
        if was_running:
            self.ledger.add({"run_id": self.run_id, "time": time.time(), "task": self.task, "stage": n.stage,
                             "item": n.item, "key": result.key, "status": result.status,
                             "published": result.published, "seconds": result.seconds,
                             "peak_rss_mb": result.peak_rss_mb, "host": result.host, "error": result.error,
                             "nbytes": result.nbytes})
        self.progress.finished(n.stage, n.item, result.status, result.error, was_running)


def _execute(executor: Executor, jobs: dict[str, JobSpec], deps: dict[str, set[str]], recorder: _Recorder,
             store: Store, progress) -> None:
    """Run the jobs, showing what long stages report through out.progress(...) once a second."""
    stop = threading.Event()

    def show_job_progress() -> None:
        while not stop.wait(1.0):
            for spec in list(recorder.running.values()):
                note = read_progress(store.layout.checkpoint_dir(spec.stage, spec.key))
                if note:
                    progress.note(spec.stage, f"{spec.item}: {note}")

    poller = threading.Thread(target=show_job_progress, daemon=True)
    poller.start()
    try:
        executor.execute(jobs, deps, recorder.on_start, recorder.on_result)
    finally:
        stop.set()
        poller.join()
        recorder.ledger.flush()


def _work(nodes: list[Node], planned: dict[Node, PlannedNode], need: set[Node], forced: set[Node],
          remote_keys: dict[str, set[str]]) -> tuple[set[Node], list[Node]]:
    """Walk from the wanted nodes upstream: a node that is cached needs nothing; one the
    remote has is fetched; anything else is computed, and its inputs are needed."""
    need = set(need)
    to_run: set[Node] = set()
    to_fetch: list[Node] = []
    for n in reversed(nodes):
        p = planned[n]
        if n not in need or p.error is not None:
            continue
        if n not in forced:
            if p.cached:
                continue
            if p.key in remote_keys.get(n.stage, ()):
                to_fetch.append(n)
                continue
        to_run.add(n)
        need.update(p.deps)
    return to_run, to_fetch[::-1]


def _set_aside_damaged(store: Store, nodes: list[Node], planned: dict[Node, PlannedNode], summary: RunSummary) -> None:
    """Quarantine the entries the plan found damaged (they are not cached: the run recomputes
    those it needs) and name them in the summary."""
    for n in nodes:
        p = planned[n]
        if p.damaged:
            store.quarantine(n.stage, p.key, p.damaged)
            summary.damaged.append({"stage": n.stage, "item": n.item, "key": p.key, "problem": p.damaged})


def _check_items_glob(pipeline: Pipeline, targets: list[str], items: str | None) -> None:
    """--items must match some recording of a per-recording target."""
    per_recording = [t for t in targets if pipeline.stages[t].per == "recording"]
    pool = list(dict.fromkeys(i for t in per_recording for i in pipeline.items(t)))
    if not items or not pool or any(fnmatch.fnmatchcase(i, items) for i in pool):
        return
    shown = ", ".join(pool[:5]) + (f", … ({len(pool)} in all)" if len(pool) > 5 else "")
    raise PipelineError(f"--items {items!r} matches no recording of {', '.join(targets)} (recordings: {shown})")


def _list_remote(remote, stages: list[str], remote_keys: dict[str, set[str]], summary: RunSummary) -> bool:
    """List the remote's keys of the stages not listed yet; whether any were. After one failure
    the remote answers nothing more (its stages count as listed, empty)."""
    todo = [s for s in dict.fromkeys(stages) if s not in remote_keys]
    if remote is None or not todo:
        return False
    from aina_pipe.engine.remote import RemoteUnavailable

    for stage in todo:
        try:
            remote_keys[stage] = remote.keys(stage)
        except RemoteUnavailable as exc:
            remote_keys.update((s, set()) for s in todo if s not in remote_keys)
            summary.warn(str(exc))
            break
    return True


def _fetch_all(remote, store: Store, planned: dict[Node, PlannedNode], to_fetch: list[Node]):
    """(node, bytes fetched | exception) for each node, downloaded by a few threads."""
    if not to_fetch:
        return []
    from concurrent.futures import ThreadPoolExecutor

    def one(n: Node):
        if store.has_entry(n.stage, planned[n].key):  # another run published it meanwhile
            return n, 0
        try:
            return n, remote.fetch(n.stage, planned[n].key, store)
        except Exception as exc:  # reported by the caller; the node is computed instead
            return n, exc

    with ThreadPoolExecutor(max_workers=4) as pool:
        return list(pool.map(one, to_fetch))


REF_HISTORY = 4  # earlier keys a ref keeps (and gc spares), so switching params back and forth stays cached


def _record_success(store: Store, task: str, node: Node, p: PlannedNode, run_id: str) -> None:
    ref = store.read_ref(task, node.stage, node.item)
    if ref is None or ref.get("key") != p.key:
        recent = ([ref["key"], *ref.get("recent", [])] if ref else [])
        recent = [k for k in dict.fromkeys(recent) if k != p.key][:REF_HISTORY]
        store.write_ref(task, node.stage, node.item, {"key": p.key, "record": p.record, "run_id": run_id,
                                                      "time": time.time(), "recent": recent})
    store.clear_failure(task, node.stage, node.item)


def _job_spec(pipeline: Pipeline, store: Store, project_root: Path, p: PlannedNode, run_id: str, codec: str,
              replace: bool, remote: dict | None) -> JobSpec:
    spec = pipeline.stages[p.node.stage]
    return JobSpec(stage=spec.name, item=p.node.item, task=pipeline.task_name, key=p.key, fn=spec.fn,
                   params=dict(p.params), inputs=p.inputs, context=p.context, wants_out=p.wants_out,
                   record=p.record, cache_root=str(store.root), codec=codec, run_id=run_id, replace=replace,
                   project_root=str(project_root), remote=remote)
