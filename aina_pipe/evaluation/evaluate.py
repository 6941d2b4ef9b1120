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
                    jobs: int = 1, **cfg) -> dict:
    """Evaluate ``policy_fn`` (a predictor ``(obs_objects, obs_mask, obs_fingertips) -> (Tp, 5, 3)``,
    optionally with ``reset(EpisodeStart)``) on ``task`` over ``seeds``; ``cfg`` are
    :class:`~aina_pipe.evaluation.rollout.RolloutConfig` fields; ``placement`` fixes the object's
    task-frame ``xy``/``yaw`` in every episode.  Returns ``task``, ``n``, ``successes``,
    ``success_rate``, ``wilson_95`` (lo, hi), ``reasons`` {reason: count}, ``episodes`` (each
    episode's summary), ``wall_s``, ``config`` and, with ``return_results``, ``results`` (the
    :class:`~aina_pipe.evaluation.rollout.RolloutResult` objects; None for crashed episodes).
    ``on_episode(done, total, summary)`` is called after each episode (progress). ``jobs`` > 1
    runs episodes in that many processes (the policy must pickle; one torch thread each): every
    episode is a function of (task, seed, config), so the result does not depend on ``jobs``."""
    return evaluate_policies(task, [policy_fn], seeds, placement=placement, return_results=return_results,
                             on_episode=on_episode, jobs=jobs, **cfg)[0]


def evaluate_policies(task: str, policies: list[Callable], seeds: Iterable[int], *, placement: dict | None = None,
                      return_results: bool = False, on_episode: Callable[[int, int, dict], None] | None = None,
                      jobs: int = 1, **cfg) -> list[dict]:
    """:func:`evaluate_policy` of each of ``policies`` on the same ``seeds`` (one summary each, in
    order), every episode in one process pool: many short evaluations (the replay stage's one per
    training episode) pay for starting the workers once.  ``on_episode`` counts over all of them."""
    from aina_pipe.metrics import wilson_interval

    config = RolloutConfig(**cfg)
    seeds = [int(s) for s in seeds]
    t0 = time.perf_counter()
    runs = [(p, i) for p in range(len(policies)) for i in range(len(seeds))]
    outcomes: dict[tuple[int, int], tuple[dict, object]] = {}

    def done(key: tuple[int, int], outcome) -> None:
        outcomes[key] = outcome
        if on_episode is not None:
            on_episode(len(outcomes), len(runs), outcome[0])

    if jobs > 1 and len(runs) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("forkserver")
        with ProcessPoolExecutor(max_workers=min(int(jobs), len(runs)), mp_context=ctx,
                                 initializer=_episode_worker) as pool:
            futures = {pool.submit(_episode, task, policies[p], seeds[i], config, placement): (p, i) for p, i in runs}
            for f in as_completed(futures):
                done(futures[f], f.result())
    else:
        for p, i in runs:
            done((p, i), _episode(task, policies[p], seeds[i], config, placement))
    wall = time.perf_counter() - t0
    out = []
    for p in range(len(policies)):
        episodes = [outcomes[p, i][0] for i in range(len(seeds))]
        n = len(episodes)
        k = sum(bool(e["success"]) for e in episodes)
        row = {"task": task, "n": n, "successes": k, "success_rate": k / n if n else float("nan"),
               "wilson_95": list(wilson_interval(k, n)), "reasons": dict(Counter(e["reason"] for e in episodes)),
               "episodes": episodes, "wall_s": wall, "config": config_dict(config)}
        if return_results:
            row["results"] = [outcomes[p, i][1] for i in range(len(seeds))]
        out.append(row)
    return out


def _episode(task: str, policy_fn: Callable, seed: int, config: RolloutConfig, placement: dict | None):
    """(summary, RolloutResult) of one episode; an episode that raises is a failure with its
    traceback (summary) and no result."""
    try:
        r = run_episode(task, policy_fn, seed, config, placement=placement)
        return r.summary(), r
    except Exception as e:  # noqa: BLE001 - one broken episode must not end the evaluation
        return ({"task": task, "seed": seed, "success": False, "reason": EVALUATION_ERROR,
                 "detail": f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=5)}"}, None)


def _episode_worker() -> None:
    """Pool initializer: one torch thread per episode worker, and the worker ends with the run."""
    from aina_pipe.engine.executors import exit_with_parent

    exit_with_parent()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
