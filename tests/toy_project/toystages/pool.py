"""Toy fan-in stage over every recording."""
import numpy as np


def pool(lift):
    items = sorted(lift)
    centroids = np.stack([np.asarray(lift[i]["centroid"]).mean(axis=0) for i in items])
    return {"centroids": (centroids, {"frame": "world", "units": "m"})}, {"items": items}
