"""An aligned in-the-wild demo's objects as the robot's cameras see them.

The glasses see an object from the person's side, the robot's table cameras from theirs: on the
toaster the two clouds' centroids sit 5-9 cm apart although the alignment puts the objects within
1.5 cm of each other (measured on the press point).  A policy trained on the glasses' view and
run on the cameras' aims that far off.  Aligned, the wild demo's anchor object stands where the
in-scene demo's does, so the in-scene cameras' cloud of it is a view of the wild demo's object
from the robot's side; :func:`scene_view` moves that cloud through the wild demo: each scene
point follows the median displacement of its ``neighbours`` nearest wild points of the same
prompt since the wild demo's first frame (the lever goes down with the lever's points, a drawer
slides out with the drawer's, the static body stays; the median outvotes a lost track).  A
prompt other than the anchor (the toy, which lies elsewhere in every demo) is first moved by the
offset between the two clouds' centroids.

Frames: one frame for every argument (the robot base frame in the augment stage), metres.
"""
from __future__ import annotations

import numpy as np


def filled_tracks(points, visible) -> np.ndarray:
    """(T, M, 3) point positions with every gap held: a point's position before its first
    sighting is the first-seen one, while unseen its last; points never seen stay NaN."""
    P = np.array(points, np.float64)
    known = np.asarray(visible, bool) & np.isfinite(P).all(axis=2)
    for j in np.flatnonzero(known.any(axis=0)):
        idx = np.flatnonzero(known[:, j])
        hold = idx[np.clip(np.searchsorted(idx, np.arange(len(P)), side="right") - 1, 0, None)]
        P[:, j] = P[hold, j]
    P[:, ~known.any(axis=0)] = np.nan
    return P


def scene_view(scene_points, scene_prompt, wild_points, wild_visible, wild_prompt, *,
               anchor_prompt: int = 0, neighbours: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """``(points (T, S, 3), prompt (S,))``: the in-scene cameras' object points ``scene_points``
    (S, 3) with ``scene_prompt`` (S,) moved through the wild demo's tracks ``wild_points``
    (T, M, 3) / ``wild_visible`` (T, M) / ``wild_prompt`` (M,) (see the module docstring).
    Scene points of a prompt the wild demo never sees are dropped."""
    from scipy.spatial import cKDTree

    S = np.asarray(scene_points, np.float64).reshape(-1, 3)
    sp, wp = np.asarray(scene_prompt), np.asarray(wild_prompt)
    W = filled_tracks(wild_points, wild_visible)
    seen = np.isfinite(W[0]).all(axis=1)
    out, prompts = [], []
    for k in np.unique(sp):
        mine, theirs = S[sp == k], np.flatnonzero(seen & (wp == k))
        if not len(theirs) or not len(mine):
            continue
        start = W[0, theirs]
        if k != anchor_prompt:
            mine = mine + (start.mean(axis=0) - mine.mean(axis=0))
        _, nearest = cKDTree(start).query(mine, k=min(int(neighbours), len(theirs)))
        nearest = nearest.reshape(len(mine), -1)                         # (S_k, K)
        moved = np.median(W[:, theirs[nearest]] - start[nearest][None], axis=2)  # (T, S_k, 3)
        out.append(mine[None] + moved)
        prompts.append(np.full(len(mine), k, np.int16))
    if not out:
        raise ValueError("the wild demo never sees a prompt the in-scene demo's cloud has")
    return np.concatenate(out, axis=1), np.concatenate(prompts)
