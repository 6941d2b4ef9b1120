"""The windows of a cached `augment` entry as a torch Dataset.

Each sample is a dict of tensors: ``obs_objects`` (To, N, 3), ``obs_mask`` (N,) bool,
``obs_fingertips`` (To, 5, 3), ``target_fingertips`` (Tp, 5, 3) (robot base frame, m), and
``episode`` / ``t`` (which recording and frame). The training split is augmented (the paper's
transform, :mod:`aina_pipe.dataset.augment`), deterministically per (seed, epoch, window): call
``set_epoch`` each epoch. Validation windows are never augmented.
"""
from __future__ import annotations

import numpy as np

from aina_pipe.dataset.augment import AugmentationSpec, augment_window, draw
from aina_pipe.dataset.windows import window_frames, window_index

SPLITS = {"train": 0, "val": 1}


class WindowArrays:
    """The windows of one split, as numpy (no torch needed)."""

    def __init__(self, entry, split: str = "train", *, augment: bool | None = None):
        if split not in SPLITS:
            raise ValueError(f"split must be one of {sorted(SPLITS)}, got {split!r}")
        a = entry.attrs
        self.split = split
        self.obs_frames, self.pred_frames = int(a["obs_frames"]), int(a["pred_frames"])
        self.spec = AugmentationSpec.from_dict(a["augmentation"])
        self.seed = int(a["seed"])
        self.augment = (split == "train") if augment is None else bool(augment)
        keep = np.flatnonzero(np.asarray(entry["episode_split"]) == SPLITS[split])
        start, length = np.asarray(entry["episode_start"]), np.asarray(entry["episode_length"])
        self.recordings = [a["recordings"][e] for e in keep]
        objects, tips = entry["objects"], entry["fingertips"]
        self.episodes = [(np.asarray(objects[start[e]:start[e] + length[e]]),
                          np.asarray(entry["object_mask"][e]),
                          np.asarray(tips[start[e]:start[e] + length[e]])) for e in keep]
        self.index = window_index([len(ep[0]) for ep in self.episodes])
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.index)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def window(self, i: int) -> dict:
        e, t = self.index[i]
        O, mask, F = self.episodes[e]
        obs, tgt = window_frames(int(t), len(O), self.obs_frames, self.pred_frames)
        o, f, y = O[obs], F[obs], F[tgt]
        if self.augment:
            o, f, y = augment_window(o, mask, f, y, draw(self.spec, self.seed, self.epoch, i, self.obs_frames))
        return {"obs_objects": o, "obs_mask": mask, "obs_fingertips": f, "target_fingertips": y,
                "episode": int(e), "t": int(t)}


def as_torch_dataset(arrays: WindowArrays):
    """Wrap :class:`WindowArrays` as a ``torch.utils.data.Dataset`` (imports torch)."""
    import torch
    from torch.utils.data import Dataset

    class WindowDataset(Dataset):
        def __init__(self, arrays: WindowArrays):
            self.arrays = arrays
            self.recordings = arrays.recordings

        def __len__(self) -> int:
            return len(self.arrays)

        def set_epoch(self, epoch: int) -> None:
            self.arrays.set_epoch(epoch)

        def __getitem__(self, i: int) -> dict:
            w = self.arrays.window(int(i))
            return {k: torch.from_numpy(np.ascontiguousarray(v)) if isinstance(v, np.ndarray) else v
                    for k, v in w.items()}

    return WindowDataset(arrays)
