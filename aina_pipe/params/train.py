"""The train stage's parameters (the fingertip policy: vector-neuron point transformer, resumable)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class TrainParams(StageParams):
    stage = "train"

    preset: str = param("cpu", choices=("cpu", "paper"))  # cpu (2 CPU cores, minutes) | paper (N = 500, 4
    # layers, width 512, 2000 epochs: a GPU)
    seed: int = param(0)  # initialisation and batches
    max_epochs: int | None = param(None, ge=1)  # null = the preset's
    device: str = param("auto")  # auto: CUDA when present | cpu | cuda | cuda:N
    preset_overrides: dict = param({})  # any PolicyPreset field, e.g. +train.preset_overrides.lr=3e-4
    checkpoint_every_s: float = param(30.0, gt=0)  # a resumable checkpoint this often
    threads: int = param(1, ge=1)  # torch CPU threads (1 beat 2 by 10x on a loaded 2-core machine; -j runs
    # jobs side by side)
