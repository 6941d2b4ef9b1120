"""replay: the training data's ceiling — every training episode executed as the dataset holds it (per task).

Each episode of the `augment` entry (the in-scene demo and the aligned in-the-wild demos, robot
fingertips in the robot base frame) is replayed on ``seeds`` evaluation placements (the
evaluation's first seeds: the same episodes a policy is scored on) through the evaluation's own
rollout — its observation, executor, contact handling, IK and physics
(:mod:`aina_pipe.evaluation.rollout`): a lead-in from the robot's start, then the episode from
1 s before its first contact, moved onto the episode's object by the pose registered from the
observed anchor points (:class:`~aina_pipe.evaluation.replay.ScriptedReplay`; the in-scene
cameras' view of the in-scene demo's first frame is the reference for every aligned episode; a
task whose anchor is round, ``align_yaw: hand``, is moved by the centroid).  ``register="phases"``:
an episode whose first contact is with another object than the anchor (the toy, dropped into its
fixed bowl) is moved by that object's observed centroid while it approaches and grasps it and by
the anchor's while it carries and drops it, blended along the carry
(:func:`~aina_pipe.evaluation.replay.transport_weights`); ``"anchor"`` moves every frame by the
anchor, which sends a toy's grasp to where the toy lay in its demo.  ``grasp_reference="hand"``
places an aligned episode's picked object under its grip as the in-scene episode's lies under its
own (:func:`~aina_pipe.evaluation.replay.training_episodes`).  What succeeds here is
what a policy that reproduced its training data exactly would do: the most any policy trained
on this data can score, and a quality gate on the data itself.

Outputs: ``success`` (E, S) and ``progress`` (E, S) per episode and seed, ``report/results.json``
and ``report/results.md``; attrs: ``successes`` / ``n`` / ``success_rate`` / ``wilson_95`` over
every (episode, seed), the same per source (``by_source``) and per episode (``episodes``).
The executions themselves, every control step of every (episode, seed) back to back (robot base
frame, m; q13 in ``ACTUATED_JOINTS`` order, rad; what the LeRobot export's robot episodes hold):
``rollout_q`` (ΣT, 13) the joints measured at the start of each step, ``rollout_q_target``
(ΣT, 13) the set-points commanded, ``rollout_fingertips`` (ΣT, 5, 3) the measured joints' FK,
``rollout_object_points`` (ΣT, N, 3) float16 the object points observed, ``rollout_qpos`` (ΣT, nq)
MuJoCo's whole state then (what re-renders the scene's cameras); ``rollout_start`` /
``rollout_length`` (E, S) where each execution's steps lie, ``rollout_reason`` (E, S) how it ended;
attrs ``rollout_config`` the RolloutConfig they ran with (it rebuilds each seed's scene).
"""
from __future__ import annotations


def replay(task, augment, out, scene=None, scene_hand=None, *, seeds: int, seed0: int, episodes: str, obs: str,
           obs_noise_m: float, execution: str, execute_steps: int, horizon_s: float, grasp_heuristic: bool,
           grasp_threshold_m: float, grasp_on_touch: bool, push_m: float, push_radius_m: float, start: str,
           hand_orientation_cost: float, hand_orientation_follows_object: bool, start_object: str,
           push_m_by_task: dict | None, grasp_threshold_m_by_task: dict | None, perception: dict,
           perception_stride_px: int, grasp_closure: str, closure_reach_m: float, closure_squeeze_m: float,
           closure_release_m: float, grip_centring_m: float, contact_radius_m: float, layout: dict, register: str,
           grasp_reference: str, jobs: int):
    import json

    import numpy as np

    from aina_pipe.evaluation.evaluate import evaluate_policies
    from aina_pipe.evaluation.replay import ScriptedReplay, training_episodes
    from aina_pipe.evaluation.rollout import OBSERVATIONS, config_dict
    from aina_pipe.metrics import wilson_interval
    from stages.evaluate import _anchor_index, rollout_config, scene_anchor_cloud

    name = task["name"]
    if obs not in OBSERVATIONS:
        raise ValueError(f"task {name}: replay.obs={obs!r} is not available; observations: {OBSERVATIONS}")
    if episodes not in EPISODE_SETS:
        raise ValueError(f"task {name}: replay.episodes must be one of {EPISODE_SETS}, got {episodes!r}")
    if register not in REGISTRATIONS:
        raise ValueError(f"task {name}: replay.register must be one of {REGISTRATIONS}, got {register!r}")
    if int(seeds) < 1:
        raise ValueError(f"task {name}: replay.seeds must be >= 1, got {seeds}")
    cfg = rollout_config(task, obs=obs, obs_noise_m=obs_noise_m, execution=execution, execute_steps=execute_steps,
                         horizon_s=horizon_s, grasp_heuristic=grasp_heuristic, grasp_threshold_m=grasp_threshold_m,
                         grasp_on_touch=grasp_on_touch, push_m=push_m, push_radius_m=push_radius_m, start=start,
                         hand_orientation_cost=hand_orientation_cost,
                         hand_orientation_follows_object=hand_orientation_follows_object, start_object=start_object,
                         push_m_by_task=push_m_by_task, grasp_threshold_m_by_task=grasp_threshold_m_by_task,
                         perception=perception,
                         perception_stride_px=perception_stride_px, grasp_closure=grasp_closure,
                         closure_reach_m=closure_reach_m, closure_squeeze_m=closure_squeeze_m,
                         closure_release_m=closure_release_m, grip_centring_m=grip_centring_m,
                         contact_radius_m=contact_radius_m, layout=layout, augment=augment, scene=scene,
                         scene_hand=scene_hand)
    anchor, points = scene_anchor_cloud(task, scene) if scene else (_anchor_index(task), None)
    eps = training_episodes(augment, dt=1.0 / cfg.control_hz, anchor_prompt=anchor,
                            contact_radius_m=contact_radius_m, scene_anchor_points=points,
                            phases=register == "phases", grasp_reference=grasp_reference)
    eps = [e for e in eps if episodes == "all" or e.source == episodes or e.split == episodes]
    if not eps:
        raise ValueError(f"task {name}: the training set has no {episodes!r} episode to replay")
    relative = "centroid" if task.get("align_yaw") == "hand" else "pose"
    seed_list = list(range(int(seed0), int(seed0) + int(seeds)))
    success = np.zeros((len(eps), len(seed_list)), bool)
    progress = np.zeros((len(eps), len(seed_list)), np.float32)
    rows = []

    def on_episode(done, total, summary):
        out.progress(done / total, f"episode {done}/{total}")

    policies = [ScriptedReplay(ep, relative="phases" if ep.transport is not None else relative) for ep in eps]
    results = evaluate_policies(name, policies, seed_list, jobs=jobs,
                                on_episode=on_episode, return_results=True, **_fields(cfg))
    for i, (ep, res) in enumerate(zip(eps, results)):
        success[i] = [bool(e["success"]) for e in res["episodes"]]
        progress[i] = [float(e.get("progress_max", 0.0) or 0.0) for e in res["episodes"]]
        rows.append({"recording": ep.recording, "source": ep.source, "split": ep.split, "start_frame": ep.start,
                     "successes": int(success[i].sum()), "n": len(seed_list), "reasons": res["reasons"],
                     "progress_mean": float(progress[i].mean())})

    def summary(sel):
        k, n = int(success[sel].sum()), int(success[sel].size)
        return {"successes": k, "n": n, "success_rate": k / n if n else float("nan"),
                "wilson_95": list(wilson_interval(k, n)), "progress_mean": float(progress[sel].mean())}

    sources = np.array([e.source for e in eps])
    total = summary(np.ones(len(eps), bool))
    by_source = {s: summary(sources == s) for s in sorted(set(sources))}
    out.write("success", success, rows="training episodes (attrs episodes)", cols="seeds")
    out.write("progress", progress, rows="training episodes (attrs episodes)", cols="seeds")
    _write_rollouts(out, [res.pop("results") for res in results], [[e["reason"] for e in res["episodes"]]
                                                                     for res in results], cfg.n_points)
    report = out.files("report")
    (report / "results.json").write_text(json.dumps({"task": name, **total, "by_source": by_source,
                                                     "episodes": rows, "seeds": seed_list}, indent=1))
    lo, hi = total["wilson_95"]
    lines = [f"# {name}: the training data replayed (its ceiling)", "",
             f"Every training episode as the dataset holds it, on seeds {seed_list[0]}–{seed_list[-1]}, "
             f"observations `{obs}`: **{total['successes']}/{total['n']}** ({100 * total['success_rate']:.0f}%, "
             f"Wilson 95% [{100 * lo:.0f}%, {100 * hi:.0f}%]).", "",
             "| source | success | mean best progress |", "|---|---|---|"]
    lines += [f"| {s} | {v['successes']}/{v['n']} | {v['progress_mean']:.2f} |" for s, v in by_source.items()]
    lines += ["", "| episode | source | split | success | mean best progress |", "|---|---|---|---|---|"]
    lines += [f"| {r['recording']} | {r['source']} | {r['split']} | {r['successes']}/{r['n']} | "
              f"{r['progress_mean']:.2f} |" for r in rows]
    (report / "results.md").write_text("\n".join(lines) + "\n")
    out.set_attrs(task=name, **total, by_source=by_source, episodes=rows, seeds=[seed_list[0], seed_list[-1]],
                  obs=obs, relative=relative, register=register, grasp_reference=grasp_reference,
                  phased=[ep.recording for ep in eps if ep.transport is not None], control_dt=cfg.control_dt,
                  rollout_config=config_dict(cfg))


EPISODE_SETS = ("all", "in_scene", "aligned", "fixed_offset", "train", "val")
REGISTRATIONS = ("anchor", "phases")  # anchor: every frame by the anchor object | phases: see the module docstring


def _write_rollouts(out, rollouts, reasons, n_points: int) -> None:
    """Every control step of the (E, S) executions back to back (see the module docstring); an
    execution that crashed (no result) has no steps."""
    import numpy as np

    runs = [r for per_episode in rollouts for r in per_episode]
    lengths = np.array([r.n_steps if r is not None else 0 for r in runs], np.int64)
    shape = (len(rollouts), len(rollouts[0]) if rollouts else 0)

    def steps(field, tail, dtype=np.float32):
        parts = [np.asarray(getattr(r, field), dtype) for r in runs if r is not None and r.n_steps]
        return np.concatenate(parts) if parts else np.zeros((0, *tail), dtype)

    codes = sorted({k for per_episode in reasons for k in per_episode})
    out.write("rollout_q", steps("observed_q", (13,)), units="rad", note="measured at the start of the step")
    out.write("rollout_q_target", steps("q_target", (13,)), units="rad", note="the step's commanded set-points")
    out.write("rollout_fingertips", steps("observed_fingertips", (5, 3)), frame="robot_base", units="m",
              order=["thumb", "index", "middle", "ring", "pinky"])
    out.write("rollout_object_points", steps("object_points", (n_points, 3), np.float16), frame="robot_base", units="m")
    nq = next((r.sim_qpos.shape[1] for r in runs if r is not None), 0)
    out.write("rollout_qpos", steps("sim_qpos", (nq,), np.float64), note="MuJoCo qpos at the start of the step")
    out.write("rollout_start", (np.cumsum(lengths) - lengths).reshape(shape), rows="training episodes", cols="seeds")
    out.write("rollout_length", lengths.reshape(shape), rows="training episodes", cols="seeds")
    out.write("rollout_reason", np.array([[codes.index(k) for k in per_episode] for per_episode in reasons],
                                         np.int16).reshape(shape), codes=codes)


def _fields(cfg) -> dict:
    """A RolloutConfig as evaluate_policy's keyword arguments."""
    from dataclasses import fields

    return {f.name: getattr(cfg, f.name) for f in fields(cfg)}
