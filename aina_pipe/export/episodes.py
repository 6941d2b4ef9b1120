"""LeRobot features and episodes from our cache entries, for
:func:`aina_pipe.export.lerobot_env.write_dataset`.

Two datasets (every position in the robot base frame, metres; joints q13 in
``aina_pipe.robot.model.ACTUATED_JOINTS`` order, radians):

- :func:`training_dataset`: one episode per recording of the ``augment`` entry (the in-scene demo
  and the aligned in-the-wild demos of its variant): ``observation.state`` the 5 fingertips
  (15), ``observation.environment_state`` the N object points (3N, padding zeros),
  ``observation.object_mask`` (N,) which of them are real, ``action`` the next frame's
  fingertips (the last frame repeats itself); the glasses' view (``observation.images.glasses``:
  the rectified left SLAM image, grey as RGB, or the Aria RGB image) in the wild and the RGB-D
  cameras' colour (``observation.images.<camera>``) in scene, black where a recording has no
  such camera.
- :func:`robot_dataset`: one episode per execution of the ``replay`` entry (the robot replaying
  a training episode on one evaluation seed): ``observation.state`` the 13 measured joints and
  their FK fingertips (28), ``observation.environment_state`` the observed object points (3N),
  ``action`` the 13 commanded joint set-points, the in-scene RGB-D pair's colour
  (``observation.images.front_left`` / ``front_right``) re-rendered from the recorded states
  (:mod:`aina_pipe.export.robot_cameras`).

Each returns (features, fps, episodes): LeRobot feature dicts, frames per second, and an iterator
of (message, arrays) pairs whose messages carry the task text and the episode's ``metadata``
(recording, source, split, alignment diagnostics / seed, success, end reason).
"""
from __future__ import annotations

import json

import numpy as np

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
TIP_NAMES = [f"{f}_tip.{a}" for f in FINGERS for a in "xyz"]
GLASSES_VIEWS = ("rect_left", "rgb", "none")
ALIGN_DIAGNOSTICS = ("scene_recording", "yaw_deg", "hand_yaw_deg", "yaw_from", "yaw_contrast", "object_fit",
                     "object_fit_m", "object_offset_m", "kabsch_rms_m", "tilt_discarded_deg", "translation_m",
                     "doubts", "notes")


def _vector(names: list[str]) -> dict:
    return {"dtype": "float32", "shape": [len(names)], "names": names}


def _video(shape) -> dict:
    return {"dtype": "video", "shape": [int(shape[0]), int(shape[1]), 3], "names": ["height", "width", "channels"]}


def instruction(task) -> str:
    """The task's language instruction (registry field ``instruction``): each episode's LeRobot task."""
    text = task.get("instruction")
    if not text:
        raise ValueError(f"task {task['name']}: the registry gives no `instruction` (the episodes' task text, "
                         f"e.g. \"push the toaster's lever down\")")
    return str(text)


def frame_rate(timestamps_ns) -> int:
    """Frames per second of a recording from its timestamps (ns): a whole number, as LeRobot needs."""
    d = np.diff(np.asarray(timestamps_ns, np.int64))
    if not len(d) or np.median(d) <= 0:
        raise ValueError("fewer than two increasing timestamps")
    hz = 1e9 / float(np.median(d))
    fps = int(round(hz))
    if fps < 1 or abs(hz - fps) > 0.01 * fps:
        raise ValueError(f"frame rate {hz:.3f} Hz is not a whole number of frames per second")
    return fps


def training_dataset(task, augment, align, ingest, rectify, *, glasses_view: str, scene_cameras: bool):
    """(features, fps, episodes) of the training set in ``augment`` (see the module docstring);
    ``align`` / ``rectify`` map in-the-wild recordings to their entries, ``ingest`` every recording."""
    if glasses_view not in GLASSES_VIEWS:
        raise ValueError(f"task {task['name']}: glasses_view must be one of {GLASSES_VIEWS}, got {glasses_view!r}")
    text = instruction(task)
    a = augment.attrs
    names, sources = list(a["recordings"]), list(a["sources"])
    start, length = np.asarray(augment["episode_start"]), np.asarray(augment["episode_length"])
    split_codes = augment.array_attrs("episode_split").get("codes", ["train", "val"])
    splits = [split_codes[int(s)] for s in np.asarray(augment["episode_split"])]
    n_points = int(augment["objects"].shape[1])
    rates = {rid: frame_rate(ingest[rid]["timestamps_ns"]) for rid in names}
    if len(set(rates.values())) != 1:
        raise ValueError(f"task {task['name']}: the recordings' frame rates differ ({rates}); LeRobot needs one")
    wild = [rid for rid, src in zip(names, sources) if src != "in_scene"]
    scene = [rid for rid, src in zip(names, sources) if src == "in_scene"]

    def glasses_frames(rid):
        if glasses_view == "rgb":
            if "rgb" not in ingest[rid]:
                raise ValueError(f"recording {rid}: glasses_view=rgb, but its ingest entry has no Aria RGB "
                                 f"(simulate.render_rgb=true records it)")
            return ingest[rid]["rgb"]
        return rectify[rid]["rect_left"]

    features = {"observation.state": _vector(TIP_NAMES),
                "observation.environment_state": {"dtype": "float32", "shape": [3 * n_points], "names": None},
                "observation.object_mask": {"dtype": "bool", "shape": [n_points], "names": None},
                "action": _vector(TIP_NAMES)}
    videos = {}  # feature -> recording -> lazy (T, H, W[, 3]) frames
    if glasses_view != "none" and wild:
        videos["observation.images.glasses"] = {rid: glasses_frames(rid) for rid in wild}
    if scene_cameras:
        for rid in scene:
            for cam in ingest[rid].attrs.get("cameras", []):
                videos.setdefault(f"observation.images.{cam}", {})[rid] = ingest[rid][f"rgb_{cam}"]
    for key, by_rec in videos.items():
        shapes = {tuple(f.shape[1:3]) for f in by_rec.values()}
        if len(shapes) != 1:
            raise ValueError(f"task {task['name']}: {key} frames differ in size between recordings ({shapes})")
        features[key] = _video(shapes.pop())

    def episodes():
        for e, (rid, src) in enumerate(zip(names, sources)):
            s, n = int(start[e]), int(length[e])
            tips = np.asarray(augment["fingertips"][s:s + n], np.float32).reshape(n, 15)
            arrays = {"observation.state": tips,
                      "observation.environment_state": np.asarray(augment["objects"][s:s + n],
                                                                  np.float32).reshape(n, 3 * n_points),
                      "observation.object_mask": np.repeat(np.asarray(augment["object_mask"][e], bool)[None], n, 0),
                      "action": np.concatenate([tips[1:], tips[-1:]])}
            for key, by_rec in videos.items():
                if rid in by_rec:
                    arrays[key] = _rgb(np.asarray(by_rec[rid]), n, f"recording {rid}: {key}")
            diagnostics = {k: align[rid].attrs.get(k) for k in ALIGN_DIAGNOSTICS} if src == "aligned" else {}
            metadata = {"recording": rid, "source": src, "split": splits[e], "variant": str(a.get("variant")),
                        "fingertips": str(a.get("fingertips")), "alignment": json.dumps(diagnostics)}
            yield ({"task": text, "length": n, "blank": [k for k in videos if k not in arrays],
                    "metadata": metadata}, arrays)

    return features, rates[names[0]], episodes()


def robot_dataset(task, replay, *, cameras: bool, camera_px):
    """(features, fps, episodes) of the robot's executions in ``replay`` (see the module docstring);
    ``cameras``: with the two camera videos, ``camera_px`` (width, height) their size."""
    from aina_pipe.robot.model import ACTUATED_JOINTS

    text = instruction(task)
    a = replay.attrs
    if "rollout_qpos" not in replay or "rollout_config" not in a:
        raise ValueError(f"task {task['name']}: the replay entry keeps no executions (it predates the export): "
                         f"rebuild it with `aina run replay task={task['name']} --force replay`")
    rows = a["episodes"]
    seeds = list(range(int(a["seeds"][0]), int(a["seeds"][1]) + 1))
    start, length = np.asarray(replay["rollout_start"]), np.asarray(replay["rollout_length"])
    success = np.asarray(replay["success"])
    progress = np.asarray(replay["progress"])
    reason, codes = np.asarray(replay["rollout_reason"]), replay.array_attrs("rollout_reason")["codes"]
    n_points = int(replay["rollout_object_points"].shape[1])
    joints = [f"{j}.pos" for j in ACTUATED_JOINTS]
    features = {"observation.state": _vector(joints + TIP_NAMES),
                "observation.environment_state": {"dtype": "float32", "shape": [3 * n_points], "names": None},
                "action": _vector([f"{j}.target" for j in ACTUATED_JOINTS])}
    width, height = (int(v) for v in camera_px)
    if cameras:
        from aina_pipe.export.robot_cameras import CAMERAS, render_execution, rollout_config

        config = rollout_config(a["rollout_config"])
        features.update({f"observation.images.{c}": _video((height, width)) for c in CAMERAS})
    fps = int(round(1.0 / float(a["control_dt"])))

    def episodes():
        for e, row in enumerate(rows):
            for k, seed in enumerate(seeds):
                s, n = int(start[e, k]), int(length[e, k])
                if n == 0:
                    continue  # the execution crashed before its first step
                q = np.asarray(replay["rollout_q"][s:s + n], np.float32)
                tips = np.asarray(replay["rollout_fingertips"][s:s + n], np.float32).reshape(n, 15)
                arrays = {"observation.state": np.concatenate([q, tips], axis=1),
                          "observation.environment_state": np.asarray(replay["rollout_object_points"][s:s + n],
                                                                      np.float32).reshape(n, 3 * n_points),
                          "action": np.asarray(replay["rollout_q_target"][s:s + n], np.float32)}
                if cameras:
                    views = render_execution(task["name"], seed, config, np.asarray(replay["rollout_qpos"][s:s + n]),
                                             width=width, height=height)
                    arrays.update({f"observation.images.{c}": v for c, v in views.items()})
                metadata = {"recording": row["recording"], "source": row["source"], "split": row["split"],
                            "seed": seed, "success": bool(success[e, k]), "reason": codes[int(reason[e, k])],
                            "progress_max": float(progress[e, k])}
                yield {"task": text, "length": n, "blank": [], "metadata": metadata}, arrays

    return features, fps, episodes()


def _rgb(frames: np.ndarray, n: int, what: str) -> np.ndarray:
    """(n, H, W, 3) uint8 from grey (T, H, W) or colour (T, H, W, 3) frames, T == n."""
    if len(frames) != n:
        raise ValueError(f"{what}: {len(frames)} frames for an episode of {n}")
    frames = np.asarray(frames, np.uint8)
    return np.repeat(frames[..., None], 3, axis=-1) if frames.ndim == 3 else frames
