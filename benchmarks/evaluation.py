"""Closed-loop evaluation figures: scripted baselines on the robot in MuJoCo, and step timing.

For each task (the registry's in-scene demo, retargeted to the robot hand; see
aina_pipe/evaluation/replay.py):

- ``demo_success``: the human in-scene demo itself (hand-proxy physics);
- ``replay_own_placement``: the retargeted replay on the demo's own placement;
- ``replay_relative``: the retargeted replay over evaluation seeds (placements drawn from the
  task's ranges, not the demo's), shifted by the object's centroid offset — the "replay
  relative to the object centroid" baseline (no rotation: the yaw jitter of ±15° and, for the
  toy, the fixed bowl are what it cannot follow); success k/n with a Wilson 95 % interval;
- ``replay_pose``: the same replay turned and shifted by the object's pose as registered from
  the observed points (yaw about gravity + offset, ``ScriptedReplay(relative="pose")``) — what
  the robot does when it knows where the object is and how it is turned: the ceiling a learned
  policy on these scenes can reach (for the toy the toy's yaw is meaningless and the bowl stays
  put, so it does not apply);
- ``replay_pose_perception`` (toaster, drawer): the pose replay observing through
  ``obs=perception`` (the in-scene cameras rendered every step, segmented, tracked, lifted), 2
  episodes in parallel, with its ``timing_perception`` per step (compare with ``timing``: oracle);
- ``human_relative``: the same with the human fingertips as they are (no retargeting), which
  is what the IK gets from a policy trained on human fingertips;
- ``human_relative_contact`` / ``replay_relative_contact``: the same two with the contact
  weighted IK (``ik_weighting="contact"``: fingers within 4 cm of the object weigh 1 in the fit,
  the thumb and the rest 0.05; see aina_pipe/evaluation/rollout.py ``contact_weights``);
- ``hold_still``: the "do nothing" baseline (last observed fingertips held), which must be 0;
- ``timing``: ms per control step without the policy call (observation + grasp heuristic +
  IK + 0.1 s of physics) and its IK and physics parts, median / p95 over the relative-replay
  episodes' steps.

``sweep_pitch_offset``: successes of the retargeted replay on each demo's own placement over
in-scene demo seeds, per robot-hand pitch offset — the measurement behind
``aina_pipe.robot.retarget.TASK_HAND`` (each demo replayed on its own placement without the object offset,
so the replay's anchor does not enter).

The machine is shared: the 1-minute load average is recorded; compare ratios, not absolutes.
Standalone: ``.venv/bin/python benchmarks/evaluation.py [--seeds 10] [--videos DIR]
[--sweep]`` prints JSON (~3 min on 2 cores; the sweep ~4 min more); ``--videos`` also writes an
mp4 of the first seeds' relative replays per task.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")

TASKS = ("toaster", "drawer", "toy")
PERCEPTION_TASKS = ("toaster", "drawer")  # the pose replay through obs=perception (the toy's yaw means nothing)


def _in_scene_seed(task: str) -> int:
    import yaml

    doc = yaml.safe_load((REPO / "data_registry" / f"{task}.yaml").read_text())
    return int(next(r["seed"] for r in doc["recordings"] if r["role"] == "in_scene"))


def _rollout(task: str) -> dict:
    """RolloutConfig fields of the evaluate stage's rollout of ``task`` (composed as `aina run` does)
    for the scripted baselines: the oracle observation, the start above the table and no
    hand-orientation prior (those need the dataset's demos)."""
    import dataclasses

    from stage_params import rollout_config

    return dataclasses.asdict(rollout_config(task, obs="oracle", start="above_table", hand_orientation_cost=0.0))


def _rate(out: dict) -> dict:
    return {"successes": out["successes"], "n": out["n"], "rate": out["success_rate"],
            "wilson_95": [round(x, 3) for x in out["wilson_95"]], "reasons": out["reasons"],
            "progress_max": [round(e.get("progress_max", float("nan")), 3) for e in out["episodes"]]}


def _timing(results) -> dict:
    steps = [r for r in results if r is not None and r.n_steps]

    def stats(name):
        x = np.concatenate([getattr(r, name) for r in steps])
        return {"median": round(float(np.median(x)), 2), "p95": round(float(np.percentile(x, 95)), 2)}

    return {"ms_step_without_policy": stats("ms_step"), "ms_ik": stats("ms_ik"), "ms_physics": stats("ms_physics"),
            "steps": int(sum(r.n_steps for r in steps))}


def bench_evaluation(seeds=range(10), videos: Path | None = None, n_videos: int = 2) -> dict:
    from aina_pipe.evaluation.evaluate import evaluate_policy
    from aina_pipe.evaluation.replay import ScriptedReplay, hold_still, retarget_to_robot, scene_demo, trim_approach
    from aina_pipe.evaluation.rollout import RolloutConfig, run_episode

    seeds = list(seeds)
    out = {"seeds": seeds, "load_average_1min": os.getloadavg()[0], "tasks": {}}
    t_all = time.perf_counter()
    for task in TASKS:
        t0 = time.perf_counter()
        cfg = _rollout(task)
        demo = scene_demo(task, _in_scene_seed(task), RolloutConfig(**cfg))
        robot = trim_approach(retarget_to_robot(demo))
        own = run_episode(task, ScriptedReplay(robot, relative="none"), 0, RolloutConfig(**cfg), placement=demo.placement)
        rel = evaluate_policy(task, ScriptedReplay(robot), seeds, return_results=True, **cfg)
        pose = evaluate_policy(task, ScriptedReplay(robot, relative="pose"), seeds, **cfg)
        pose_perc = evaluate_policy(task, ScriptedReplay(robot, relative="pose"), seeds, jobs=2, return_results=True,
                                    **{**cfg, "obs": "perception"}) if task in PERCEPTION_TASKS else None
        human = evaluate_policy(task, ScriptedReplay(trim_approach(demo)), seeds, **cfg)
        human_c = evaluate_policy(task, ScriptedReplay(trim_approach(demo)), seeds, **{**cfg, "ik_weighting": "contact"})
        rel_c = evaluate_policy(task, ScriptedReplay(robot), seeds, **{**cfg, "ik_weighting": "contact"})
        still = evaluate_policy(task, hold_still, seeds, **cfg)
        row = {"demo_seed": demo.seed, "grip_style": demo.info.get("grip_style"), "demo_success": demo.success,
               "replay_own_placement": {"success": own.success, "reason": own.reason,
                                        "progress_max": round(own.progress_max, 3)},
               "replay_relative": _rate(rel), "replay_pose": _rate(pose), "human_relative": _rate(human),
               "human_relative_contact": _rate(human_c), "replay_relative_contact": _rate(rel_c),
               "hold_still": _rate(still),
               "timing": _timing(rel["results"]), "wall_s": round(time.perf_counter() - t0, 1)}
        if pose_perc is not None:
            row["replay_pose_perception"] = _rate(pose_perc)
            row["timing_perception"] = _timing(pose_perc["results"])
        if videos is not None:
            from aina_pipe.evaluation.video import write_videos

            row["videos"] = [e["video"] for e in write_videos(task, lambda s: ScriptedReplay(robot), seeds[:n_videos],
                                                                Path(videos))]
        out["tasks"][task] = row
    out["wall_s"] = round(time.perf_counter() - t_all, 1)
    return out


def bench_replay_ceiling(preset: str | None = "quick", tasks=TASKS) -> dict:
    """{task: the replay stage's summary}: every training episode of the cached dataset replayed on
    the evaluation's first seeds (the data's ceiling; stages/replay.py), built if missing."""
    from aina_pipe.engine.project import Context
    from training import built_entry

    out = {}
    for task in tasks:
        entry, error = built_entry(Context([f"task={task}", *([f"preset={preset}"] if preset else [])]), "replay")
        if error is not None:
            out[task] = {"error": error}
            continue
        a = entry.attrs
        out[task] = {k: a.get(k) for k in ("successes", "n", "success_rate", "wilson_95", "progress_mean",
                                           "by_source", "seeds", "obs")}
    return out


def sweep_contact_thresholds(seeds=range(10), scale=(0.7, 1.0, 1.3), tasks=("toaster", "drawer")) -> dict:
    """{task: {setting: k/n}}: the retargeted in-scene demo's pose replay with the contact
    parameters (grasp threshold, push radius and depth when the push is on) scaled by ``scale``:
    success must not hinge on them."""
    from aina_pipe.evaluation.evaluate import evaluate_policy
    from aina_pipe.evaluation.replay import ScriptedReplay, retarget_to_robot, scene_demo, trim_approach
    from aina_pipe.evaluation.rollout import RolloutConfig

    out = {}
    for task in tasks:
        base = _rollout(task)  # the evaluate stage's rollout settings
        robot = trim_approach(retarget_to_robot(scene_demo(task, _in_scene_seed(task), RolloutConfig(**base),
                                                           simulate=False)))
        row = {}
        for f in scale:
            res = evaluate_policy(task, ScriptedReplay(robot, relative="pose"), seeds,
                                  **{**base, "grasp_threshold_m": f * base["grasp_threshold_m"], "push_m": f * base["push_m"],
                                     "push_radius_m": f * base["push_radius_m"]})
            row[f"x{f:g}"] = _rate(res)
        out[task] = row
    return out


SWEEP_DEMO_SEEDS = {"toaster": range(1000, 1008), "drawer": range(2000, 2008), "toy": range(3100, 3108)}
SWEEP_PITCH_DEG = {"toaster": (0, 15, 30, 45), "drawer": (0, 25, 40, 50, 60), "toy": (0, 10, 20)}


def sweep_pitch_offset(demo_seeds=SWEEP_DEMO_SEEDS, pitch_deg=SWEEP_PITCH_DEG) -> dict:
    """{task: {pitch (deg): {"successes", "n", "failed_demo_seeds"}}} of the retargeted replay
    of each in-scene demo seed on its own placement (episode seed = demo seed)."""
    import math

    from aina_pipe.evaluation.replay import ScriptedReplay, retarget_to_robot, scene_demo, trim_approach
    from aina_pipe.evaluation.rollout import RolloutConfig, run_episode

    out = {}
    for task, seeds in demo_seeds.items():
        config = RolloutConfig(**_rollout(task))
        demos = [scene_demo(task, s, config, simulate=False) for s in seeds]
        out[task] = {}
        for deg in pitch_deg[task]:
            ok = [run_episode(task, ScriptedReplay(trim_approach(retarget_to_robot(d, pitch_offset=math.radians(deg))),
                                                   relative="none"), d.seed, config, placement=d.placement).success
                  for d in demos]
            out[task][deg] = {"successes": int(sum(ok)), "n": len(ok),
                              "failed_demo_seeds": [d.seed for d, o in zip(demos, ok) if not o]}
    return out


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--videos", type=Path, default=None, help="write mp4s of the first relative replays here")
    ap.add_argument("--sweep", action="store_true", help="also sweep the retargeting's pitch offset")
    args = ap.parse_args()
    result = bench_evaluation(range(args.seeds), args.videos)
    if args.sweep:
        result["pitch_offset_sweep"] = sweep_pitch_offset()
    print(json.dumps(result, indent=1))
