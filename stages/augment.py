"""augment: the task's training set in the robot base frame, for one dataset variant (per task).

Variants (the rows of the paper's Table I; ``variant=…``):
  aina                  in-scene demo + in-the-wild demos aligned to it (the method)
  in_scene_only         the in-scene demo only
  wild_only             in-the-wild demos moved by a fixed head-to-workspace offset, no in-scene data
  scene_transform_wild  in-the-wild demos aligned to the in-scene demo; the in-scene demo not trained on
  scene_train_wild      in-scene demo + in-the-wild demos by the fixed offset (not aligned)
Validation is the same for every variant: held-out in-the-wild recordings (split by recording,
seeded), aligned to the in-scene demo, never augmented. ``drop_doubtful`` (default) leaves out
every demo that enters through its alignment while the align stage doubts it (a line in the job
log each; attrs ``dropped_doubtful``: recording -> reasons, and ``n_dropped_doubtful``); the split
is drawn before, so it does not move.
Objects of the aligned wild demos (``wild_view=…``): ``scene`` (default) the in-scene cameras'
cloud of the object moved through the wild demo's tracks (aina_pipe.dataset.views: the view the
robot has at deployment; the glasses see another side, 5-9 cm off in centroid on the toaster);
``glasses`` the wild demo's own tracked points (AINA).
Fingertips (``fingertips=…``): ``robot`` (default) the retarget stage's Ability Hand fingertips,
what the robot can reach and what it observes of itself at deployment; ``human`` the person's
as they are (AINA).

Outputs: objects (ΣT, N, 3) float32 and fingertips (ΣT, 5, 3) float32 (robot_base, m) of every
episode back to back; object_mask (E, N) bool; object_prompt (E, N) int16 each point's prompt
index (-1 = padding); episode_start / episode_length (E,) int64;
episode_split (E,) uint8 (0 train, 1 val). Windows (To observed frames, Tp targets) and the
seeded augmentation are cut at load time (aina_pipe.dataset), so the entry stays one copy of
the frames; attrs hold the recordings, the window sizes and the augmentation spec.
"""
from __future__ import annotations

WILD_VIEWS = ("scene", "glasses")  # how an aligned wild demo's objects are observed (aina_pipe.dataset.views)
VARIANTS = {  # variant -> (train on the in-scene demo, how in-the-wild demos enter training: None | aligned | fixed)
    "aina": (True, "aligned"),
    "in_scene_only": (True, None),
    "wild_only": (False, "fixed"),
    "scene_transform_wild": (False, "aligned"),
    "scene_train_wild": (True, "fixed"),
}


def augment(task, align, scene, wild, out, robot_hand=None, *, variant: str, fingertips: str, num_points: int,
            obs_frames: int, pred_frames: int, val_fraction: float, seed: int, translate_m: tuple, scale: tuple,
            yaw_deg: float, fingertip_noise_m: float, drop_doubtful: bool, wild_view: str):
    import numpy as np

    from aina_pipe.dataset.augment import AugmentationSpec
    from aina_pipe.dataset.views import filled_tracks, scene_view
    from aina_pipe.dataset.windows import make_episode
    from aina_pipe.geometry.align import apply_transform

    if variant not in VARIANTS:
        raise ValueError(f"task {task['name']}: unknown dataset variant {variant!r}; variants: {', '.join(VARIANTS)}")
    use_scene, wild_mode = VARIANTS[variant]
    if fingertips not in ("robot", "human"):
        raise ValueError(f"task {task['name']}: augment.fingertips must be 'robot' (retargeted to the Ability Hand) "
                         f"or 'human' (the person's, AINA), got {fingertips!r}")

    def tips(rid, person):
        """The recording's fingertips in its unproject frame: the robot's (retarget) or the person's."""
        if fingertips == "human":
            return np.asarray(person["fingertips"])
        if rid not in (robot_hand or {}):
            raise ValueError(f"recording {rid}: augment.fingertips=robot needs its retarget entry")
        return np.asarray(robot_hand[rid]["fingertips"])
    if use_scene and not scene:
        raise ValueError(f"task {task['name']}: variant {variant!r} trains on the in-scene demo, and it has none")
    wild_ids = sorted(align)
    rng = np.random.default_rng(seed)
    n_val = max(1, int(round(val_fraction * len(wild_ids)))) if len(wild_ids) > 1 and val_fraction > 0 else 0
    val_ids = set(rng.permutation(wild_ids)[:n_val].tolist())

    if wild_view not in WILD_VIEWS:
        raise ValueError(f"task {task['name']}: augment.wild_view must be one of {WILD_VIEWS}, got {wild_view!r}")
    prompts = list(task.get("prompts") or [])
    anchor = prompts.index(task["anchor_prompt"]) if task.get("anchor_prompt") in prompts else 0

    def prompts_of(u, n_points):
        """Each of the recording's points' prompt index (M,): the unproject entry's, else all 0."""
        return np.asarray(u["prompt_index"], np.int16) if "prompt_index" in u else np.zeros(n_points, np.int16)

    if wild_view == "scene" and (wild_mode == "aligned" or val_ids):  # validation is always aligned
        if len(scene or {}) != 1:
            raise ValueError(f"task {task['name']}: augment.wild_view=scene shows the aligned wild demos' objects as the "
                             f"in-scene cameras saw them: it needs exactly one in-scene recording, found "
                             f"{len(scene or {})} (augment.wild_view=glasses keeps the glasses' view)")
        sc0 = next(iter(scene.values()))
        first = filled_tracks(sc0["object_points"], sc0["object_visible"])[0]
        ok = np.isfinite(first).all(axis=1)
        scene_cloud, scene_prompt = first[ok], prompts_of(sc0, len(first))[ok]

    episodes = []  # (recording, source, split, points, visible, fingertips, prompt of each point)
    dropped = {}   # recording -> the align stage's doubts about its alignment
    if use_scene:
        for sid, sc in sorted(scene.items()):
            P = np.asarray(sc["object_points"])
            episodes.append((sid, "in_scene", 0, P, np.asarray(sc["object_visible"]), tips(sid, sc),
                             prompts_of(sc, P.shape[1])))
    for rid in wild_ids:
        a, w = align[rid], wild[rid]
        uses_alignment = rid in val_ids or wild_mode == "aligned"
        if uses_alignment and drop_doubtful and a.attrs.get("doubts"):
            dropped[rid] = list(a.attrs["doubts"])
            print(f"augment {task['name']}: {rid} left out, doubtfully aligned: {'; '.join(dropped[rid])}", flush=True)
            continue
        if uses_alignment:
            T = np.asarray(a["T_base_world"])
            P, V = np.asarray(a["object_points"]), np.asarray(a["object_visible"])
            prompt = prompts_of(w, P.shape[1])
            if wild_view == "scene":
                P, prompt = scene_view(scene_cloud, scene_prompt, P, V, prompt, anchor_prompt=anchor)
                V = np.ones(P.shape[:2], bool)
            episodes.append((rid, "aligned", int(rid in val_ids), P, V, apply_transform(T, tips(rid, w)), prompt))
        elif wild_mode == "fixed":
            T = np.asarray(a["T_base_world_fixed"])
            P = apply_transform(T, np.asarray(w["object_points"]))
            episodes.append((rid, "fixed_offset", 0, P, np.asarray(w["object_visible"]),
                             apply_transform(T, tips(rid, w)), prompts_of(w, P.shape[1])))
    if not any(e[2] == 0 for e in episodes):
        raise ValueError(f"task {task['name']}: variant {variant!r} has no training recording"
                         + (f" (left out as doubtfully aligned: {sorted(dropped)})" if dropped else ""))
    if n_val and not any(e[2] == 1 for e in episodes):
        raise ValueError(f"task {task['name']}: every validation recording ({sorted(val_ids)}) is doubtfully aligned "
                         f"and left out; keep them with augment.drop_doubtful=false")

    objects, tips, masks, lengths, splits, names, sources, filled, point_prompts = [], [], [], [], [], [], [], [], []
    for k, (rid, src, split, P, V, F, prompt) in enumerate(episodes):
        ep_rng = np.random.default_rng([seed, k])
        try:
            ep = make_episode(P, V, F, num_points, ep_rng)
        except ValueError as exc:
            raise ValueError(f"recording {rid}: {exc}") from None
        objects.append(ep.objects)
        tips.append(ep.fingertips)
        masks.append(ep.mask)
        point_prompts.append(np.where(ep.point_index >= 0, prompt[np.maximum(ep.point_index, 0)], -1).astype(np.int16))
        lengths.append(len(ep.objects))
        splits.append(split)
        names.append(rid)
        sources.append(src)
        filled.append(ep.filled_fingertip_frames)
    lengths = np.asarray(lengths, np.int64)
    spec = AugmentationSpec(tuple(translate_m), tuple(scale), float(yaw_deg), float(fingertip_noise_m))
    out.write("objects", np.concatenate(objects), frame="robot_base", units="m")
    out.write("fingertips", np.concatenate(tips), frame="robot_base", units="m",
              order=["thumb", "index", "middle", "ring", "pinky"])
    out.write("object_mask", np.stack(masks))
    out.write("object_prompt", np.stack(point_prompts), prompts=list(task.get("prompts") or []), padding=-1)
    out.write("episode_start", np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64))
    out.write("episode_length", lengths)
    out.write("episode_split", np.asarray(splits, np.uint8), codes=["train", "val"])
    out.set_attrs(variant=variant, fingertips=fingertips, recordings=names, sources=sources, obs_frames=int(obs_frames),
                  pred_frames=int(pred_frames), num_points=int(num_points), seed=int(seed),
                  augmentation=spec.to_dict(), frame="robot_base", units="m",
                  val_recordings=sorted(val_ids & set(names)), filled_fingertip_frames=filled,
                  dropped_doubtful=dropped, n_dropped_doubtful=len(dropped),
                  windows={"train": int(lengths[np.asarray(splits) == 0].sum()),
                           "val": int(lengths[np.asarray(splits) == 1].sum())})


def visualize(rec, entry, item: str = "task", align=None, scene=None, wild=None, robot_hand=None, samples: int = 8):
    """A few training windows, augmented as in epoch 0: the last observed object cloud, the
    observed fingertip history and the target fingertip trajectory (robot base frame)."""
    import numpy as np
    import rerun as rr

    from aina_pipe.dataset.torch_dataset import WindowArrays

    arrays = WindowArrays(entry, "train")
    written = []
    picks = np.linspace(0, len(arrays) - 1, min(samples, len(arrays))).astype(int)
    for s, i in enumerate(picks):
        w = arrays.window(int(i))
        base = f"augment/sample_{s:02d}_{arrays.recordings[w['episode']]}_t{w['t']}"
        rec.log(f"{base}/objects", rr.Points3D(w["obs_objects"][-1][w["obs_mask"]], colors=[200, 200, 200],
                                                radii=0.003), static=True)
        rec.log(f"{base}/observed_fingertips", rr.LineStrips3D(list(np.transpose(w["obs_fingertips"], (1, 0, 2))),
                                                               colors=[80, 160, 255], radii=0.002), static=True)
        rec.log(f"{base}/target_fingertips", rr.LineStrips3D(list(np.transpose(w["target_fingertips"], (1, 0, 2))),
                                                             colors=[255, 120, 60], radii=0.002), static=True)
        written.append(base)
    return written
