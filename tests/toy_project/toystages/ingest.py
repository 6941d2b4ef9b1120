"""Toy source stage: read a recording's (T, N, 3) float32 array."""
import numpy as np


def ingest(recording, *, scale: float = 1.0):
    points = np.load(recording["path"]).astype(np.float32) * scale
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"recording {recording['id']}: expected (T, N, 3) points, got shape {points.shape}")
    return {"points": (points, {"frame": "world", "units": "m"})}, {"recording": recording["id"]}
