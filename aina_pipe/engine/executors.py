"""Executors run a graph of jobs: {job id: JobSpec} with {job id: upstream job ids}.

The runner knows only this interface, so a Dask executor is one more class.
An executor calls `on_start(spec)` when a job starts and `on_result(result)` for
every job (dependents of a failed job get a "skipped" result without running).
"""
from __future__ import annotations

from typing import Callable, Protocol

from aina_pipe.engine.job import JobResult, JobSpec, run_job


class Executor(Protocol):
    def execute(self, jobs: dict[str, JobSpec], deps: dict[str, set[str]],
                on_start: Callable[[JobSpec], None], on_result: Callable[[JobResult], None]) -> None: ...


def skipped(spec: JobSpec, failed_upstream: str) -> JobResult:
    return JobResult(spec.stage, spec.item, spec.key, "skipped", error=f"upstream {failed_upstream} failed")


class _Graph:
    """Ready-queue bookkeeping shared by the local executors."""

    def __init__(self, jobs: dict[str, JobSpec], deps: dict[str, set[str]]):
        self.jobs = jobs
        self.waiting = {j: set(deps.get(j, ())) & set(jobs) for j in jobs}
        self.dependents: dict[str, list[str]] = {j: [] for j in jobs}
        for j, ups in self.waiting.items():
            for u in ups:
                self.dependents[u].append(j)
        self.ready = [j for j, ups in self.waiting.items() if not ups]
        self.done: set[str] = set()

    def finish(self, job_id: str, ok: bool, on_result) -> None:
        self.done.add(job_id)
        if not ok:
            self._skip_dependents(job_id, on_result)
            return
        for d in self.dependents[job_id]:
            if d not in self.done:
                self.waiting[d].discard(job_id)
                if not self.waiting[d]:
                    self.ready.append(d)

    def _skip_dependents(self, job_id: str, on_result) -> None:
        for d in self.dependents[job_id]:
            if d not in self.done:
                self.done.add(d)
                self.waiting.pop(d, None)
                on_result(skipped(self.jobs[d], self.jobs[job_id].label))
                self._skip_dependents(d, on_result)


class LocalExecutor:
    """`jobs == 1`: run in this process, in order. `jobs > 1`: a pool of worker
    processes (forkserver: workers start clean, without the parent's threads)."""

    def __init__(self, jobs: int = 1):
        self.jobs = max(1, int(jobs))

    def execute(self, jobs, deps, on_start, on_result) -> None:
        graph = _Graph(jobs, deps)
        if self.jobs == 1:
            while graph.ready:
                job_id = graph.ready.pop(0)
                on_start(jobs[job_id])
                result = run_job(jobs[job_id])
                on_result(result)
                graph.finish(job_id, result.status == "done", on_result)
            return
        self._execute_pool(graph, on_start, on_result)

    def _execute_pool(self, graph: _Graph, on_start, on_result) -> None:
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        ctx = multiprocessing.get_context("forkserver")
        pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx)
        running = {}
        try:
            while graph.ready or running:
                while graph.ready and len(running) < self.jobs:
                    job_id = graph.ready.pop(0)
                    on_start(graph.jobs[job_id])
                    running[pool.submit(run_job, graph.jobs[job_id])] = job_id
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                broken = False
                for fut in finished:
                    job_id = running.pop(fut)
                    spec = graph.jobs[job_id]
                    try:
                        result = fut.result()
                    except BrokenProcessPool as exc:
                        broken = True
                        result = JobResult(spec.stage, spec.item, spec.key, "failed",
                                           error=f"worker process died while running it ({exc})")
                    on_result(result)
                    graph.finish(job_id, result.status == "done", on_result)
                if broken:  # every other in-flight job died with the pool: report and start a new pool
                    for fut, job_id in list(running.items()):
                        spec = graph.jobs[job_id]
                        result = JobResult(spec.stage, spec.item, spec.key, "failed",
                                           error="worker pool broke (another worker died) while it ran")
                        on_result(result)
                        graph.finish(job_id, False, on_result)
                    running.clear()
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def make_executor(name: str, jobs: int, **options) -> Executor:
    if name == "local":
        return LocalExecutor(jobs)
    raise ValueError(f"unknown executor {name!r}; available: local")
