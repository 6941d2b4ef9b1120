"""One project's context: its root (the folder with pipeline.yaml), the composed config, the
pipeline of the chosen task and the cache store — shared by the CLI and the Python API."""
from __future__ import annotations

import os
import sys
from pathlib import Path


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
        cache_dir = Path(os.path.expanduser(str(self.cfg.get("cache", {}).get("dir", ".aina-cache"))))
        self.store = Store(cache_dir if cache_dir.is_absolute() else self.root / cache_dir)

    @property
    def task(self) -> str:
        return self.pipeline.task_name

    def remote(self):
        """The remote tier named by cache.remote, or None."""
        from aina_pipe.engine.remote import remote_from_config

        return remote_from_config(self.cfg.get("cache") or {})
