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


def scene_layout(overrides: tuple[str, ...] = ()):
    """The in-scene layout (SceneLayout) the simulate stage puts the task in under these overrides,
    e.g. ``("layout.base_height=0.8",)``."""
    from aina_pipe.world.layout import SceneLayout

    return SceneLayout.of(stage_params("simulate", overrides)["layout"])


def rollout_config(task: str, overrides: tuple[str, ...] = (), **values):
    """The RolloutConfig the evaluate stage runs ``task`` with (stages.evaluate.rollout_config of its
    params, composed as `aina run task=<task>` does), ``values`` over those params. Without a
    training set: pass ``start="above_table"`` and ``hand_orientation_cost=0.0`` (they need the
    dataset's demos)."""
    import inspect

    from stages.evaluate import rollout_config as stage_rollout_config

    params = {**stage_params("evaluate", (f"task={task}", *overrides)), **values}
    accepted = inspect.signature(stage_rollout_config).parameters
    return stage_rollout_config(task_config(task), **{k: v for k, v in params.items() if k in accepted})
