"""The runner: plan the selected nodes, verify the cached entries that will be read,
hand the rest to an executor, record refs / failures / ledger rows, summarise.

A failing item never stops the others; its dependents are skipped; nothing that
failed is published; the summary says what failed, why, and where the log is.
"""
from __future__ import annotations

import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from aina_pipe.engine.dag import Node, Pipeline, PipelineError
from aina_pipe.engine.executors import Executor
from aina_pipe.engine.job import JobResult, JobSpec
from aina_pipe.engine.ledger import append_rows
from aina_pipe.engine.plan import Planner, PlannedNode, match_items
from aina_pipe.engine.store import Store


def new_run_id() -> str:
    return time.strftime("%Y%m%dT%H%M%S", time.gmtime()) + "-" + uuid.uuid4().hex[:6]


@dataclass
class Outcome:
    stage: str
    item: str
    key: str | None
    status: str                  # cached | done | failed | skipped
    seconds: float = 0.0
    error: str | None = None
    log: str | None = None


@dataclass
class RunSummary:
    run_id: str
    task: str
    outcomes: list[Outcome] = field(default_factory=list)
    corrupt: list[str] = field(default_factory=list)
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

    def counts(self) -> dict[str, dict[str, int]]:
        table: dict[str, dict[str, int]] = {}
        for o in self.outcomes:
            row = table.setdefault(o.stage, {"cached": 0, "done": 0, "failed": 0, "skipped": 0})
            row[o.status] += 1
        return table


def run_pipeline(pipeline: Pipeline, store: Store, project_root: Path, executor: Executor, *,
                 targets: list[str] | None = None, items: str | None = None, force: list[str] = (),
                 verify_all: bool = False, codec: str = "auto", quiet: bool = False) -> RunSummary:
    from aina_pipe.engine.progress import StageProgress

    t0 = time.perf_counter()
    run_id = new_run_id()
    task = pipeline.task_name
    targets = list(targets or pipeline.stages)
    nodes = pipeline.select_nodes(targets, items)
    planned = Planner(pipeline, store, project_root).plan(nodes)
    summary = RunSummary(run_id, task)

    forced: set[Node] = set()
    for stage in force:
        if stage not in pipeline.stages:
            raise PipelineError(f"--force names unknown stage {stage!r}; stages are: {', '.join(pipeline.stages)}")
        forced |= match_items(nodes, stage, items)
    to_run = {n for n, p in planned.items() if p.error is None and (not p.cached or n in forced)}

    # Cached entries that this run reads (or all, with --verify) are checked first; a corrupt
    # entry is moved aside, reported, and recomputed.
    read_by_run = {d for n in to_run for d in planned[n].deps}
    for n in sorted((read_by_run if not verify_all else set(planned)) - to_run, key=nodes.index):
        p = planned[n]
        if p.cached and (problems := store.verify_entry(n.stage, p.key)):
            store.quarantine(n.stage, p.key)
            summary.corrupt.extend(problems)
            p.cached = False
            to_run.add(n)

    totals = {s: sum(1 for n in nodes if n.stage == s) for s in pipeline.upstream_stages(targets)}
    jobs: dict[str, JobSpec] = {}
    for n in nodes:
        p = planned[n]
        if n in to_run:
            jobs[f"{n.stage}/{n.item}"] = _job_spec(pipeline, store, project_root, p, run_id, codec, replace=n in forced)
    deps = {f"{n.stage}/{n.item}": {f"{d.stage}/{d.item}" for d in planned[n].deps if d in to_run} for n in to_run}

    outcomes: dict[Node, Outcome] = {}
    ledger_rows: list[dict] = []
    running: set[str] = set()

    with StageProgress(totals, quiet=quiet or not jobs) as progress:
        for n in nodes:
            p = planned[n]
            if p.error is not None:
                outcomes[n] = Outcome(n.stage, n.item, None, "failed", error=p.error)
                store.write_failure(task, n.stage, n.item, {"key": None, "error": p.error, "run_id": run_id, "time": time.time()})
                progress.finished(n.stage, n.item, "failed", p.error, was_running=False)
            elif n not in to_run:
                outcomes[n] = Outcome(n.stage, n.item, p.key, "cached")
                _record_success(store, task, n, p, run_id)
        for stage in totals:
            progress.cached(stage, sum(1 for o in outcomes.values() if o.stage == stage and o.status == "cached"))

        def on_start(spec: JobSpec) -> None:
            running.add(spec.label)
            progress.started(spec.stage, spec.item)

        def on_result(result: JobResult) -> None:
            n = Node(result.stage, result.item)
            was_running = f"{result.stage}[{result.item}]" in running
            running.discard(f"{result.stage}[{result.item}]")
            outcomes[n] = Outcome(n.stage, n.item, result.key, result.status, result.seconds, result.error, result.log)
            if result.status == "done":
                _record_success(store, task, n, planned[n], run_id)
            elif result.status == "failed":
                store.write_failure(task, n.stage, n.item, {"key": result.key, "error": result.error, "log": result.log,
                                                          "run_id": run_id, "time": time.time()})
            if was_running:
                ledger_rows.append({"run_id": run_id, "time": time.time(), "task": task, "stage": n.stage, "item": n.item,
                                    "key": result.key, "status": result.status, "seconds": result.seconds,
                                    "peak_rss_mb": result.peak_rss_mb, "host": result.host, "error": result.error,
                                    "nbytes": result.nbytes})
            progress.finished(n.stage, n.item, result.status, result.error, was_running)

        try:
            executor.execute(jobs, deps, on_start, on_result)
        finally:
            append_rows(store.layout.ledger, run_id, ledger_rows)

    summary.outcomes = [outcomes[n] for n in nodes if n in outcomes]
    summary.wall_seconds = time.perf_counter() - t0
    return summary


def _record_success(store: Store, task: str, node: Node, p: PlannedNode, run_id: str) -> None:
    ref = store.read_ref(task, node.stage, node.item)
    if ref is None or ref.get("key") != p.key:
        store.write_ref(task, node.stage, node.item, {"key": p.key, "record": p.record, "run_id": run_id,
                                                      "time": time.time()})
    store.clear_failure(task, node.stage, node.item)


def _job_spec(pipeline: Pipeline, store: Store, project_root: Path, p: PlannedNode, run_id: str, codec: str,
              replace: bool) -> JobSpec:
    spec = pipeline.stages[p.node.stage]
    return JobSpec(stage=spec.name, item=p.node.item, task=pipeline.task_name, key=p.key, fn=spec.fn,
                   params=dict(spec.params), inputs=p.inputs, context=p.context, wants_out=p.wants_out,
                   record=p.record, cache_root=str(store.root), codec=codec, run_id=run_id, replace=replace,
                   project_root=str(project_root))
