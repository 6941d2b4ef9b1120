"""Run the job graph on a Dask cluster: `executor.name=dask` (optionally `executor.address=tcp://…`).

Each job is one Dask task whose arguments include the futures of its upstream jobs, so Dask
itself orders the graph and moves only the small `JobResult`s between workers; the arrays
never leave the cache (a worker's `run_job` reads its inputs from the cache and publishes
its entry there itself). The executor therefore needs a file system that the workers and
this process see under the same paths (a local cluster, or a shared mount).

Behaviour, in the same terms as `LocalExecutor`:

- **Skips.** A task whose upstream result is not "done" does not run its stage; it returns a
  "skipped" result naming that upstream (as `base.skipped`), and so on down the chain.
- **Stage errors** are caught by `run_job` and come back as a "failed" result; they are not
  retried (re-running a deterministic error is wasted time).
- **Retries** (`executor.retries`, default 2) cover what escapes `run_job`: an exception in
  the task wrapper and — for the cluster this executor starts — a worker process that dies
  while running the task (killed, out of memory, segfault in a native library): the scheduler's
  `allowed-failures` is set to the same number, so a job is attempted at most `retries + 1`
  times on (re)started workers. After that the job is "failed" with "worker died …" and its
  dependents are skipped; the rest of the run goes on. Dask counts a death against every task
  it had assigned to that worker, including one waiting behind the running task (a task goes
  to the worker that holds its inputs as soon as they are ready), so with `retries=0` such a
  bystander fails too; with retries it just runs again elsewhere. On an existing scheduler
  (`executor.address`) worker deaths follow that scheduler's own `allowed-failures` setting.
  A re-run of a killed job is safe: staging directories are private, publishing is
  first-wins, and the dead attempt leaves only staging garbage (`aina gc`).
- **on_start** is called when the task actually starts on a worker (the task logs an event on
  a per-run topic; the executor subscribes to it), not when it is submitted, so the progress
  display and the ledger's "running" set are right while jobs wait for a free worker. If that
  event were lost, `on_start` is called just before the job's `on_result`. `on_start` and
  `on_result` are always called from the thread that called `execute`.
- **Workers run one job per process at a time.** `run_job` redirects the process's file
  descriptors 1/2 into the job's log and resets the process's peak-RSS counter, so two jobs
  in one process would mix their logs and memory figures; the wrapper holds a per-process
  lock. The local cluster has `threads_per_worker=1`; start external workers with
  `--nthreads 1` (more threads per worker just wait for the lock).
- Workers must be able to import `aina_pipe`: the local cluster's workers are spawned by
  multiprocessing, which hands them this process's `sys.path` (checked: an entry inserted here
  shows up in the workers, restarted ones included), so no PYTHONPATH is needed; on a remote
  cluster install the project in the workers' environment. Stage modules are found through
  `JobSpec.project_root`, which `run_job` puts on `sys.path`. As with any spawned worker, a
  script that uses this executor needs the `if __name__ == "__main__":` guard (`aina` has it).

Options (the `executor:` config section besides `name`/`jobs`): `address`, `retries`,
`dashboard_address` (default ":0": a free port — the scheduler's HTTP server starts even with
None, on 8787, warning when that is taken; the dashboard pages need bokeh), `memory_limit` (per local
worker; default 0 = none, like the local executor), `silence_logs` (a logging level, default
ERROR), `connect_timeout` (for `address`, default "10s"), `no_workers_timeout` (local cluster:
tasks fail when no worker has been there for this long, default "60s").

dask/distributed are imported only inside `execute`, so importing this module is cheap and a
fully cached run never starts a cluster.
"""
from __future__ import annotations

import os
import threading
import uuid
from typing import Callable

from aina_pipe.engine.executors.base import failed, skipped
from aina_pipe.engine.job import JobResult, JobSpec, run_job

_PROCESS_LOCK = threading.Lock()  # one run_job per worker process at a time (see module docstring)


def _run_task(spec: JobSpec, topic: str | None, upstream_labels: list[str], *upstream_results) -> JobResult:
    """The Dask task of one job (a top-level function, so workers import it by reference)."""
    for label, result in zip(upstream_labels, upstream_results):
        if getattr(result, "status", None) != "done":
            return skipped(spec, label)
    with _PROCESS_LOCK:
        if topic is not None:
            try:
                from distributed import get_worker

                worker = get_worker()
                worker.log_event(topic, {"label": spec.label, "worker": worker.address, "pid": os.getpid()})
            except Exception:  # not on a Dask worker (called directly) or the event failed: start is inferred
                pass
        return run_job(spec)


def _topological(jobs: dict[str, JobSpec], ups: dict[str, list[str]]) -> list[str]:
    order, seen = [], set()

    def visit(j: str) -> None:
        stack = [(j, iter(ups[j]))]
        seen.add(j)
        while stack:
            node, it = stack[-1]
            for u in it:
                if u not in seen:
                    seen.add(u)
                    stack.append((u, iter(ups[u])))
                    break
            else:
                stack.pop()
                order.append(node)

    for j in jobs:
        if j not in seen:
            visit(j)
    return order


class DaskExecutor:
    """Executor on a Dask cluster: a `LocalCluster` of `jobs` worker processes started for each
    `execute` (and closed after it), or the existing scheduler at `address`."""

    def __init__(self, jobs: int = 2, address: str | None = None, **options):
        self.jobs = max(1, int(jobs))
        self.address = address or None
        retries = options.pop("retries", None)
        self.retries = 2 if retries is None else max(0, int(retries))
        self.options = {k: v for k, v in options.items() if v is not None}  # `key: null` in YAML = default
        self.where: dict[str, dict] = {}  # label -> {"worker", "pid"} of the job's latest start
        self.client = None               # the distributed.Client while `execute` runs

    # -- cluster -------------------------------------------------------------------------
    def _connect(self):
        import logging

        import dask
        from distributed import Client, LocalCluster

        if self.address:
            try:
                client = Client(self.address, timeout=self.options.get("connect_timeout", "10s"),
                                set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise ConnectionError(f"executor.address={self.address}: cannot reach the Dask scheduler "
                                      f"({type(exc).__name__}: {exc})") from exc
            return client, None
        level = self.options.get("silence_logs", logging.ERROR)
        if isinstance(level, str):
            level = getattr(logging, level.upper())
        # The scheduler of a LocalCluster runs in this process and reads its config when created.
        # worker-saturation 1.0: a worker is sent no more source tasks than it has threads (the
        # default 1.1 rounds up to two per one-thread worker), so its death is not also counted
        # against a source task merely queued behind the one it runs. (Tasks with inputs go to the
        # worker holding those as soon as they are ready, so such bystanders remain possible.)
        # no-workers-timeout: if every worker is gone (and the nannies cannot restart them), the
        # waiting tasks fail after this long instead of waiting for ever.
        with dask.config.set({"distributed.scheduler.allowed-failures": self.retries,
                              "distributed.scheduler.worker-saturation": 1.0,
                              "distributed.scheduler.no-workers-timeout": self.options.get("no_workers_timeout", "60s")}):
            cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=self.options.get("dashboard_address", ":0"),
                                   memory_limit=self.options.get("memory_limit", 0), silence_logs=level)
        try:
            client = Client(cluster, set_as_default=False)
        except BaseException:
            cluster.close()
            raise
        return client, cluster

    # -- the graph -----------------------------------------------------------------------
    def execute(self, jobs: dict[str, JobSpec], deps: dict[str, set[str]],
                on_start: Callable[[JobSpec], None], on_result: Callable[[JobResult], None]) -> None:
        if not jobs:
            return
        import queue

        ups = {j: sorted(set(deps.get(j, ())) & set(jobs)) for j in jobs}
        client, cluster = self._connect()
        self.client = client
        events: queue.Queue = queue.Queue()
        run = uuid.uuid4().hex[:8]
        topic = f"aina-start-{run}"
        try:
            client.subscribe_topic(topic, lambda event: events.put(("start", event[1])))
            futures, job_of_key = self._submit(client, jobs, ups, topic, run)
            threading.Thread(target=self._feed, args=(client, list(futures.values()), events),
                             name="aina-dask-results", daemon=True).start()
            reports = _Reports(jobs, ups, futures, on_start, on_result)
            while not reports.complete():
                kind, *payload = events.get()
                if kind == "start":
                    reports.started_on_worker(payload[0], self.where)
                elif kind == "done":
                    reports.finished(job_of_key.get(payload[0].key), *payload)
                else:  # the feeder ended: whatever is not reported cannot be waited for any more
                    reports.lost(payload[0] or "no result came back from the Dask scheduler")
        finally:
            self.client = None
            for closing in (lambda: client.unsubscribe_topic(topic), client.close,
                            (cluster.close if cluster is not None else (lambda: None))):
                try:
                    closing()
                except Exception:
                    pass

    def _submit(self, client, jobs: dict[str, JobSpec], ups: dict[str, list[str]], topic: str,
                run: str) -> tuple[dict, dict[str, str]]:
        """One Dask task per job, upstream first, each taking its upstream tasks' futures:
        ({job id: future}, {Dask key: job id})."""
        futures, job_of_key = {}, {}
        for j in _topological(jobs, ups):
            spec = jobs[j]
            key = f"{spec.stage}-{spec.item}-{spec.key[:8]}-{run}"
            futures[j] = client.submit(_run_task, spec, topic, [jobs[u].label for u in ups[j]],
                                       *(futures[u] for u in ups[j]), key=key, pure=False,
                                       retries=self.retries)
            job_of_key[key] = j
        return futures, job_of_key

    @staticmethod
    def _feed(client, futures: list, events) -> None:
        from distributed import as_completed

        why = None
        try:
            finished = as_completed(futures, loop=client.loop, with_results=True, raise_errors=False)
            del futures[:]  # as_completed holds each future until it yields it
            for fut, res in finished:
                events.put(("done", fut, res))
        except BaseException as exc:  # e.g. the connection to the scheduler broke
            why = f"{type(exc).__name__}: {exc}"
        finally:
            events.put(("end", why))

    @staticmethod
    def _result(jobs, ups, j, fut, res, status, key) -> JobResult | None:
        """The JobResult of a finished future, or None when it must wait for an upstream's report."""
        from distributed import KilledWorker

        spec = jobs[j]
        if fut.status == "finished" and isinstance(res, JobResult):
            return res
        if fut.status != "error":
            return failed(spec, f"the Dask task was {fut.status} (scheduler connection lost or cluster shut down)")
        exc = res[1] if isinstance(res, tuple) and len(res) == 3 else res
        own_death = isinstance(exc, KilledWorker) and exc.task == key
        if not own_death:
            # Dask errs the dependents of an erred task without running them: those are skipped,
            # named after the upstream as the local executor does, once that upstream is reported
            for u in ups[j]:
                if status.get(u, "done") != "done":
                    return skipped(spec, jobs[u].label)
            if any(u not in status for u in ups[j]):
                return None
        if isinstance(exc, KilledWorker):
            last = getattr(exc.last_worker, "address", exc.last_worker)
            return failed(spec, f"worker died while running it ({exc.allowed_failures + 1} attempt(s): killed, "
                                 f"out of memory or crashed; last worker {last}); gave up")
        return failed(spec, f"the Dask task raised {type(exc).__name__}: {exc}")


class _Reports:
    """What one `execute` has reported: each job's start (once) and result (once, after its
    upstream's), and the futures it still holds."""

    def __init__(self, jobs: dict[str, JobSpec], ups: dict[str, list[str]], futures: dict,
                 on_start: Callable[[JobSpec], None], on_result: Callable[[JobResult], None]):
        self.jobs, self.ups, self.futures = jobs, ups, futures
        self.on_start, self.on_result = on_start, on_result
        self.label_job = {jobs[j].label: j for j in jobs}
        self.started: set[str] = set()
        self.status: dict[str, str] = {}
        self.deferred: list[tuple] = []  # (job id, future, result) erred, waiting for an upstream's report
        self.waiting_dependents = {j: 0 for j in jobs}
        for us in ups.values():
            for u in us:
                self.waiting_dependents[u] += 1

    def complete(self) -> bool:
        return len(self.status) == len(self.jobs)

    def started_on_worker(self, msg, where: dict[str, dict]) -> None:
        """A task's start event: {"label", "worker", "pid"}."""
        j = self.label_job.get(msg.get("label")) if isinstance(msg, dict) else None
        if j is None:
            return
        where[msg["label"]] = {"worker": msg.get("worker"), "pid": msg.get("pid")}
        if j not in self.started and j not in self.status:
            self.started.add(j)
            self.on_start(self.jobs[j])

    def finished(self, j: str | None, fut, res) -> None:
        """A finished future of job `j`: report it, or defer it until the upstream that erred it is."""
        if j is None or j in self.status:
            return
        result = DaskExecutor._result(self.jobs, self.ups, j, fut, res, self.status, fut.key)
        if result is None:
            self.deferred.append((j, fut, res))
            return
        self.report(j, result)
        progress = True
        while progress and self.deferred:  # re-examine what waited for an upstream's report
            progress = False
            for item in list(self.deferred):
                dj, dfut, dres = item
                r = None if dj in self.status else DaskExecutor._result(self.jobs, self.ups, dj, dfut, dres,
                                                                        self.status, dfut.key)
                if dj in self.status or r is not None:
                    self.deferred.remove(item)
                    if r is not None:
                        self.report(dj, r)
                        progress = True

    def lost(self, why: str) -> None:
        for j in self.jobs:
            if j not in self.status:
                self.report(j, failed(self.jobs[j], f"lost: {why}"))

    def report(self, j: str, result: JobResult) -> None:
        if result.status != "skipped" and j not in self.started:
            self.started.add(j)
            self.on_start(self.jobs[j])
        self.status[j] = result.status
        self.on_result(result)
        # drop the future once nothing else needs its result, so a later worker death
        # does not make Dask recompute a finished job
        for u in self.ups[j]:
            self.waiting_dependents[u] -= 1
            if not self.waiting_dependents[u] and u in self.status:
                self.futures.pop(u, None)
        if not self.waiting_dependents[j]:
            self.futures.pop(j, None)
