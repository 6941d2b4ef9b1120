"""The local executor: jobs in this process, in order, or in a pool of worker processes."""
from __future__ import annotations

import os

from aina_pipe.engine.executors.base import failed, skipped
from aina_pipe.engine.job import run_job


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
        """When a worker dies (SIGKILL, OOM, segfault) the whole pool breaks and every job in
        flight fails with it. The suspects are then rerun one at a time in a fresh pool: the
        one that breaks it alone is reported failed; the others complete."""
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        ctx = multiprocessing.get_context("forkserver")
        # workers fork from a server that has already imported the engine and zarr (~0.4 s each)
        ctx.set_forkserver_preload(["aina_pipe.engine.executors.local", "aina_pipe.engine.job", "zarr", "numpy"])
        pool = self._fresh_pool(None, ctx)
        running: dict = {}
        suspects: list[str] = []
        started: set[str] = set()
        try:
            while graph.ready or running or suspects:
                limit = 1 if suspects else self.jobs
                queue = suspects if suspects else graph.ready
                while queue and len(running) < limit:
                    job_id = queue.pop(0)
                    try:
                        fut = pool.submit(run_job, graph.jobs[job_id])
                    except BrokenProcessPool:  # a worker died since the last wait: its job's future will say so
                        queue.insert(0, job_id)
                        if not running:
                            pool = self._fresh_pool(pool, ctx)
                        break
                    if job_id not in started:
                        started.add(job_id)
                        on_start(graph.jobs[job_id])
                    running[fut] = (job_id, bool(limit == 1 and suspects is queue))
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                broken = []
                for fut in finished:
                    job_id, isolated = running.pop(fut)
                    spec = graph.jobs[job_id]
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        if not isolated:
                            broken.append(job_id)
                            continue
                        result = failed(spec, "its worker process died while running it (killed by a signal, "
                                              "out of memory, or a crash in native code)")
                        pool = self._fresh_pool(pool, ctx)
                    on_result(result)
                    graph.finish(job_id, result.status == "done", on_result)
                if broken:  # the rest of the pool's jobs died with it: all become suspects
                    broken += [job_id for job_id, _ in running.values()]
                    running.clear()
                    suspects.extend(j for j in broken if j not in suspects)
                    pool = self._fresh_pool(pool, ctx)
        except BaseException:  # interrupted (Ctrl-C, or SIGTERM from a job scheduler): stop the workers now
            _terminate_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _fresh_pool(self, pool, ctx):
        from concurrent.futures import ProcessPoolExecutor

        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        return ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx, initializer=exit_with_parent)


def exit_with_parent() -> None:
    """Pool initializer: a daemon thread ends this worker once the run's process is gone
    (SIGKILL and OOM included), so no worker outlives it holding the caller's stdout and stderr.
    The forkserver and the resource tracker then exit by themselves: their pipes close with the workers."""
    import multiprocessing
    import threading

    parent = multiprocessing.parent_process()  # the run's process (a forkserver worker's own parent is the server)
    if parent is not None:
        threading.Thread(target=_exit_when_ready, args=(parent.sentinel,), name="exit-with-parent", daemon=True).start()


def _exit_when_ready(sentinel: int) -> None:
    """Block until ``sentinel`` (a pipe the parent holds open) reaches EOF, then exit at once."""
    from multiprocessing.connection import wait

    wait([sentinel])
    os._exit(1)


def _terminate_workers(pool, grace_s: float = 5.0) -> None:
    """SIGTERM, then SIGKILL after ``grace_s``, to every worker process of a ProcessPoolExecutor:
    their half-written entries stay in staging (``aina gc``), nothing is published half-done."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=grace_s)
        if p.is_alive():
            p.kill()
            p.join(timeout=grace_s)
