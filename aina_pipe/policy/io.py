"""Policy files without pickle: one safetensors file holding the model weights (``model.*``),
the normaliser (``normalizer.mean`` / ``normalizer.std``, metres, robot base frame) and, in
its metadata, the preset as JSON. ``FingertipPolicy`` predicts in metres from such a file."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from aina_pipe.policy.model import Normalizer, PointPolicy, PolicyPreset, resolve_device

POLICY_FORMAT = "aina-pipe/point-policy/1"


class PolicyFileError(ValueError):
    """A policy file that is not one, or does not match the expected preset / architecture."""


def save_policy(path: Path, weights: dict[str, torch.Tensor], normalizer_state: dict[str, torch.Tensor],
                preset: PolicyPreset, *, metadata: dict | None = None) -> Path:
    """Write weights + normaliser + preset (+ JSON-serialisable ``metadata``) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in weights.items()}
    tensors.update({f"normalizer.{k}": v.detach().cpu().contiguous() for k, v in normalizer_state.items()})
    header = {"format": POLICY_FORMAT, "preset": preset.to_json(), "metadata": json.dumps(metadata or {})}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    save_file(tensors, str(tmp), metadata=header)
    os.replace(tmp, path)
    return path


def read_policy_header(path: Path) -> tuple[PolicyPreset, dict]:
    """The stored preset and metadata, without reading the tensors."""
    try:
        with safe_open(str(path), framework="pt") as f:
            header = f.metadata() or {}
    except Exception as exc:  # safetensors raises its own error types for non-safetensors files
        raise PolicyFileError(f"{path} is not a safetensors policy file: {exc}") from exc
    if header.get("format") != POLICY_FORMAT:
        raise PolicyFileError(f"{path} has format {header.get('format')!r}, expected {POLICY_FORMAT!r}")
    try:
        preset = PolicyPreset.from_json(header["preset"])
    except (KeyError, TypeError, ValueError) as exc:
        raise PolicyFileError(f"{path} holds a preset this code cannot read: {exc}") from exc
    return preset, json.loads(header.get("metadata", "{}"))


def load_policy(path: Path, expected_preset: PolicyPreset | None = None,
                device: str = "cpu") -> tuple[PointPolicy, Normalizer, PolicyPreset, dict]:
    """(model in eval mode, normaliser, preset, metadata). With ``expected_preset``, every field
    must match the stored preset, else PolicyFileError names the differing fields."""
    path = Path(path)
    preset, metadata = read_policy_header(path)
    if expected_preset is not None and expected_preset != preset:
        diff = ", ".join(f"{k}: file {a!r} vs expected {b!r}" for k, (a, b) in preset.differences(expected_preset).items())
        raise PolicyFileError(f"policy file {path} was trained with preset {preset.name!r} that differs "
                              f"from the expected {expected_preset.name!r} in {diff}")
    tensors = load_file(str(path))
    weights = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
    model = PointPolicy(preset)
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    stored = {k: tuple(v.shape) for k, v in weights.items()}
    if expected != stored:
        problems = sorted(set(expected) ^ set(stored)) + sorted(
            f"{k} {stored[k]} != {expected[k]}" for k in set(expected) & set(stored) if stored[k] != expected[k])
        raise PolicyFileError(f"policy file {path} does not fit the architecture of its preset "
                              f"{preset.name!r}: {', '.join(map(str, problems[:8]))}")
    model.load_state_dict(weights)
    normalizer = Normalizer.from_state({k[len("normalizer."):]: v for k, v in tensors.items()
                                        if k.startswith("normalizer.")})
    return model.to(resolve_device(device)).eval(), normalizer, preset, metadata


class FingertipPolicy:
    """A trained policy predicting future fingertips in metres (robot base frame)."""

    def __init__(self, model: PointPolicy, normalizer: Normalizer, preset: PolicyPreset, device: str = "auto"):
        self.device = resolve_device(device)
        self.model = model.to(self.device).eval()
        self.normalizer = normalizer
        self.preset = preset

    @classmethod
    def from_file(cls, path: Path, expected_preset: PolicyPreset | None = None, device: str = "auto") -> FingertipPolicy:
        model, normalizer, preset, _ = load_policy(path, expected_preset)
        return cls(model, normalizer, preset, device)

    @torch.no_grad()
    def predict(self, obs_objects, obs_mask, obs_fingertips) -> np.ndarray:
        """obs_objects (To, N, 3) m, obs_mask (N,) bool, obs_fingertips (To, 5, 3) m → the next
        Tp fingertip positions (Tp, 5, 3) float32, metres."""
        objects = torch.as_tensor(np.asarray(obs_objects, dtype=np.float32), device=self.device)[None]
        mask = torch.as_tensor(np.asarray(obs_mask, dtype=bool), device=self.device)[None]
        fingertips = torch.as_tensor(np.asarray(obs_fingertips, dtype=np.float32), device=self.device)[None]
        pred_n = self.model(self.normalizer.normalize(objects), mask, self.normalizer.normalize(fingertips))
        return self.normalizer.denormalize(pred_n)[0].cpu().numpy()

    __call__ = predict          # the policy contract of aina_pipe.evaluation.rollout
