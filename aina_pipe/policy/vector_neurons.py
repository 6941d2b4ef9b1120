"""Vector-neuron layers (Deng et al. 2021): features are ``[B, C, 3, ...]`` — C channels of
3-vectors. Every layer here is rotation-equivariant: rotating each 3-vector by R (dim 2)
rotates the output by R. None is translation-equivariant."""
from __future__ import annotations

import math

import torch
from torch import nn


class VNLinear(nn.Module):
    """V' = W V over channels, no bias (a bias would break equivariance)."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels))
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, C_in, 3, ...] -> [B, C_out, 3, ...]."""
        return torch.nn.functional.linear(x.movedim(1, -1), self.weight).movedim(-1, 1)


class VNLeakyReLU(nn.Module):
    """Vector-neuron leaky ReLU: with a learned direction d = U V per channel and s = <V, d>,
    out = α V + (1 − α) (V if s ≥ 0 else V − s / (‖d‖² + ε) d)."""

    def __init__(self, channels: int, negative_slope: float = 0.2, eps: float = 1e-6):
        super().__init__()
        self.direction = VNLinear(channels, channels)
        self.negative_slope = negative_slope
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, C, 3, ...] -> [B, C, 3, ...]."""
        d = self.direction(x)
        s = (x * d).sum(dim=2, keepdim=True)
        d_sq = (d * d).sum(dim=2, keepdim=True)
        projected = torch.where(s >= 0, x, x - s / (d_sq + self.eps) * d)
        return self.negative_slope * x + (1.0 - self.negative_slope) * projected


class VNPointEncoder(nn.Module):
    """Per-point history encoder: VNLinear(T→C) → VNLeakyReLU → VNLinear(C→C).
    Input [B, T, 3, P] (T frames of each point's position as channels), output [B, C, 3, P]."""

    def __init__(self, history_frames: int, channels: int, negative_slope: float = 0.2):
        super().__init__()
        self.layers = nn.Sequential(VNLinear(history_frames, channels),
                                    VNLeakyReLU(channels, negative_slope),
                                    VNLinear(channels, channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)
