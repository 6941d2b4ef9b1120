"""The camera views of a recording as the object stages see them: images, metric depth,
intrinsics and the camera's pose per frame in the recording's 3D frame.

In the wild: one view, the rectified left SLAM camera (stereo depth; frame ``world``). In
scene: every RGB-D camera (measured depth; frame ``robot_base``, fixed extrinsics).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


class GreyFrames:
    """(T, H, W) uint8 view of (T, H, W, 3) RGB frames, converted one frame at a time."""

    def __init__(self, rgb):
        self._rgb = rgb
        self.shape = tuple(rgb.shape[:3])

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, t):
        import cv2

        return cv2.cvtColor(np.asarray(self._rgb[t]), cv2.COLOR_RGB2GRAY)


@dataclass
class View:
    name: str
    grey: Any                # (T, H, W) uint8, lazy
    colour: Any              # (T, H, W, 3) uint8 or None
    depth: Any               # (T, H, W) float32 m along the camera z, NaN invalid, lazy
    K: np.ndarray            # (3, 3)
    T_frame_cam: np.ndarray  # (T, 4, 4) camera → the recording's 3D frame (NaN where unknown)
    frame_ok: np.ndarray     # (T,) bool

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return int(self.grey.shape[2]), int(self.grey.shape[1])

    def image(self, t: int) -> np.ndarray:
        """The frame for appearance models: colour when there is one, else grey."""
        return np.asarray(self.colour[t]) if self.colour is not None else np.asarray(self.grey[t])


def recording_views(ingest, rectify=None, depth=None) -> tuple[list[View], str]:
    """The views of a recording and the name of its 3D frame. ``rectify``/``depth`` are the
    stereo stages' entries (in the wild) or empty (in scene); without ``depth`` the in-the-wild
    view has no depth (enough for tracking)."""
    if rectify:
        return [View("rect_left", rectify["rect_left"], None, depth["depth"] if depth else None, np.asarray(rectify["K"]),
                     np.asarray(rectify["T_world_rect"]), np.asarray(rectify["frame_ok"]))], "world"
    cams = list(ingest.attrs.get("cameras") or [])
    if not cams or f"depth_{cams[0]}" not in ingest:
        raise ValueError("the recording has neither stereo depth nor RGB-D cameras")
    views = []
    for c in cams:
        rgb = ingest[f"rgb_{c}"]
        T = rgb.shape[0]
        views.append(View(c, GreyFrames(rgb), rgb, ingest[f"depth_{c}"], np.asarray(ingest[f"K_{c}"]),
                          np.repeat(np.asarray(ingest[f"T_base_{c}"])[None], T, axis=0), np.ones(T, bool)))
    return views, "robot_base"


def no_pose_reason(ingest) -> str:
    """Why a recording has no camera pose, as ingest recorded it (": the recording has no
    trajectory (…)"), or "" when it has poses or is in scene (fixed extrinsics)."""
    if "T_world_device" in ingest:
        valid = np.asarray(ingest["pose_valid"]) if "pose_valid" in ingest else np.ones(1, bool)
        return "" if valid.any() else ": its trajectory gives a pose at none of its frames"
    if any(k.startswith("T_base_") for k in ingest.keys()):
        return ""
    why = ingest.attrs.get("trajectory_missing_reason")
    return ": the recording has no trajectory" + (f" ({why})" if why else "")


def hand_in_frame(ingest, triangulate=None):
    """(T, 5, 3) fingertips and (T, 21, 3) landmarks of the right hand in the recording's 3D frame
    (in the wild: device tracking + poses → world; in scene: triangulated, robot base), NaN missing."""
    from aina_pipe.geometry.unproject import hand_landmarks_world

    if triangulate:
        lm = np.asarray(triangulate["landmarks"], dtype=np.float64)
        lm[~np.asarray(triangulate["valid"], bool)] = np.nan
        return lm[:, :5], lm
    if "hand_landmarks" not in ingest or "T_world_device" not in ingest:
        return None, None
    world = hand_landmarks_world(np.asarray(ingest["hand_landmarks"]), np.asarray(ingest["T_world_device"]),
                                 np.asarray(ingest["hand_valid"]) if "hand_valid" in ingest else None)
    return world[:, :5], world
