"""evaluate: closed-loop rollouts of the trained policy with the robot in the task's scene (per task).

Each episode (seeds ``seed0 … seed0 + episodes − 1``: the same placements for every policy
compared) observes the object points, predicts Tp fingertip positions, executes them through the
grasp heuristic and the arm–hand IK at 10 Hz (``hand_orientation_cost`` > 0: the IK also pulls the
hand towards the in-scene demo's retargeted hand orientation at its press / hook / grasp, turned by
the object's observed yaw relative to the demo's with ``hand_orientation_follows_object``), and succeeds by the task's criterion
(aina_pipe.evaluation). Outputs: per-episode arrays (success, reason code, progress, IK residual,
step timing), the predicted / executed / achieved fingertips of every step (E, S, 5, 3, NaN after
an episode ends), ``report/results.json``, ``report/results.md`` (k/n with a Wilson 95 %
interval, end reasons), ``report/progress.png`` (each episode's progress over time and its best),
``videos/*.mp4`` of the first episodes and ``rerun/rollouts.rrd``.
"""
from __future__ import annotations

import dataclasses

def evaluate(task, train, out, replay=None, augment=None, scene_hand=None, scene_segment=None, scene=None, *,
             episodes: int, start: str, seed0: int, obs: str, obs_noise_m: float, execution: str, execute_steps: int,
             horizon_s: float, grasp_heuristic: bool, grasp_threshold_m: float, grasp_on_touch: bool, push_m: float,
             push_radius_m: float,
             hand_orientation_cost: float, hand_orientation_follows_object: bool, start_object: str,
             push_m_by_task: dict | None, grasp_threshold_m_by_task: dict | None, perception: dict,
             perception_stride_px: int, grasp_closure: str, closure_reach_m: float, closure_squeeze_m: float,
             closure_release_m: float, grip_centring_m: float, contact_radius_m: float, layout: dict, videos: int,
             rerun_episodes: int, jobs: int):
    import json
    import time

    import numpy as np

    from aina_pipe.evaluation.evaluate import evaluate_policy
    from aina_pipe.evaluation.video import log_rollout_rerun, record_rollout_video
    from aina_pipe.evaluation.rollout import OBSERVATIONS, RolloutConfig
    from aina_pipe.plots import episode_progress
    from aina_pipe.policy.baselines import held_out_contact_error
    from aina_pipe.policy.io import FingertipPolicy

    name = task["name"]
    if obs not in OBSERVATIONS:
        raise ValueError(f"task {name}: evaluate.obs={obs!r} is not available; observations: {OBSERVATIONS}")
    cfg = dataclasses.asdict(rollout_config(
        task, obs=obs, obs_noise_m=obs_noise_m, execution=execution, execute_steps=execute_steps,
        horizon_s=horizon_s, grasp_heuristic=grasp_heuristic, grasp_threshold_m=grasp_threshold_m,
        grasp_on_touch=grasp_on_touch,
        push_m=push_m, push_radius_m=push_radius_m, start=start, hand_orientation_cost=hand_orientation_cost,
        hand_orientation_follows_object=hand_orientation_follows_object, start_object=start_object,
        push_m_by_task=push_m_by_task, grasp_threshold_m_by_task=grasp_threshold_m_by_task, perception=perception,
        perception_stride_px=perception_stride_px,
        grasp_closure=grasp_closure, closure_reach_m=closure_reach_m, closure_squeeze_m=closure_squeeze_m,
        closure_release_m=closure_release_m, grip_centring_m=grip_centring_m, contact_radius_m=contact_radius_m,
        layout=layout, augment=augment, scene=scene, scene_hand=scene_hand))
    reference = _prompt_sizes(scene_segment, name) if obs == "perception" else None
    if reference:
        cfg["perception_reference"] = reference
    policy = FingertipPolicy.from_file(train.files("policy") / "policy.safetensors")
    cfg.update(n_points=policy.preset.n_points, obs_frames=policy.preset.obs_frames)
    seeds = list(range(seed0, seed0 + int(episodes)))
    t_start = time.perf_counter()

    def on_episode(done, total, summary):
        eta = (time.perf_counter() - t_start) / done * (total - done)
        out.progress(done / total, f"episode {done}/{total} ({summary['reason']}), ETA {eta / 60:.1f} min")

    res = evaluate_policy(name, policy, seeds, return_results=True, on_episode=on_episode, jobs=jobs, **cfg)
    results = res.pop("results")

    S = max((r.n_steps for r in results if r is not None), default=0)
    E = len(seeds)
    arrays = {k: np.full((E, S, 5, 3), np.nan, np.float32) for k in ("predicted", "targets", "achieved")}
    progress = np.full((E, S), np.nan, np.float32)
    for e, r in enumerate(results):
        if r is None or not r.n_steps:
            continue
        for k in arrays:
            arrays[k][e, :r.n_steps] = getattr(r, k)
        progress[e, :r.n_steps] = r.progress
    reasons = sorted({ep["reason"] for ep in res["episodes"]})
    # an episode that crashed before any progress was measured counts as none, as it counts as a failure
    best = np.nan_to_num(np.array([ep.get("progress_max", np.nan) for ep in res["episodes"]], float), nan=0.0)
    progress_mean = float(best.mean()) if len(best) else float("nan")
    for k, v in arrays.items():
        out.write(f"fingertips_{k}", v, frame="robot_base", units="m", missing="nan after the episode ended")
    out.write("progress", progress)
    success = np.array([bool(ep["success"]) for ep in res["episodes"]])
    out.write("success", success)
    out.write("reason", np.array([reasons.index(ep["reason"]) for ep in res["episodes"]], np.int16), codes=reasons)
    out.write("seed", np.array(seeds, np.int64))

    report = out.files("report")
    (report / "results.json").write_text(json.dumps(res, indent=1, default=str))
    lo, hi = res["wilson_95"]
    lines = [f"# {name}: closed-loop evaluation of the policy (variant {train.attrs.get('variant')})", "",
             f"| task | success | rate | Wilson 95% | episodes end (reason: count) |", "|---|---|---|---|---|",
             f"| {name} | {res['successes']}/{res['n']} | {100 * res['success_rate']:.0f}% | "
             f"[{100 * lo:.0f}%, {100 * hi:.0f}%] | "
             + ", ".join(f"{k}: {v}" for k, v in sorted(res["reasons"].items())) + " |", "",
             f"Task progress (the success criterion's measure, e.g. the lever's fraction of travel), best per "
             f"episode: mean {progress_mean:.2f}, episodes past half-way {int((best >= 0.5).sum())}/{len(best)}.", "",
             f"observations `{obs}` "
             + ("(the in-scene RGB-D pair through segment / track / lift)" if obs == "perception"
                else f"(noise {1000 * obs_noise_m:.0f} mm)") + f", execution `{execution}`, "
             f"horizon {horizon_s:.0f} s, seeds {seeds[0]}–{seeds[-1]}; success: {task['success']}."]
    executed_frames = execute_steps if execution == "receding" else None  # ensembling blends every frame
    executed_error = held_out_contact_error(train, executed_frames)
    if executed_error and executed_error["contacts"]:
        b = executed_error["bias_cm"]
        which = f"the first {executed_frames}" if executed_frames else "every frame"
        lines += ["", f"The policy at the held-out demos' contacts over the frames it executes ({which} of each "
                      f"plan): median error {executed_error['median_cm']:.1f} cm, bias ({b[0]:+.1f}, {b[1]:+.1f}, "
                      f"{b[2]:+.1f}) cm over {executed_error['contacts']} contacts."]
    ceiling = _replay_ceiling(replay)
    if ceiling:
        clo, chi = ceiling["wilson_95"]
        lines += ["", f"The training data replayed (the replay stage; its ceiling): {ceiling['successes']}/{ceiling['n']} "
                      f"({100 * ceiling['success_rate']:.0f}%, [{100 * clo:.0f}%, {100 * chi:.0f}%]) over seeds "
                      f"{ceiling['seeds'][0]}–{ceiling['seeds'][1]}; "
                  + ", ".join(f"{k} {v['successes']}/{v['n']}" for k, v in ceiling["by_source"].items()) + "."]
    episode_progress(progress, success, report / "progress.png", dt=1.0 / RolloutConfig(**cfg).control_hz,
                     title=f"{name}: closed-loop evaluation (variant {train.attrs.get('variant')}, obs {obs})")
    lines += ["", "![each episode's task progress](progress.png)"]
    (report / "results.md").write_text("\n".join(lines) + "\n")
    vids = out.files("videos")
    for seed in seeds[:videos]:
        record_rollout_video(name, policy, seed, vids / f"{name}_seed{seed}.mp4", RolloutConfig(**cfg))
    if rerun_episodes:
        import rerun as rr

        rec = rr.RecordingStream(f"aina/{name}/evaluate")
        rec.save(str(out.files("rerun") / "rollouts.rrd"))
        for r in results[:rerun_episodes]:
            if r is not None:
                log_rollout_rerun(rec, r, prefix=f"evaluate/seed{r.seed}")
        rec.flush()
        rec.disconnect()
    out.set_attrs(task=name, variant=train.attrs.get("variant"), successes=res["successes"], n=res["n"],
                  success_rate=res["success_rate"], wilson_95=res["wilson_95"], reasons=res["reasons"],
                  progress_max_mean=progress_mean, replay_ceiling=ceiling,
                  executed_contact_error=executed_error,
                  config=res["config"], seeds=[seeds[0], seeds[-1]])
    out.set_timings(wall_s=res["wall_s"])


def _replay_ceiling(replay) -> dict | None:
    """The replay stage's summary (successes, n, rate, Wilson interval, by source, seeds), if it ran."""
    if replay is None:
        return None
    a = replay.attrs
    return {k: a.get(k) for k in ("successes", "n", "success_rate", "wilson_95", "progress_mean", "by_source",
                                  "seeds", "obs")}


def _prompt_sizes(scene_segment, task_name: str) -> tuple:
    """((prompt, extent m), ...) of the in-scene demo's segmentation: how obs=perception tells the
    prompts' objects apart on the robot's table."""
    if len(scene_segment or {}) != 1:
        raise ValueError(f"task {task_name}: evaluate.obs=perception names the objects by the in-scene demo's "
                         f"segmentation (exactly one in-scene recording; found {len(scene_segment or {})})")
    objects = next(iter(scene_segment.values())).attrs.get("objects") or {}
    return tuple((p, float(o["extent_m"])) for p, o in objects.items() if "extent_m" in o)


def rollout_config(task, *, obs: str, obs_noise_m: float, execution: str, execute_steps: int, horizon_s: float,
                   grasp_heuristic: bool, grasp_threshold_m: float, grasp_on_touch: bool, push_m: float,
                   push_radius_m: float,
                   start: str, hand_orientation_cost: float, hand_orientation_follows_object: bool,
                   start_object: str, push_m_by_task: dict | None,
                   grasp_threshold_m_by_task: dict | None, perception: dict, perception_stride_px: int,
                   grasp_closure: str, closure_reach_m: float, closure_squeeze_m: float, closure_release_m: float,
                   grip_centring_m: float, contact_radius_m: float, layout: dict,
                   augment=None, scene=None, scene_hand=None):
    """The :class:`~aina_pipe.evaluation.rollout.RolloutConfig` of the evaluate stage's rollout
    parameters (the replay stage runs the same), a clear error naming the task for a bad value.
    ``start="demo"`` takes the start offsets from the training episodes of ``augment``, each
    relative to the in-scene demo's anchor cloud (``scene``, the frame they are aligned to), or with
    ``start_object="grasp"`` relative to the object a pick and place picks (the toy; its points in
    each episode, :func:`~aina_pipe.evaluation.replay.training_episodes` ``phases``) where it has one;
    ``hand_orientation_cost`` > 0 the prior's orientation from the in-scene retarget entry
    (``scene_hand``); ``push_m_by_task`` and ``grasp_threshold_m_by_task`` {task: m} override ``push_m``
    and ``grasp_threshold_m`` for the tasks they name;
    ``perception`` ({segment, track, unproject: params}) and ``perception_stride_px`` configure
    obs=perception (aina_pipe.params.rollout); ``grasp_closure="object"`` closes the hand on the
    prompt the training episodes pick (none on a task that picks nothing: the threshold heuristic
    there); ``layout`` the `layout:` block (:class:`~aina_pipe.world.layout.SceneLayout`)."""
    import numpy as np

    from aina_pipe.evaluation.replay import demo_start_offsets, training_episodes
    from aina_pipe.evaluation.rollout import STARTS, RolloutConfig

    name = task["name"]
    if not task.get("success"):
        raise ValueError(f"task {name}: the registry gives no success criterion")
    if start not in STARTS:
        raise ValueError(f"task {name}: start={start!r} is not available; starts: {STARTS}")
    push_m = float((push_m_by_task or {}).get(name, push_m))
    grasp_threshold_m = float((grasp_threshold_m_by_task or {}).get(name, grasp_threshold_m))
    dt = 1.0 / RolloutConfig.control_hz  # the training episodes sampled every control period
    extra = {}
    if (grasp_closure == "object" or grip_centring_m > 0) and augment is not None:
        anchor, points = scene_anchor_cloud(task, scene) if scene else (_anchor_index(task), None)
        extra["grasp_prompt"] = _start_prompt(training_episodes(augment, dt=dt, anchor_prompt=anchor,
                                                                contact_radius_m=contact_radius_m,
                                                                scene_anchor_points=points, phases=True))
    if start == "demo":
        if augment is None:
            raise ValueError(f"task {name}: start=demo needs the training set (the augment entry)")
        anchor, points = scene_anchor_cloud(task, scene) if scene else (_anchor_index(task), None)
        if start_object not in START_OBJECTS:
            raise ValueError(f"task {name}: start_object must be one of {START_OBJECTS}, got {start_object!r}")
        eps = training_episodes(augment, dt=dt, anchor_prompt=anchor, contact_radius_m=contact_radius_m,
                                scene_anchor_points=points, phases=start_object == "grasp")
        picked = _start_prompt(eps)
        if picked is not None:  # the starts of the episodes that pick it, relative to it
            eps = [ep for ep in eps if ep.grasp_prompt == picked]
        extra.update(start="demo", anchor_prompt=anchor, start_prompt=picked,
                     start_offsets=_nested_tuple(demo_start_offsets(eps, relative_to=start_object)))
    if hand_orientation_cost > 0:
        if len(scene_hand or {}) != 1:
            raise ValueError(f"task {name}: evaluate.hand_orientation_cost needs the in-scene demo's retarget entry "
                             f"(exactly one in-scene recording, found {len(scene_hand or {})})")
        extra.update(hand_orientation_cost=hand_orientation_cost,
                     hand_orientation=_nested_tuple(_task_hand_orientation(next(iter(scene_hand.values())))))
        if hand_orientation_follows_object:
            anchor, points = scene_anchor_cloud(task, scene)
            extra.update(anchor_prompt=anchor, hand_orientation_reference=_nested_tuple(points))
    try:
        return RolloutConfig(obs=obs, obs_noise_m=obs_noise_m, execution=execution, execute_steps=execute_steps,
                             horizon_s=horizon_s, grasp_heuristic=grasp_heuristic,
                             grasp_threshold_m=grasp_threshold_m, grasp_on_touch=grasp_on_touch, push_m=push_m,
                             push_radius_m=push_radius_m,
                             perception=perception, perception_stride_px=perception_stride_px,
                             grasp_closure=grasp_closure, closure_reach_m=closure_reach_m,
                             closure_squeeze_m=closure_squeeze_m, closure_release_m=closure_release_m,
                             grip_centring_m=grip_centring_m,
                             layout=layout, **extra)
    except ValueError as e:
        raise ValueError(f"task {name}: bad rollout parameter: {e}") from None


START_OBJECTS = ("anchor", "grasp")  # what evaluate.start=demo's offsets are relative to


def _start_prompt(episodes) -> int | None:
    """The prompt most training episodes pick (their ``grasp_prompt``; the toy), None when none picks."""
    picked = [ep.grasp_prompt for ep in episodes if ep.split == "train" and ep.grasp_prompt is not None]
    return max(set(picked), key=picked.count) if picked else None


def _nested_tuple(a):
    """An array as nested tuples (a frozen config's field)."""
    x = a.tolist() if hasattr(a, "tolist") else a
    return tuple(_nested_tuple(v) for v in x) if isinstance(x, (list, tuple)) else float(x)


def _anchor_index(task) -> int:
    prompts = list(task.get("prompts") or [])
    return prompts.index(task["anchor_prompt"]) if task.get("anchor_prompt") in prompts else 0


def scene_anchor_cloud(task, scene) -> tuple[int, np.ndarray]:
    """(anchor prompt index, its points (M, 3) in the robot base frame at the in-scene demo's first
    frame that sees them): where the hand-orientation prior was demonstrated."""
    import numpy as np

    name = task["name"]
    if len(scene or {}) != 1:
        raise ValueError(f"task {name}: evaluate.hand_orientation_follows_object needs the in-scene demo's unproject "
                         f"entry (exactly one in-scene recording, found {len(scene or {})})")
    u = next(iter(scene.values()))
    anchor = _anchor_index(task)
    O, V = np.asarray(u["object_points"]), np.asarray(u["object_visible"])
    sel = np.asarray(u["prompt_index"]) == anchor if "prompt_index" in u else np.ones(O.shape[1], bool)
    ok = V & np.isfinite(O).all(axis=2) & sel[None]
    if not ok.any():
        raise ValueError(f"task {name}: the in-scene demo never sees prompt {anchor}'s points")
    t = int(np.argmax(ok.any(axis=1)))
    return anchor, O[t][ok[t]]


def _task_hand_orientation(retarget_entry):
    """The in-scene demo's retargeted hand orientation R_base_hand (3, 3) where its task finger (the
    robot finger the contact map places first) is lowest: the press, the hook, the grasp."""
    import numpy as np

    from aina_pipe.robot.model import FINGERTIP_NAMES

    robot_finger = FINGERTIP_NAMES.index(next(iter(retarget_entry.attrs.get("contact_map") or {"index": "index"})))
    F, T = np.asarray(retarget_entry["fingertips"]), np.asarray(retarget_entry["T_frame_hand"])
    ok = np.isfinite(F).all(axis=(1, 2)) & np.isfinite(T).all(axis=(1, 2))
    k = np.flatnonzero(ok)[int(np.argmin(F[ok, robot_finger, 2]))]
    return T[k, :3, :3]


def visualize(rec, entry, item: str = "task", train=None, scene_hand=None):
    """The stored rollouts (scene object points, predicted / executed / achieved fingertips)."""
    path = entry.files("rerun") / "rollouts.rrd"
    if path.exists():
        rec.log_file_from_path(str(path))
        return [f"evaluate/{item}"]
    return []
