"""One project's context: its root (the folder with pipeline.yaml), the composed config, the
pipeline of the chosen task and the cache store — shared by the CLI and the Python API."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def cache_dir(cfg: dict, root: Path) -> Path:
    """cache.dir, relative to the project root unless absolute; an empty one is an error, never the root."""
    from aina_pipe.engine.config import ConfigError

    raw = (cfg.get("cache") or {}).get("dir", ".aina-cache")
    if raw is None or not str(raw).strip():
        raise ConfigError(f"cache.dir is empty ({raw!r}): give the cache directory, e.g. cache.dir=.aina-cache")
    path = Path(os.path.expanduser(str(raw)))
    return path if path.is_absolute() else root / path


class Context:
    """Project root, composed config, pipeline and store for one invocation."""

    def __init__(self, overrides: list[str]):
        from aina_pipe.engine.config import compose_config, find_project_root
        from aina_pipe.engine.dag import Pipeline
        from aina_pipe.engine.store import Store

        self.root = find_project_root()
        if str(self.root) not in sys.path:
            sys.path.insert(0, str(self.root))
        self.cfg = compose_config(self.root, overrides)
        self.pipeline = Pipeline.from_config(self.cfg)
        self.store = Store(cache_dir(self.cfg, self.root))

    @property
    def task(self) -> str:
        return self.pipeline.task_name

    def remote(self):
        """The remote tier named by cache.remote, or None."""
        from aina_pipe.engine.remote import remote_from_config

        return remote_from_config(self.cfg.get("cache") or {})

    def build(self, stage: str, *, jobs: int = 1, quiet: bool = True):
        """Run ``stage`` and whatever it needs for this task (cached parts are not recomputed);
        returns the run summary."""
        from aina_pipe.engine.executors import make_executor
        from aina_pipe.engine.runner import run_pipeline

        return run_pipeline(self.pipeline, self.store, self.root, make_executor("local", jobs), targets=[stage],
                            quiet=quiet)

    def entry(self, stage: str, item: str | None = None):
        """The cached entry of ``stage`` for ``item`` (default: the task, for per-task stages) under
        the current code, params and inputs, or None when it is not computed."""
        from aina_pipe.engine.dag import Node
        from aina_pipe.engine.status import plan_task

        key = plan_task(self.pipeline, self.store, self.root)[Node(stage, item or self.task)].key
        return self.store.open_entry(stage, key) if key and self.store.has_entry(stage, key) else None
