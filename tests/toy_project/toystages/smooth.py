"""Toy per-frame stage that streams its output frame by frame."""
import time

import numpy as np

from toystages.helpers import moving_average


def smooth(ingest, recording, out, *, window: int = 3, fail_items=(), sleep_s: float = 0.0):
    if recording["id"] in fail_items:
        raise ValueError(f"recording {recording['id']} is broken on purpose")
    pts = np.asarray(ingest["points"])
    sm = moving_average(pts, window)
    stream = out.stream("points", pts.shape, np.float32, frame="world", units="m")
    for t in range(len(sm)):
        stream.append(sm[t])
        time.sleep(sleep_s)
    out.set_attrs(window=window)
