"""Neural backends as adapters over local weights: nothing is ever downloaded.

Each adapter checks what it needs (the weights file, the model's code checkout, torch) up
front and raises :class:`BackendUnavailable` naming the setting to fix; the classical default
of every stage works without any of them.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


class BackendUnavailable(RuntimeError):
    """A configured neural backend cannot run here (missing weights, code or torch)."""


def require_file(backend: str, setting: str, path: str | None, what: str) -> Path:
    if not path:
        raise BackendUnavailable(f"{backend} needs {what}: set {setting}=/path/to/it (weights are never downloaded; "
                                 f"the classical default backend needs none)")
    p = Path(path).expanduser()
    if not p.exists():
        raise BackendUnavailable(f"{backend}: {setting}={path} does not exist ({what})")
    return p


def require_torch(backend: str):
    try:
        import torch
    except ImportError:
        raise BackendUnavailable(f"{backend} needs torch (pip install torch==2.13.0 in the venv)") from None
    return torch


class FoundationStereoMatcher:
    """FoundationStereo (Wen et al. 2025) on a rectified grey pair, from a local checkpoint.

    weights_path: the checkpoint (e.g. ``pretrained_models/23-51-11/model_best_bfloat16.pth``)
    with its ``cfg.yaml`` beside it; code_path: a checkout of NVlabs/FoundationStereo (its
    ``core`` package). Output: disparity float32 px of the left view, NaN where the match
    would fall outside the right image or beyond ``max_disparity``.
    """

    def __init__(self, weights_path: str | None, code_path: str | None, *, max_disparity: float, iters: int = 32):
        ckpt = require_file("disparity.backend=foundation_stereo", "disparity.weights_path", weights_path,
                            "a FoundationStereo checkpoint (.pth, with cfg.yaml beside it)")
        code = require_file("disparity.backend=foundation_stereo", "disparity.code_path", code_path,
                            "a checkout of the FoundationStereo code (the folder holding core/)")
        cfg_path = ckpt.parent / "cfg.yaml"
        if not cfg_path.exists():
            raise BackendUnavailable(f"disparity.backend=foundation_stereo: {cfg_path} is missing (it ships with the weights)")
        torch = require_torch("disparity.backend=foundation_stereo")
        from omegaconf import OmegaConf

        if str(code) not in sys.path:
            sys.path.insert(0, str(code))
        try:
            from core.foundation_stereo import FoundationStereo
            from core.utils.utils import InputPadder
        except ImportError as exc:
            raise BackendUnavailable(f"disparity.code_path={code_path}: cannot import FoundationStereo ({exc})") from None
        cfg = OmegaConf.load(cfg_path)
        model = FoundationStereo(cfg)
        state = torch.load(ckpt, map_location="cpu", weights_only=True)
        model.load_state_dict(state.get("model", state))
        self._device = "cuda" if torch.cuda.is_available() else "cpu"
        self._model = model.to(self._device).eval()
        self._padder = InputPadder
        self._torch = torch
        self.iters = iters
        self.max_disparity = max_disparity

    def compute(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        torch = self._torch

        def tensor(img):
            rgb = np.repeat(img[..., None], 3, axis=2) if img.ndim == 2 else img
            return torch.as_tensor(rgb, dtype=torch.float32, device=self._device).permute(2, 0, 1)[None]

        l, r = tensor(left), tensor(right)
        padder = self._padder(l.shape, divis_by=32, force_square=False)
        l, r = padder.pad(l, r)
        with torch.no_grad():
            d = self._model.forward(l, r, iters=self.iters, test_mode=True)
        d = padder.unpad(d.float()).squeeze().cpu().numpy().astype(np.float32)
        xs = np.arange(d.shape[1], dtype=np.float32)[None, :]
        d[(xs - d < 0) | (d <= 0) | (d > self.max_disparity)] = np.nan
        return d
