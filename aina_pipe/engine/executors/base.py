"""What every executor implements, and the results it makes without running a stage.

An executor runs a graph of jobs: {job id: JobSpec} with {job id: upstream job ids}. It calls
`on_start(spec)` when a job starts and `on_result(result)` for every job (dependents of a failed
job get a "skipped" result without running), both from the thread that called `execute`.
"""
from __future__ import annotations

from typing import Callable, Protocol

from aina_pipe.engine.job import JobResult, JobSpec


class Executor(Protocol):
    def execute(self, jobs: dict[str, JobSpec], deps: dict[str, set[str]],
                on_start: Callable[[JobSpec], None], on_result: Callable[[JobResult], None]) -> None: ...


def skipped(spec: JobSpec, failed_upstream: str) -> JobResult:
    """The result of a job whose upstream `failed_upstream` (a label) did not finish."""
    return JobResult(spec.stage, spec.item, spec.key, "skipped", error=f"upstream {failed_upstream} failed")


def failed(spec: JobSpec, error: str) -> JobResult:
    """The result of a job that failed outside its stage (a dead worker, a lost scheduler)."""
    return JobResult(spec.stage, spec.item, spec.key, "failed", error=error)
