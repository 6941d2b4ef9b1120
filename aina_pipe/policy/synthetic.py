"""Synthetic windows for tests and benchmarks, in the sample format of the training loop
(robot base frame, metres, 10 Hz): a hand drifts in a random direction during the observed
frames, then its fingertips reach for an object whose position varies per window, so the
future depends on where the object is — constant velocity and an object-blind model cannot
know it."""
from __future__ import annotations

import numpy as np
import torch

# fingertip offsets from the hand centre (thumb, index, middle, ring, pinky), metres
FINGERTIP_OFFSETS_M = np.array([[-0.03, -0.04, 0.0], [0.0, -0.05, 0.02], [0.0, -0.01, 0.03],
                                [0.0, 0.02, 0.025], [0.0, 0.045, 0.015]])
DT_S = 0.1


class ReachDataset(torch.utils.data.Dataset):
    """``length`` windows, each generated from (seed, index): an object blob of radius
    ``object_radius_m`` centred in a 0.4 × 0.6 × 0.2 m box, with between ``min_points`` and
    ``n_points`` real points (the rest padding, mask False, coordinates 0); the hand starts
    anywhere in the box, drifts at up to 0.3 m/s for the ``obs_frames`` observed frames, then
    moves on a smoothstep path to 6 cm above the object centre over ``pred_frames`` frames."""

    def __init__(self, length: int, *, seed: int = 0, n_points: int = 500, min_points: int | None = None,
                 obs_frames: int = 10, pred_frames: int = 30, object_radius_m: float = 0.04):
        self.length, self.seed, self.n_points = length, seed, n_points
        self.min_points = n_points if min_points is None else min_points
        self.obs_frames, self.pred_frames, self.object_radius_m = obs_frames, pred_frames, object_radius_m

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        if not 0 <= index < self.length:
            raise IndexError(index)
        rng = np.random.default_rng([self.seed, index])
        low, high = np.array([0.3, -0.3, 0.05]), np.array([0.7, 0.3, 0.25])
        centre = rng.uniform(low, high)
        n_real = int(rng.integers(self.min_points, self.n_points + 1))
        directions = rng.standard_normal((n_real, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        blob = centre + directions * self.object_radius_m * rng.uniform(0.5, 1.0, (n_real, 1))
        objects = np.zeros((self.obs_frames, self.n_points, 3))
        objects[:, :n_real] = blob + rng.normal(0.0, 0.001, (self.obs_frames, n_real, 3))
        mask = np.zeros(self.n_points, bool)
        mask[:n_real] = True

        hand_last = rng.uniform(low, high) + np.array([0.0, 0.0, 0.1])
        velocity = rng.standard_normal(3)
        velocity *= rng.uniform(0.0, 0.3) / np.linalg.norm(velocity)
        back = np.arange(self.obs_frames - 1, -1, -1)[:, None] * DT_S
        observed = hand_last - back * velocity                                      # (To, 3)
        goal = centre + np.array([0.0, 0.0, 0.06])
        u = np.arange(1, self.pred_frames + 1)[:, None] / self.pred_frames
        future = hand_last + (goal - hand_last) * (3 * u**2 - 2 * u**3)            # (Tp, 3)
        as_tensor = lambda a: torch.as_tensor(a, dtype=torch.float32)
        return {"obs_objects": as_tensor(objects), "obs_mask": torch.as_tensor(mask),
                "obs_fingertips": as_tensor(observed[:, None] + FINGERTIP_OFFSETS_M),
                "target_fingertips": as_tensor(future[:, None] + FINGERTIP_OFFSETS_M)}
