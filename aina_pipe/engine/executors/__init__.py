"""Executors: where the runner's jobs run. `base` is the interface, `local` runs them in this
process or a process pool, `dask` on a Dask cluster (importing it is cheap: distributed is
imported when it runs). The runner knows only `base.Executor`."""
from __future__ import annotations

from aina_pipe.engine.executors.base import Executor, failed, skipped
from aina_pipe.engine.executors.dask import DaskExecutor
from aina_pipe.engine.executors.local import LocalExecutor, exit_with_parent

__all__ = ["DaskExecutor", "Executor", "LocalExecutor", "exit_with_parent", "failed", "make_executor", "skipped"]


def make_executor(name: str, jobs: int, **options) -> Executor:
    """The executor `executor.name` names, with its `executor.*` options (the local one ignores the dask ones)."""
    from aina_pipe.engine.config import ConfigError

    if name == "local":
        return LocalExecutor(jobs)
    if name == "dask":
        return DaskExecutor(jobs, **options)
    raise ConfigError(f"unknown executor.name {name!r}; available: local, dask")
