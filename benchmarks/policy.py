"""Policy figures:

- parameter counts and training throughput (samples/s, data loading included, N = 500
  synthetic windows) of the "cpu" and "paper" presets with 2 CPU threads, and of the cpu
  preset with 1 thread (on a busy machine 1 thread is much faster than 2), with its
  farthest-point object tokens and with a uniform subset;
- on a synthetic reaching task whose future depends on the object's position
  (aina_pipe.policy.synthetic.ReachDataset), the val ADE/FDE (cm) of the cpu-preset model
  against the same model without object tokens, constant velocity and holding still
  (trained with 1 thread).

The machine is shared: the 1-minute load average is recorded with the figures; compare
ratios rather than absolute numbers.

Standalone: ``.venv/bin/python benchmarks/policy.py`` prints JSON (a few minutes).
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _throughput(preset, batch_size: int, timed_steps: int) -> dict:
    import torch

    from aina_pipe.policy.model import PointPolicy, parameter_count
    from aina_pipe.policy.synthetic import ReachDataset

    loader = torch.utils.data.DataLoader(ReachDataset(batch_size * (timed_steps + 1), n_points=500),
                                         batch_size=batch_size)
    torch.manual_seed(0)
    model = PointPolicy(preset).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=preset.lr, weight_decay=preset.weight_decay)
    started = None
    for step, batch in enumerate(loader):                     # step 0 is a warm-up; data loading is timed
        if step == 1:
            started = time.perf_counter()
        pred = model(batch["obs_objects"], batch["obs_mask"], batch["obs_fingertips"])
        loss = torch.nn.functional.mse_loss(pred, batch["target_fingertips"])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    seconds = time.perf_counter() - started
    return {"parameters": parameter_count(model), "train_samples_per_s": batch_size * timed_steps / seconds,
            "batch_size": batch_size, "timed_steps": timed_steps}


def _stack(dataset, key: str) -> np.ndarray:
    return np.stack([dataset[i][key].numpy() for i in range(len(dataset))])


def bench_reach(train_windows: int, val_windows: int, epochs: int, workdir: Path) -> dict:
    from aina_pipe.policy.baselines import ade_fde_cm, constant_velocity
    from aina_pipe.policy.model import get_preset
    from aina_pipe.policy.synthetic import ReachDataset
    from aina_pipe.policy.training import train_policy

    train, val = ReachDataset(train_windows, seed=1), ReachDataset(val_windows, seed=2)
    obs, target = _stack(val, "obs_fingertips"), _stack(val, "target_fingertips")
    out = {"train_windows": train_windows, "val_windows": val_windows, "epochs": epochs, "n_points": 500}
    for label, value in (("constant_velocity", constant_velocity(obs, target.shape[1])),
                         ("hold_last_position", np.repeat(obs[:, -1:], target.shape[1], axis=1))):
        ade, fde = ade_fde_cm(value, target)
        out[label] = {"val_ade_cm": ade, "val_fde_cm": fde}
    for label, preset in (("model", get_preset("cpu")), ("model_no_objects", get_preset("cpu", use_objects=False))):
        started = time.perf_counter()
        result = train_policy(train, val, preset=preset, seed=0, checkpoint_dir=workdir / label,
                              max_epochs=epochs, checkpoint_every_s=float("inf"), device="cpu")
        last = result.history[-1]
        out[label] = {"val_ade_cm": last["val_ade_cm"], "val_fde_cm": last["val_fde_cm"],
                      "val_ade_cm_per_epoch": [round(h["val_ade_cm"], 2) for h in result.history],
                      "train_seconds": time.perf_counter() - started}
    return out


def bench_policy(train_windows: int = 1500, val_windows: int = 400, epochs: int = 6) -> dict:
    import torch

    from aina_pipe.policy.model import get_preset

    sys.path.insert(0, str(REPO))
    torch.set_num_threads(2)
    out = {"torch": torch.__version__, "threads": torch.get_num_threads(), "load_average_1min_start": os.getloadavg()[0]}
    cpu = get_preset("cpu")
    out["presets"] = {"cpu": {**dataclasses.asdict(cpu), **_throughput(cpu, cpu.batch_size, timed_steps=5)},
                      "paper": {**dataclasses.asdict(get_preset("paper")),
                                **_throughput(get_preset("paper"), batch_size=8, timed_steps=2)}}
    for preset in out["presets"].values():
        preset["seconds_per_epoch_5000_windows"] = 5000 / preset["train_samples_per_s"]
    torch.set_num_threads(1)                        # when the cores are busy, 1 thread beats 2
    out["presets"]["cpu"]["train_samples_per_s_1_thread"] = _throughput(cpu, cpu.batch_size, 5)["train_samples_per_s"]
    # the farthest-point token subset against a uniform one, measured in the same run
    uniform = dataclasses.replace(cpu, object_sampling="random")
    out["presets"]["cpu"]["train_samples_per_s_1_thread_random_tokens"] = _throughput(
        uniform, cpu.batch_size, 5)["train_samples_per_s"]
    with tempfile.TemporaryDirectory() as tmp:
        out["reach_task"] = {"threads": 1, **bench_reach(train_windows, val_windows, epochs, Path(tmp))}
    out["load_average_1min_end"] = os.getloadavg()[0]
    return out


if __name__ == "__main__":
    print(json.dumps(bench_policy(), indent=1))
