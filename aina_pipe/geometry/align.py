"""Aligning an in-the-wild demo (Aria world frame) to the in-scene demo (robot base frame), as
AINA does: a rotation about gravity from the initial hand poses, a translation from the initial
object centroids.

Both frames are gravity-aligned with z up (Aria's world; the robot base), so only the yaw about
z and a 3D offset separate them.  The rotation is applied about a vertical axis through the
in-the-wild object centroid ``c_w`` and followed by the translation, so the aligned centroid lands
exactly on the in-scene centroid ``c_s``::

    p_base = R_z (p_world - c_w) + c_s

(AINA's code rotates about the world origin and then translates by the un-rotated centroid
difference, which moves the aligned centroid away from ``c_s`` by ``(I - R_z) c_w`` — metres when
the Aria world origin is metres away from the object.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def kabsch_rotation(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, float]:
    """The rotation R minimising sum ||R (a_i - mean a) - (b_i - mean b)||² over matched points
    A, B (M, 3), and the RMS residual of that fit (m)."""
    from scipy.spatial.transform import Rotation

    a = A - A.mean(axis=0)
    b = B - B.mean(axis=0)
    rot, _ = Rotation.align_vectors(b, a)
    R = rot.as_matrix()
    return R, float(np.sqrt(np.mean(np.sum((a @ R.T - b) ** 2, axis=1))))


def yaw_of(R: np.ndarray) -> float:
    """The angle (rad) of the rotation about z closest to R (Frobenius): atan2(R10 - R01, R00 + R11)."""
    return float(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_about_pivot(yaw: float, pivot: np.ndarray, target: np.ndarray) -> np.ndarray:
    """4x4 T with T p = R_z(yaw) (p - pivot) + target."""
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw)
    T[:3, 3] = np.asarray(target, float) - T[:3, :3] @ np.asarray(pivot, float)
    return T


def apply_transform(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Points (..., 3) mapped by the 4x4 T (NaN stays NaN)."""
    P = np.asarray(P, dtype=np.float64)
    return P @ T[:3, :3].T + T[:3, 3]


def object_centroid(points: np.ndarray, visible: np.ndarray, frames: int) -> tuple[np.ndarray, list[int]]:
    """Mean over the first ``frames`` frames that see any point of the per-frame
    centroids of the visible points (T, N, 3) / (T, N). Returns the centroid and the frames used."""
    used, cents = [], []
    for t in range(points.shape[0]):
        ok = visible[t] & np.isfinite(points[t]).all(axis=1)
        if ok.any():
            cents.append(points[t][ok].mean(axis=0))
            used.append(t)
            if len(used) == frames:
                break
    if not used:
        raise ValueError("no frame sees any object point")
    return np.mean(cents, axis=0), used


def first_hand_frame(keypoints: np.ndarray, required: np.ndarray) -> int:
    """The first frame where every ``required`` keypoint index (of (T, K, 3)) is finite, else -1."""
    ok = np.isfinite(keypoints[:, required]).all(axis=(1, 2))
    idx = np.flatnonzero(ok)
    return int(idx[0]) if idx.size else -1


def refine_yaw_on_objects(wild_points: np.ndarray, scene_points: np.ndarray, yaw0: float, *,
                         search_deg: float = 60.0, step_deg: float = 1.0) -> tuple[float, float]:
    """The yaw within ``yaw0 ± search_deg`` that best overlays the in-the-wild object cloud on the
    in-scene one, both centred on their centroids (M, 3) / (K, 3): the symmetric mean
    nearest-neighbour distance is minimised on a ``step_deg`` grid, then refined to 0.1°.
    Returns (yaw, its mean distance in m)."""
    from scipy.spatial import cKDTree

    a = wild_points - wild_points.mean(axis=0)
    b = scene_points - scene_points.mean(axis=0)
    tree_b = cKDTree(b)

    def cost(yaw):
        r = a @ rot_z(yaw).T
        return 0.5 * (tree_b.query(r)[0].mean() + cKDTree(r).query(b)[0].mean())

    grid = yaw0 + np.radians(np.arange(-search_deg, search_deg + 1e-9, step_deg))
    best = float(grid[int(np.argmin([cost(y) for y in grid]))])
    fine = best + np.radians(np.arange(-step_deg, step_deg + 1e-9, 0.1))
    costs = [cost(y) for y in fine]
    k = int(np.argmin(costs))
    return float(fine[k]), float(costs[k])


@dataclass
class Alignment:
    """T_base_world (4x4) and how it was found."""
    T_base_world: np.ndarray
    yaw: float                  # rad, rotation about gravity world -> base
    kabsch_rms_m: float         # residual of the full 3D Kabsch fit of the hand keypoints
    yaw_rms_m: float            # residual after keeping only the yaw
    tilt_discarded_rad: float   # angle between the full Kabsch rotation and its yaw part
    wild_centroid: np.ndarray   # c_w, world (the pivot)
    scene_centroid: np.ndarray  # c_s, robot base
    wild_hand_frame: int
    scene_hand_frame: int
    keypoints: list[int]
    hand_yaw: float = 0.0       # rad, the yaw of the hand fit alone (before any object refinement)
    object_fit_m: float = float("nan")  # mean cloud distance after the object refinement


def align_wild_to_scene(wild_points, wild_visible, wild_hand, scene_points, scene_visible, scene_hand, *,
                        keypoints=None, required=(0, 1, 2, 3, 4), centroid_frames: int = 3,
                        refine_search_deg: float = 0.0) -> Alignment:
    """AINA's alignment of one in-the-wild demo to the in-scene demo.

    Object points (T, N, 3) with visibility (T, N) and hand keypoints (T, K, 3) (NaN = not
    tracked; K = 21 Aria landmarks, fingertips first) of both demos.  Each demo's hand frame is
    its first frame where the ``required`` keypoints (default the 5 fingertips) are known; the
    Kabsch fit uses every keypoint of ``keypoints`` (default all K) known in both hand frames.
    ``refine_search_deg`` > 0 (not in AINA): then the yaw is refined within that range around the
    hand's yaw by overlaying the first-frame object clouds (:func:`refine_yaw_on_objects`).
    """
    K = wild_hand.shape[1]
    cand = np.arange(K) if keypoints is None else np.asarray(keypoints, int)
    req = np.asarray(required, int)
    hw = first_hand_frame(wild_hand, req)
    hs = first_hand_frame(scene_hand, req)
    if hw < 0:
        raise ValueError(f"the hand is never tracked with keypoints {req.tolist()} known")
    if hs < 0:
        raise ValueError(f"the in-scene demo's hand is never triangulated with keypoints {req.tolist()} known")
    kp = cand[np.isfinite(wild_hand[hw, cand]).all(axis=1) & np.isfinite(scene_hand[hs, cand]).all(axis=1)]
    if kp.size < 3:
        raise ValueError("the Kabsch fit needs at least 3 keypoints known in both demos")
    R, rms = kabsch_rotation(wild_hand[hw, kp], scene_hand[hs, kp])
    yaw = yaw_of(R)
    Rz = rot_z(yaw)
    a = wild_hand[hw, kp] - wild_hand[hw, kp].mean(axis=0)
    b = scene_hand[hs, kp] - scene_hand[hs, kp].mean(axis=0)
    yaw_rms = float(np.sqrt(np.mean(np.sum((a @ Rz.T - b) ** 2, axis=1))))
    tilt = float(np.arccos(np.clip((np.trace(Rz.T @ R) - 1.0) / 2.0, -1.0, 1.0)))
    c_w, fw = object_centroid(wild_points, wild_visible, centroid_frames)
    c_s, fs = object_centroid(scene_points, scene_visible, centroid_frames)
    hand_yaw, fit = yaw, float("nan")
    if refine_search_deg > 0:
        cloud = lambda P, V, t: P[t][V[t] & np.isfinite(P[t]).all(axis=1)]  # noqa: E731
        yaw, fit = refine_yaw_on_objects(cloud(wild_points, wild_visible, fw[0]),
                                         cloud(scene_points, scene_visible, fs[0]), yaw,
                                         search_deg=refine_search_deg)
    return Alignment(yaw_about_pivot(yaw, c_w, c_s), yaw, rms, yaw_rms, tilt, c_w, c_s, hw, hs, kp.tolist(),
                     hand_yaw, fit)


def head_frame_to_workspace(T_world_device0: np.ndarray, device_forward: np.ndarray,
                            head_in_base: np.ndarray) -> np.ndarray:
    """T_base_world of the "fixed camera-to-workspace offset" baseline (no in-scene data): the
    first-frame head pose, reduced to its position and its yaw (the device's forward axis
    ``device_forward`` (3,) projected on the horizontal), is put at ``head_in_base`` (3,) looking
    along the base's +x."""
    fwd = T_world_device0[:3, :3] @ np.asarray(device_forward, float)
    yaw_head = float(np.arctan2(fwd[1], fwd[0]))
    return yaw_about_pivot(-yaw_head, T_world_device0[:3, 3], head_in_base)
