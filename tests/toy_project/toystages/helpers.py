"""Helpers shared by two toy stages."""
import numpy as np


def moving_average(x, window):
    """Moving average along axis 0 (edge-padded)."""
    pad = window // 2
    xp = np.pad(x, [(pad, pad)] + [(0, 0)] * (x.ndim - 1), mode="edge")
    return np.stack([xp[i:i + len(x)] for i in range(window)]).mean(axis=0)
