"""Success rate of a policy over seeded episodes, with a Wilson 95 % interval.

:func:`evaluate_policy` runs :func:`~aina_pipe.evaluation.rollout.run_episode` once per seed
(the same seeds give the same placements and observation noise, so variants compare on the
same episodes) and summarises: successes k of n, the rate, its Wilson interval
(:func:`aina_pipe.metrics.wilson_interval`), every episode's summary and a count of the reasons
episodes ended.  An episode that raises anyway (a bug outside the policy and the IK) is counted
as a failure with reason ``evaluation_error`` and its traceback, and the evaluation goes on.
"""

from __future__ import annotations

import time
import traceback
from collections import Counter
from typing import Callable, Iterable

from aina_pipe.evaluation.rollout import RolloutConfig, config_dict, run_episode

EVALUATION_ERROR = "evaluation_error"


def evaluate_policy(task: str, policy_fn: Callable, seeds: Iterable[int], *, placement: dict | None = None,
                    return_results: bool = False, on_episode: Callable[[int, int, dict], None] | None = None,
                    **cfg) -> dict:
    """Evaluate ``policy_fn`` (a predictor ``(obs_objects, obs_mask, obs_fingertips) -> (Tp, 5, 3)``,
    optionally with ``reset(EpisodeStart)``) on ``task`` over ``seeds``; ``cfg`` are
    :class:`~aina_pipe.evaluation.rollout.RolloutConfig` fields; ``placement`` fixes the object's
    task-frame ``xy``/``yaw`` in every episode.  Returns ``task``, ``n``, ``successes``,
    ``success_rate``, ``wilson_95`` (lo, hi), ``reasons`` {reason: count}, ``episodes`` (each
    episode's summary), ``wall_s``, ``config`` and, with ``return_results``, ``results`` (the
    :class:`~aina_pipe.evaluation.rollout.RolloutResult` objects; None for crashed episodes).
    ``on_episode(done, total, summary)`` is called after each episode (progress)."""
    from aina_pipe.metrics import wilson_interval

    config = RolloutConfig(**cfg)
    episodes, results = [], []
    t0 = time.perf_counter()
    seeds = list(seeds)
    for seed in seeds:
        try:
            r = run_episode(task, policy_fn, int(seed), config, placement=placement)
            episodes.append(r.summary())
            results.append(r)
        except Exception as e:  # noqa: BLE001 - one broken episode must not end the evaluation
            episodes.append({"task": task, "seed": int(seed), "success": False, "reason": EVALUATION_ERROR,
                             "detail": f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=5)}"})
            results.append(None)
        if on_episode is not None:
            on_episode(len(episodes), len(seeds), episodes[-1])
    n = len(episodes)
    k = sum(bool(e["success"]) for e in episodes)
    out = {"task": task, "n": n, "successes": k, "success_rate": k / n if n else float("nan"),
           "wilson_95": list(wilson_interval(k, n)), "reasons": dict(Counter(e["reason"] for e in episodes)),
           "episodes": episodes, "wall_s": time.perf_counter() - t0, "config": config_dict(config)}
    if return_results:
        out["results"] = results
    return out
