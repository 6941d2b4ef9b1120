"""The paper's augmentation of a training window: one similarity transform — yaw about gravity,
uniform scale, translation — applied identically to the observed object points, the observed
fingertips and the target fingertips about one pivot (the centroid of the last observed frame's
object points), then noise on the observed fingertips only.

AINA's code scales only the inputs and rotates inputs and targets about different centroids;
here both share the one transform. Deterministic: the draw for window ``i`` in epoch ``e`` comes
from ``default_rng([seed, e, i])``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from aina_pipe.params.augment import AugmentParams


_AUG = AugmentParams.defaults()  # the augment stage's parameters: the defaults here


@dataclass(frozen=True)
class AugmentationSpec:
    """The augmentation's ranges (the augment stage's parameters, documented in aina_pipe.params.augment)."""

    translate_m: tuple = tuple(_AUG["translate_m"])  # U(-a, a) per axis, m
    scale: tuple = tuple(_AUG["scale"])              # U(lo, hi)
    yaw_deg: float = _AUG["yaw_deg"]                 # U(-a, a) about gravity (z)
    fingertip_noise_m: float = _AUG["fingertip_noise_m"]  # U(-a, a) per coordinate, observed fingertips only

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "AugmentationSpec":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@dataclass(frozen=True)
class Draw:
    yaw: float
    scale: float
    translation: np.ndarray  # (3,)
    noise: np.ndarray        # (To, 5, 3)


def draw(spec: AugmentationSpec, seed: int, epoch: int, index: int, obs_frames: int) -> Draw:
    rng = np.random.default_rng([int(seed), int(epoch), int(index)])
    t = rng.uniform(-1.0, 1.0, 3) * np.asarray(spec.translate_m, float)
    s = rng.uniform(*spec.scale)
    yaw = np.radians(rng.uniform(-spec.yaw_deg, spec.yaw_deg))
    noise = rng.uniform(-1.0, 1.0, (obs_frames, 5, 3)) * spec.fingertip_noise_m
    return Draw(float(yaw), float(s), t, noise)


def similarity(d: Draw, pivot: np.ndarray) -> np.ndarray:
    """4x4 T: p -> s R_z (p - pivot) + pivot + t."""
    c, s_ = np.cos(d.yaw), np.sin(d.yaw)
    A = d.scale * np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = A
    T[:3, 3] = pivot - A @ pivot + d.translation
    return T


def augment_window(obs_objects, obs_mask, obs_fingertips, target_fingertips, d: Draw):
    """The window transformed by ``d`` (arrays as in a sample; returns new float32 arrays)."""
    last = obs_objects[-1][obs_mask]
    pivot = last.mean(axis=0) if len(last) else obs_fingertips[-1].mean(axis=0)
    T = similarity(d, pivot.astype(np.float64))
    A, b = T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32)
    o = obs_objects @ A.T + b
    o[:, ~obs_mask] = 0.0
    f = obs_fingertips @ A.T + b + d.noise.astype(np.float32)
    y = target_fingertips @ A.T + b
    return o.astype(np.float32), f.astype(np.float32), y.astype(np.float32)
