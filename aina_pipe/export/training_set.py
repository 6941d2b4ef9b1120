"""The training set as LeRobot episodes: one per recording of the ``augment`` entry (the in-scene
demo and the aligned in-the-wild demos of its variant, robot base frame, m).

``observation.state`` the 5 fingertips (15), ``observation.environment_state`` the N object points
(3N, masked ones zero), ``observation.object_mask`` (N,) which of them are real, ``action`` the
next frame's fingertips (the last frame repeats itself); the glasses' view
(``observation.images.glasses``: the rectified left SLAM image, grey as RGB, or the Aria RGB
image) in the wild and the RGB-D cameras' colour (``observation.images.<camera>``) in scene, black
where a recording has no such camera; metadata: recording, source, split, variant, alignment
diagnostics (JSON).
"""
from __future__ import annotations

import json

import numpy as np

from aina_pipe.export.episodes import TIP_NAMES, instruction, points, vector, video

GLASSES_VIEWS = ("rect_left", "rgb", "none")
ALIGN_DIAGNOSTICS = ("scene_recording", "yaw_deg", "hand_yaw_deg", "yaw_from", "yaw_contrast", "object_fit",
                     "object_fit_m", "object_offset_m", "kabsch_rms_m", "tilt_discarded_deg", "translation_m",
                     "doubts", "notes")


def frame_rate(timestamps_ns, recording: str) -> int:
    """Frames per second of a recording from its timestamps (ns): a whole number, as LeRobot needs."""
    d = np.diff(np.asarray(timestamps_ns, np.int64))
    if not len(d) or np.median(d) <= 0:
        raise ValueError(f"recording {recording}: fewer than two increasing timestamps")
    hz = 1e9 / float(np.median(d))
    fps = int(round(hz))
    if fps < 1 or abs(hz - fps) > 0.01 * fps:
        raise ValueError(f"recording {recording}: frame rate {hz:.3f} Hz is not a whole number of frames per second")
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
    rates = {rid: frame_rate(ingest[rid]["timestamps_ns"], rid) for rid in names}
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

    features = {"observation.state": vector(TIP_NAMES),
                "observation.environment_state": points(n_points),
                "observation.object_mask": {"dtype": "bool", "shape": [n_points], "names": None},
                "action": vector(TIP_NAMES)}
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
        features[key] = video(shapes.pop())

    def episodes():
        for e, (rid, src) in enumerate(zip(names, sources)):
            s, n = int(start[e]), int(length[e])
            tips = np.asarray(augment["fingertips"][s:s + n], np.float32).reshape(n, 15)
            mask = np.asarray(augment["object_mask"][e], bool)
            objects = np.where(mask[None, :, None], np.asarray(augment["objects"][s:s + n], np.float32), 0.0)
            arrays = {"observation.state": tips,
                      "observation.environment_state": objects.astype(np.float32).reshape(n, 3 * n_points),
                      "observation.object_mask": np.repeat(mask[None], n, 0),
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


def _rgb(frames: np.ndarray, n: int, what: str) -> np.ndarray:
    """(n, H, W, 3) uint8 from grey (T, H, W) or colour (T, H, W, 3) frames, T == n."""
    if len(frames) != n:
        raise ValueError(f"{what}: {len(frames)} frames for an episode of {n}")
    frames = np.asarray(frames, np.uint8)
    return np.repeat(frames[..., None], 3, axis=-1) if frames.ndim == 3 else frames
