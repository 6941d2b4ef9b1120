"""Training loop for PointPolicy: deterministic under a seed (CPU), resumable from checkpoints.

Samples are dicts from a torch Dataset (positions in the robot base frame, metres):
``obs_objects`` (To, N, 3), ``obs_mask`` (N,) bool, ``obs_fingertips`` (To, 5, 3),
``target_fingertips`` (Tp, 5, 3). Augmentation is the dataset's business; if the training set
has ``set_epoch(epoch)`` it is called before every epoch (and before fitting the normaliser).

Determinism: the model is initialised after ``torch.manual_seed(seed)``; each epoch's sample
order comes from its own generator seeded from (seed, epoch) and the global RNG (dropout,
object-token subsets) is reseeded from (seed, epoch) at the epoch start. A checkpoint stores
the position inside the epoch and the RNG state, so a run killed anywhere and restarted ends
with the same weights as an uninterrupted one. The caller's global RNG state is left as found.

Checkpoint files in ``checkpoint_dir``: ``train-state-<n>.safetensors`` (weights, normaliser,
optimizer tensors, RNG state) and ``train-state.json`` (epoch, step, history, optimizer
scalars, config hash, the tensor file's sha256), written last, atomically: it is the commit.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import torch
from safetensors.torch import load_file, save_file

from aina_pipe.policy.model import Normalizer, PointPolicy, PolicyPreset, resolve_device

SAMPLE_KEYS = ("obs_objects", "obs_mask", "obs_fingertips", "target_fingertips")
STATE_JSON = "train-state.json"
CHECKPOINT_FORMAT = 1

ProgressCallback = Callable[[int, int, dict], None]


@dataclass
class TrainResult:
    """Final weights (CPU tensors, the model's state dict), the normaliser's state (per-axis
    mean/std, metres) and one history row per epoch: epoch (1-based), train_loss and val_loss
    (MSE in normalised units), val_ade_cm, val_fde_cm, epoch_s."""

    weights: dict[str, torch.Tensor]
    normalizer_state: dict[str, torch.Tensor]
    history: list[dict]
    preset: PolicyPreset
    config_hash: str
    resumed_at_epoch: float | None


def model_inputs(batch: dict, normalizer: Normalizer, device: torch.device) -> tuple[torch.Tensor, ...]:
    """A collated batch → normalised (objects, mask, fingertips) on ``device``."""
    objects = normalizer.normalize(batch["obs_objects"].to(device, torch.float32))
    fingertips = normalizer.normalize(batch["obs_fingertips"].to(device, torch.float32))
    return objects, batch["obs_mask"].to(device, torch.bool), fingertips


def fingertip_loss(pred_n: torch.Tensor, target_n: torch.Tensor, shape_weight: float = 0.0) -> torch.Tensor:
    """MSE of (B, Tp, 5, 3) normalised fingertips, plus ``shape_weight`` times the MSE of each
    fingertip relative to the five's centroid: the hand's shape (the grasp's aperture), a few cm
    of trajectories that move tens of cm, which the plain MSE barely weighs."""
    loss = torch.nn.functional.mse_loss(pred_n, target_n)
    if shape_weight > 0:
        loss = loss + shape_weight * torch.nn.functional.mse_loss(pred_n - pred_n.mean(dim=2, keepdim=True),
                                                                  target_n - target_n.mean(dim=2, keepdim=True))
    return loss


@torch.no_grad()
def evaluate(model: PointPolicy, normalizer: Normalizer, dataset, *, batch_size: int = 64,
             device: torch.device | str = "cpu") -> dict[str, float]:
    """val_loss (MSE, normalised), val_ade_cm and val_fde_cm of the model over ``dataset``."""
    device = torch.device(device)
    if dataset is None or len(dataset) == 0:
        return {"val_loss": math.nan, "val_ade_cm": math.nan, "val_fde_cm": math.nan}
    was_training = model.training
    model.eval()
    sq_sum = ade_sum = fde_sum = 0.0
    windows = 0
    for batch in torch.utils.data.DataLoader(dataset, batch_size=batch_size, num_workers=0):
        pred_n = model(*model_inputs(batch, normalizer, device))
        target = batch["target_fingertips"].to(device, torch.float32)
        sq_sum += ((pred_n - normalizer.normalize(target)) ** 2).mean(dim=(1, 2, 3)).sum().item()
        error_cm = 100.0 * (normalizer.denormalize(pred_n) - target).norm(dim=-1)     # (B, Tp, 5)
        ade_sum += error_cm.mean(dim=(1, 2)).sum().item()
        fde_sum += error_cm[:, -1].mean(dim=1).sum().item()
        windows += target.shape[0]
    model.train(was_training)
    return {"val_loss": sq_sum / windows, "val_ade_cm": ade_sum / windows, "val_fde_cm": fde_sum / windows}


def train_policy(train_ds, val_ds, *, preset: PolicyPreset, seed: int, checkpoint_dir: Path,
                 max_epochs: int | None = None, progress: ProgressCallback | None = None,
                 checkpoint_every_s: float = 30.0, device: str = "auto",
                 data_fingerprint: str = "") -> TrainResult:
    """Train (or resume training) a PointPolicy for ``max_epochs`` (default
    ``preset.epochs_for(len(train_ds))``: its ``steps`` in whole epochs, or ``preset.epochs``).

    A checkpoint is written whenever ``checkpoint_every_s`` have passed since the last one
    (checked after every step and every epoch; 0 = after every step) and after the last epoch.
    An existing checkpoint is resumed if its config hash (preset, seed, split sizes, sample
    shapes, ``data_fingerprint`` — pass the upstream cache key) matches; otherwise training
    starts afresh with a warning. With a constant learning rate the training length (epochs,
    steps) is not part of the hash and a finished run can be extended; with a schedule
    (:func:`learning_rate`) it is. ``progress(epoch, n_epochs, metrics)`` is
    called after every epoch (and once on resume) with that epoch's history row."""
    device = resolve_device(device)
    if len(train_ds) == 0:
        raise ValueError("the training set is empty")
    n_epochs = preset.epochs_for(len(train_ds)) if max_epochs is None else int(max_epochs)
    checkpoint_dir = Path(checkpoint_dir)
    checkpoint_dir.mkdir(parents=True, exist_ok=True)
    config = _config_record(train_ds, val_ds, preset, seed, data_fingerprint, n_epochs)
    total_steps = n_epochs * _steps_per_epoch(train_ds, preset)
    config_hash = hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()

    with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
        torch.manual_seed(seed)
        model = PointPolicy(preset).to(device)
        optimizer = torch.optim.AdamW(model.parameters(), lr=preset.lr, weight_decay=preset.weight_decay)
        checkpoint = _load_checkpoint(checkpoint_dir, config, config_hash, n_epochs)
        if checkpoint is not None:
            model.load_state_dict(checkpoint["model"])
            _load_optimizer_state(optimizer, checkpoint["optimizer"], checkpoint["optimizer_groups"])
            normalizer = Normalizer.from_state(checkpoint["normalizer"])
            position = checkpoint["position"]
            history = checkpoint["history"]
            resumed_at = position["epoch"] + position["step"] / _steps_per_epoch(train_ds, preset)
            if position["step"] == 0 and history and progress is not None:
                progress(position["epoch"], n_epochs, history[-1])
        else:
            if hasattr(train_ds, "set_epoch"):
                train_ds.set_epoch(0)
            normalizer = Normalizer.fit(train_ds)
            position = {"epoch": 0, "step": 0, "loss_sum": 0.0, "windows": 0}
            history, resumed_at = [], None

        saver = _CheckpointWriter(checkpoint_dir, config_hash, config)
        last_save = time.monotonic()
        for epoch in range(position["epoch"], n_epochs):
            started = time.monotonic()
            if hasattr(train_ds, "set_epoch"):
                train_ds.set_epoch(epoch)
            order = torch.randperm(len(train_ds), generator=_generator(seed, epoch, "order"))
            if position["step"] == 0:
                torch.manual_seed(_derived_seed(seed, epoch, "global"))
            else:
                _set_rng_state(checkpoint["rng"], device)
            # the loader's own generator: starting an iterator then draws nothing from the global RNG
            loader = torch.utils.data.DataLoader(
                train_ds, batch_size=preset.batch_size, num_workers=0,
                sampler=order[position["step"] * preset.batch_size:].tolist(),
                generator=_generator(seed, epoch, "loader"))
            model.train()
            for batch in loader:
                pred_n = model(*model_inputs(batch, normalizer, device))
                target_n = normalizer.normalize(batch["target_fingertips"].to(device, torch.float32))
                loss = fingertip_loss(pred_n, target_n, preset.shape_loss_weight)
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"training loss is {loss.item()} at epoch {epoch + 1}, "
                                             f"step {position['step'] + 1}")
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                for group in optimizer.param_groups:
                    group["lr"] = learning_rate(preset, epoch * _steps_per_epoch(train_ds, preset) + position["step"],
                                                total_steps)
                optimizer.step()
                position["step"] += 1
                position["loss_sum"] += loss.item() * target_n.shape[0]
                position["windows"] += target_n.shape[0]
                if time.monotonic() - last_save >= checkpoint_every_s:
                    saver.save(model, optimizer, normalizer, position, history, device)
                    last_save = time.monotonic()
            metrics = {"epoch": epoch + 1, "train_loss": position["loss_sum"] / position["windows"],
                       **evaluate(model, normalizer, val_ds, batch_size=preset.batch_size, device=device),
                       "epoch_s": time.monotonic() - started}
            history.append(metrics)
            position = {"epoch": epoch + 1, "step": 0, "loss_sum": 0.0, "windows": 0}
            if time.monotonic() - last_save >= checkpoint_every_s or epoch + 1 == n_epochs:
                saver.save(model, optimizer, normalizer, position, history, device)
                last_save = time.monotonic()
            if progress is not None:
                progress(epoch + 1, n_epochs, metrics)

    return TrainResult(weights={k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
                       normalizer_state=normalizer.state(), history=history, preset=preset,
                       config_hash=config_hash, resumed_at_epoch=resumed_at)


def _steps_per_epoch(dataset, preset: PolicyPreset) -> int:
    return math.ceil(len(dataset) / preset.batch_size)


def _derived_seed(seed: int, epoch: int, stream: str) -> int:
    digest = hashlib.sha256(f"{seed}:{epoch}:{stream}".encode()).digest()
    return int.from_bytes(digest[:8], "little") & ((1 << 63) - 1)


def _generator(seed: int, epoch: int, stream: str) -> torch.Generator:
    return torch.Generator().manual_seed(_derived_seed(seed, epoch, stream))


def learning_rate(preset: PolicyPreset, step: int, total_steps: int) -> float:
    """The learning rate of optimizer step ``step`` (0-based) of ``total_steps``: ``preset.lr``
    throughout (``lr_schedule="constant"``) or decayed to 0 along half a cosine (``"cosine"``)."""
    if preset.lr_schedule == "constant":
        return preset.lr
    return 0.5 * preset.lr * (1.0 + math.cos(math.pi * min(step, total_steps) / max(total_steps, 1)))


def _config_record(train_ds, val_ds, preset: PolicyPreset, seed: int, data_fingerprint: str,
                   n_epochs: int) -> dict:
    """What a checkpoint must match to be resumed; the training length enters only when the
    learning rate depends on it (a constant-rate run can be extended)."""
    sample = train_ds[0]
    missing = [k for k in SAMPLE_KEYS if k not in sample]
    if missing:
        raise KeyError(f"training samples lack {missing}; expected keys {list(SAMPLE_KEYS)}")
    shapes = {k: list(torch.as_tensor(sample[k]).shape) for k in SAMPLE_KEYS}
    expected = {"obs_fingertips": [preset.obs_frames, 5, 3], "target_fingertips": [preset.pred_frames, 5, 3]}
    for key, shape in expected.items():
        if shapes[key] != shape:
            raise ValueError(f"{key} has shape {shapes[key]}, the preset {preset.name!r} expects {shape}")
    trajectory_fields = {k: v for k, v in dataclasses.asdict(preset).items() if k not in ("epochs", "steps")}
    record = {"format": CHECKPOINT_FORMAT, "preset": trajectory_fields, "seed": seed,
              "train_windows": len(train_ds), "val_windows": 0 if val_ds is None else len(val_ds),
              "sample_shapes": shapes, "data_fingerprint": data_fingerprint}
    if preset.lr_schedule != "constant":
        record["schedule_epochs"] = int(n_epochs)
    return record


def _rng_tensors(device: torch.device) -> dict[str, torch.Tensor]:
    tensors = {"rng.cpu": torch.get_rng_state()}
    if device.type == "cuda":
        tensors["rng.cuda"] = torch.cuda.get_rng_state(device)
    return tensors


def _set_rng_state(rng: dict[str, torch.Tensor], device: torch.device) -> None:
    torch.set_rng_state(rng["rng.cpu"])
    if device.type == "cuda" and "rng.cuda" in rng:
        torch.cuda.set_rng_state(rng["rng.cuda"], device)


def _json_safe(value):
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, torch.Tensor):
        return value.item()
    return value


def _load_optimizer_state(optimizer: torch.optim.Optimizer, entries: dict, groups: list[dict]) -> None:
    """Rebuild an optimizer state dict from flat entries ``<param index>.<name>`` (tensors and
    scalars) and JSON groups (tuple-valued settings such as betas are restored as tuples)."""
    template = optimizer.state_dict()["param_groups"]
    restored_groups = [{k: tuple(v) if isinstance(t.get(k), tuple) else v for k, v in g.items()}
                       for g, t in zip(groups, template)]
    state: dict[int, dict] = {}
    for name, value in entries.items():
        index, key = name.split(".", 1)
        state.setdefault(int(index), {})[key] = value
    optimizer.load_state_dict({"state": state, "param_groups": restored_groups})


class _CheckpointWriter:
    """Writes the tensor file, then the JSON that names it (atomic rename), then removes older
    tensor files. Assumes one training process per directory: it starts by deleting the
    temporary files a killed run left behind."""

    def __init__(self, directory: Path, config_hash: str, config: dict):
        self.directory, self.config_hash, self.config = directory, config_hash, config
        self.counter = _next_counter(directory)
        for leftover in directory.glob(".train-state*.tmp"):
            leftover.unlink(missing_ok=True)

    def save(self, model: PointPolicy, optimizer: torch.optim.Optimizer, normalizer: Normalizer,
             position: dict, history: list[dict], device: torch.device) -> None:
        tensors = {f"model.{k}": v.detach() for k, v in model.state_dict().items()}
        tensors.update({f"normalizer.{k}": v for k, v in normalizer.state().items()})
        optimizer_state = optimizer.state_dict()
        scalars: dict[str, float] = {}
        for index, entries in optimizer_state["state"].items():
            for key, value in entries.items():
                if isinstance(value, torch.Tensor):
                    tensors[f"optimizer.{index}.{key}"] = value
                else:
                    scalars[f"{index}.{key}"] = value
        tensors.update(_rng_tensors(device))
        tensors = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
        self.counter += 1
        name = f"train-state-{self.counter:06d}.safetensors"
        _atomic_write(self.directory / name, lambda tmp: save_file(tensors, str(tmp)))
        record = {"config_hash": self.config_hash, "config": self.config, "tensors": name,
                  "tensors_sha256": _sha256(self.directory / name), "position": position,
                  "history": history, "optimizer_scalars": scalars,
                  "optimizer_groups": [{k: _json_safe(v) for k, v in g.items()}
                                       for g in optimizer_state["param_groups"]]}
        _atomic_write(self.directory / STATE_JSON,
                      lambda tmp: tmp.write_text(json.dumps(record, indent=1)))
        for old in self.directory.glob("train-state-*.safetensors"):
            if old.name != name:
                old.unlink(missing_ok=True)


def _load_checkpoint(directory: Path, config: dict, config_hash: str, n_epochs: int) -> dict | None:
    """The committed checkpoint as tensors + records, or None (with a warning when one exists
    but cannot be used)."""
    path = directory / STATE_JSON
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        warnings.warn(f"unreadable training checkpoint {path} ({exc}); starting afresh", RuntimeWarning)
        return None
    if record.get("config_hash") != config_hash:
        stored = record.get("config", {})
        changed = sorted(f"preset.{k}" for k in config["preset"] if stored.get("preset", {}).get(k) != config["preset"][k])
        changed += sorted(k for k in config if k != "preset" and stored.get(k) != config[k])
        warnings.warn(f"training checkpoint {path} was made with another configuration (changed: "
                      f"{', '.join(changed) or 'unknown'}); starting afresh", RuntimeWarning)
        return None
    if record["position"]["epoch"] > n_epochs:
        warnings.warn(f"training checkpoint {path} is at epoch {record['position']['epoch']}, past the "
                      f"{n_epochs} requested; starting afresh", RuntimeWarning)
        return None
    tensor_path = directory / record["tensors"]
    if not tensor_path.exists() or _sha256(tensor_path) != record["tensors_sha256"]:
        warnings.warn(f"training checkpoint tensors {tensor_path} are missing or corrupt; starting afresh",
                      RuntimeWarning)
        return None
    tensors = load_file(str(tensor_path))
    optimizer = {k.split(".", 1)[1]: v for k, v in tensors.items() if k.startswith("optimizer.")}
    for key, value in record["optimizer_scalars"].items():
        optimizer[key] = value
    return {"model": {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")},
            "normalizer": {k[len("normalizer."):]: v for k, v in tensors.items() if k.startswith("normalizer.")},
            "optimizer": optimizer, "optimizer_groups": record["optimizer_groups"],
            "rng": {k: v for k, v in tensors.items() if k.startswith("rng.")},
            "position": record["position"], "history": record["history"]}


def _next_counter(directory: Path) -> int:
    counters = [int(p.stem.rsplit("-", 1)[1]) for p in directory.glob("train-state-*.safetensors")
                if p.stem.rsplit("-", 1)[1].isdigit()]
    return max(counters, default=0)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(tmp)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)
