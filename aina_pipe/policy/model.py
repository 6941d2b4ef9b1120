"""PointPolicy: per-point histories → vector-neuron tokens → transformer → future fingertips.

Frames and units: every position is in the robot base frame, metres, before normalisation.
The network itself works in normalised coordinates (``Normalizer``: per-axis mean/std of the
training split); ``aina_pipe.policy.io.FingertipPolicy`` wraps both for predictions in metres.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import torch
from torch import nn

from aina_pipe.params.augment import AugmentParams as _AUG  # the training set's shape: the defaults here
from aina_pipe.policy.vector_neurons import VNPointEncoder

N_FINGERTIPS = 5


LR_SCHEDULES = ("constant", "cosine")
RESIDUAL_ANCHORS = ("fingertip", "centroid")
OBJECT_SAMPLINGS = ("random", "farthest")


@dataclass(frozen=True)
class PolicyPreset:
    """Model and training hyper-parameters. ``object_tokens``: how many of the real object
    points become tokens; None keeps all N. ``object_sampling``: how that subset is drawn —
    ``"random"`` (uniformly, per sample while training, a fixed-seed subset in eval mode) or
    ``"farthest"`` (farthest-point sampling on the last observed frame, from a random start
    while training and from the point farthest from the centroid in eval mode: the subset covers
    the object's extremes, its edges and corners, in every sample). ``use_objects=False`` is the
    no-objects ablation.
    ``residual``: the head predicts each future fingertip as an offset from the last observed
    one (False: absolute positions, as in the paper).  ``steps``: training length in optimizer
    steps (the epochs follow from the training set's size, :meth:`epochs_for`); None trains
    ``epochs`` epochs.  ``lr_schedule``: ``"constant"`` or ``"cosine"`` (decayed to 0 over the run).
    ``residual_anchor``: what a residual offset starts from — ``"fingertip"`` (each its own last
    observed position) or ``"centroid"`` (the last observed five's centroid: the plan starts at the
    hand and its shape is the network's own, not the observed one moved, so a grasp squeeze the
    controller adds does not compound from plan to plan).  ``shape_loss_weight``: a hand-shape
    term added to the MSE with this weight — the error of each fingertip relative to the five's
    centroid (0: the paper's plain MSE)."""

    name: str
    n_points: int = _AUG.num_points  # the training set's shape (the train stage passes its augment entry's)
    obs_frames: int = _AUG.obs_frames
    pred_frames: int = _AUG.pred_frames
    vn_channels: int = 64
    width: int = 512
    layers: int = 4
    heads: int = 2
    ff_width: int = 2048
    dropout: float = 0.1
    head_hidden: int = 256
    object_tokens: int | None = None
    object_sampling: str = "random"
    use_objects: bool = True
    residual: bool = False
    batch_size: int = 32
    lr: float = 1e-4
    lr_schedule: str = "constant"
    weight_decay: float = 1e-4
    epochs: int = 2000
    steps: int | None = None
    residual_anchor: str = "fingertip"
    shape_loss_weight: float = 0.0

    def __post_init__(self):
        if self.steps is not None and int(self.steps) < 1:
            raise ValueError(f"steps must be >= 1 or None, got {self.steps}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        if self.object_sampling not in OBJECT_SAMPLINGS:
            raise ValueError(f"object_sampling must be one of {OBJECT_SAMPLINGS}, got {self.object_sampling!r}")
        if self.residual_anchor not in RESIDUAL_ANCHORS:
            raise ValueError(f"residual_anchor must be one of {RESIDUAL_ANCHORS}, got {self.residual_anchor!r}")
        if float(self.shape_loss_weight) < 0:
            raise ValueError(f"shape_loss_weight must be >= 0, got {self.shape_loss_weight}")
        if int(self.epochs) < 1 or int(self.batch_size) < 1:
            raise ValueError(f"epochs and batch_size must be >= 1, got {self.epochs}, {self.batch_size}")

    def epochs_for(self, train_windows: int) -> int:
        """Epochs to train on ``train_windows`` windows: ``steps`` optimizer steps rounded up to
        whole epochs, or ``epochs`` when ``steps`` is None."""
        if self.steps is None:
            return int(self.epochs)
        per_epoch = max(1, -(-int(train_windows) // int(self.batch_size)))
        return max(1, -(-int(self.steps) // per_epoch))

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> PolicyPreset:
        return cls(**json.loads(text))

    def differences(self, other: PolicyPreset) -> dict[str, tuple]:
        """Fields whose values differ: {field: (self's, other's)}."""
        a, b = dataclasses.asdict(self), dataclasses.asdict(other)
        return {k: (a[k], b.get(k)) for k in a if a[k] != b.get(k)}


PRESETS: dict[str, PolicyPreset] = {
    "paper": PolicyPreset(name="paper"),
    # Measured (benchmarks/policy.py, N = 500): ~250 training windows/s on one CPU thread;
    # 64 object tokens (69 in all instead of 505) are what makes it fast, since the transformer's
    # cost grows with the token count; drawn by farthest-point sampling, they keep the object's
    # edges, from which a handle the cameras do not see is located (docs/closed-loop.md: the
    # drawer's hook 4 cm short with a random subset).  Its length is counted in optimizer steps,
    # so a 4-demo set trains as long as a 50-demo one; residual outputs, the rate decayed over the
    # run (docs/closed-loop.md: both underfit the press at a constant rate).
    "cpu": PolicyPreset(name="cpu", width=128, layers=2, heads=4, ff_width=256, dropout=0.1,
                        object_tokens=64, object_sampling="farthest", batch_size=64, lr=1e-3, epochs=30,
                        steps=2000, residual=True, lr_schedule="cosine"),
}


def get_preset(name: str, **overrides) -> PolicyPreset:
    """A named preset ("paper", "cpu"), optionally with fields replaced."""
    if name not in PRESETS:
        raise KeyError(f"unknown policy preset {name!r}; known: {sorted(PRESETS)}")
    return dataclasses.replace(PRESETS[name], **overrides)


def resolve_device(device: str = "auto") -> torch.device:
    """"auto" → CUDA if available, else CPU."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


class Normalizer:
    """Per-axis (x, y, z) mean and std of positions in the training split, metres. One shared
    statistic for objects and fingertips, inputs and targets, so that normalising is the same
    affine map for every point and keeps fingertip–object offsets comparable."""

    MIN_STD_M = 1e-3

    def __init__(self, mean: torch.Tensor, std: torch.Tensor):
        self.mean = torch.as_tensor(mean, dtype=torch.float32).reshape(3)
        self.std = torch.as_tensor(std, dtype=torch.float32).reshape(3)

    @classmethod
    def fit(cls, dataset, *, max_windows: int = 2048, batch_size: int = 64) -> Normalizer:
        """Statistics over up to ``max_windows`` evenly spaced windows: real object points
        (``obs_mask``), observed and target fingertips."""
        n = len(dataset)
        if n == 0:
            raise ValueError("cannot fit the normaliser on an empty training set")
        indices = torch.linspace(0, n - 1, min(n, max_windows)).round().long().unique().tolist()
        loader = torch.utils.data.DataLoader(torch.utils.data.Subset(dataset, indices), batch_size=batch_size)
        total = torch.zeros(3, dtype=torch.float64)
        total_sq = torch.zeros(3, dtype=torch.float64)
        count = 0
        for batch in loader:
            mask = batch["obs_mask"].bool()
            objects = batch["obs_objects"].double().movedim(1, 2)[mask]            # (M, To, 3)
            points = torch.cat([objects.reshape(-1, 3),
                                batch["obs_fingertips"].double().reshape(-1, 3),
                                batch["target_fingertips"].double().reshape(-1, 3)])
            total += points.sum(0)
            total_sq += (points * points).sum(0)
            count += points.shape[0]
        mean = total / count
        std = (total_sq / count - mean * mean).clamp_min(0).sqrt().clamp_min(cls.MIN_STD_M)
        return cls(mean.float(), std.float())

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean.to(x.device)) / self.std.to(x.device)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std.to(x.device) + self.mean.to(x.device)

    def state(self) -> dict[str, torch.Tensor]:
        return {"mean": self.mean.clone(), "std": self.std.clone()}

    @classmethod
    def from_state(cls, state: dict[str, torch.Tensor]) -> Normalizer:
        return cls(state["mean"], state["std"])


class PointPolicy(nn.Module):
    """Predicts the next ``pred_frames`` fingertip positions from point histories.

    Every point's history (To × 3) goes through the shared VN encoder, is flattened (C·3) and
    projected to ``width``; object tokens and the 5 fingertip tokens (the latter with a learned
    positional embedding) pass a non-causal transformer encoder in which absent object points
    are masked out; an MLP head maps each fingertip token to its Tp × 3 future positions (absolute,
    as in the paper, or offsets from the last observed fingertips with ``preset.residual``). All in
    normalised coordinates (one affine map for every point, so an offset stays an offset)."""

    def __init__(self, preset: PolicyPreset):
        super().__init__()
        self.preset = preset
        p = preset
        self.point_encoder = VNPointEncoder(p.obs_frames, p.vn_channels)
        self.token_projection = nn.Linear(p.vn_channels * 3, p.width)
        self.fingertip_embedding = nn.Parameter(torch.randn(N_FINGERTIPS, p.width) * 0.02)
        layer = nn.TransformerEncoderLayer(p.width, p.heads, p.ff_width, p.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.transformer = nn.TransformerEncoder(layer, p.layers, norm=nn.LayerNorm(p.width),
                                                 enable_nested_tensor=False)
        self.head = nn.Sequential(nn.Linear(p.width, p.head_hidden), nn.GELU(),
                                  nn.Linear(p.head_hidden, p.head_hidden), nn.GELU(),
                                  nn.Linear(p.head_hidden, p.pred_frames * 3))

    def encode_points(self, histories: torch.Tensor) -> torch.Tensor:
        """(B, To, P, 3) point histories → (B, P, width) tokens."""
        features = self.point_encoder(histories.transpose(2, 3))              # [B, C, 3, P]
        return self.token_projection(features.permute(0, 3, 1, 2).flatten(2))

    def _object_subset(self, objects: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Up to ``object_tokens`` real points per sample (all of them if fewer), padded."""
        k = self.preset.object_tokens
        if k is None or k >= objects.shape[2]:
            return objects, mask
        if self.preset.object_sampling == "farthest":
            index = farthest_point_indices(objects[:, -1], mask, k, random_start=self.training)
        else:
            generator = None if self.training else torch.Generator(device=mask.device).manual_seed(0)
            scores = torch.rand(mask.shape, generator=generator, device=mask.device)
            index = torch.where(mask, scores, scores - 2.0).topk(k, dim=1).indices  # real points first
        picked = objects.gather(2, index[:, None, :, None].expand(-1, objects.shape[1], -1, 3))
        return picked, mask.gather(1, index)

    def forward(self, obs_objects: torch.Tensor, obs_mask: torch.Tensor,
                obs_fingertips: torch.Tensor) -> torch.Tensor:
        """obs_objects (B, To, N, 3), obs_mask (B, N) bool, obs_fingertips (B, To, 5, 3), all
        normalised → normalised future fingertips (B, Tp, 5, 3)."""
        batch = obs_fingertips.shape[0]
        tokens = self.encode_points(obs_fingertips) + self.fingertip_embedding
        padding = torch.zeros(batch, N_FINGERTIPS, dtype=torch.bool, device=tokens.device)
        if self.preset.use_objects and obs_objects.shape[2] > 0:
            objects, mask = self._object_subset(obs_objects, obs_mask.bool())
            objects = torch.where(mask[:, None, :, None], objects, torch.zeros_like(objects))
            tokens = torch.cat([self.encode_points(objects), tokens], dim=1)
            padding = torch.cat([~mask, padding], dim=1)
        encoded = self.transformer(tokens, src_key_padding_mask=padding)[:, -N_FINGERTIPS:]
        out = self.head(encoded).reshape(batch, N_FINGERTIPS, -1, 3).transpose(1, 2)
        if not self.preset.residual:
            return out
        last = obs_fingertips[:, -1:]                                          # (B, 1, 5, 3)
        return out + (last if self.preset.residual_anchor == "fingertip" else last.mean(dim=2, keepdim=True))


def farthest_point_indices(points: torch.Tensor, mask: torch.Tensor, k: int, *, random_start: bool) -> torch.Tensor:
    """(B, k) indices into ``points`` (B, N, 3) by farthest-point sampling over the real points
    (``mask`` (B, N)), then the absent ones where fewer than ``k`` are real. The first is a random
    real point (``random_start``, the global RNG) or the real point farthest from their centroid."""
    batch = torch.arange(points.shape[0], device=points.device)
    points = torch.where(mask[..., None], points, 0.0)                     # absent points may hold NaN
    real = mask.float()[..., None]
    if random_start:
        start = torch.where(mask, torch.rand(mask.shape, device=mask.device), -1.0).argmax(dim=1)
    else:
        centroid = (points * real).sum(1, keepdim=True) / real.sum(1, keepdim=True).clamp_min(1.0)
        start = torch.where(mask, ((points - centroid) ** 2).sum(-1), -1.0).argmax(dim=1)
    # each point's squared distance to the chosen set; absent points -1, chosen ones -2: the real
    # points go first, then the absent ones, none twice
    nearest = torch.where(mask, torch.inf, -1.0)
    picks = [start]
    for _ in range(k - 1):
        nearest[batch, picks[-1]] = -2.0
        step = ((points - points[batch, picks[-1]][:, None]) ** 2).sum(-1)
        nearest = torch.where(nearest >= 0, torch.minimum(nearest, step), nearest)
        picks.append(nearest.argmax(dim=1))
    return torch.stack(picks, dim=1)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
