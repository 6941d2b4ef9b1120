"""Stage parameters as `aina run` composes them: pipeline.yaml, the task's registry and the
overrides through Hydra, interpolations (`${…}`) resolved."""
from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def stage_params(stage: str, overrides: tuple[str, ...] = ()) -> dict:
    """The resolved params of ``stage`` under these Hydra overrides (e.g. ``("task=drawer",)``)."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from aina_pipe.engine.config import compose_config

    return dict(compose_config(REPO, list(overrides))["stages"][stage].get("params") or {})


def task_config(task: str) -> dict:
    """The task's registry entry (data_registry/<task>.yaml) as `aina run task=<task>` composes it."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from aina_pipe.engine.config import compose_config

    return dict(compose_config(REPO, [f"task={task}"])["task"])
