"""Stage parameters and task configs as `aina run` composes them, for the benchmarks that call
stage functions directly (the engine's stage_params: pipeline.yaml, the params class, overrides)."""
from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # the benchmarks import aina_pipe from this checkout
    sys.path.insert(0, str(REPO))


def stage_params(stage: str, overrides: tuple[str, ...] = ()) -> dict:
    """The resolved params of ``stage`` under these Hydra overrides (e.g. ``("task=drawer",)``)."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from aina_pipe.engine.config import stage_params as composed

    return dict(composed(REPO, stage, list(overrides)))


def task_config(task: str) -> dict:
    """The task's registry entry (data_registry/<task>.yaml) as `aina run task=<task>` composes it."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from aina_pipe.engine.config import compose_config

    return dict(compose_config(REPO, [f"task={task}"])["task"])
