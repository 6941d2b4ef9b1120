"""Toy stage that uses the shared helper too."""
import numpy as np

from toystages import helpers


def lift(smooth, *, offset: float = 0.5):
    pts = np.asarray(smooth["points"]) + np.float32(offset)
    centroid = helpers.moving_average(pts.mean(axis=1), 1)
    return {"points": (pts, {"frame": "world", "units": "m"}), "centroid": (centroid, {"frame": "world", "units": "m"})}
