"""Logging cache entries to Rerun: a generic view of any entry's arrays (used when a
stage module has no `visualize` of its own) and the `inspect` driver.

Generic view, by array shape (first axis = frames on the "frame" timeline):
(T, N, 3) float -> Points3D; (T, H, W) uint8 or (T, H, W, 3|4) uint8 -> Image;
(T, H, W) float -> DepthImage (metres); (T,) / (T, K) -> Scalars; other -> skipped.
"""
from __future__ import annotations

import importlib

import numpy as np

MAX_FRAMES = 2000


def log_entry_arrays(rec, prefix: str, entry) -> list[str]:
    """Log every array of `entry` under `prefix`; return the entity paths written."""
    import rerun as rr

    written = []
    for name in entry.keys():
        arr = entry[name]
        shape, kind = tuple(arr.shape), np.dtype(arr.dtype).kind
        path = f"{prefix}/{name}"
        if len(shape) == 0 or shape[0] == 0:
            continue
        frames = min(shape[0], MAX_FRAMES)
        if len(shape) == 3 and shape[2] == 3 and kind == "f":
            make = lambda a: rr.Points3D(a[np.isfinite(a).all(axis=-1)])  # noqa: E731
        elif kind == "u" and (len(shape) == 3 or (len(shape) == 4 and shape[3] in (3, 4))):
            make = rr.Image
        elif kind == "f" and len(shape) == 3:
            make = lambda a: rr.DepthImage(a, meter=1.0)  # noqa: E731
        elif len(shape) in (1, 2) and kind in "biuf":
            make = lambda a: rr.Scalars(np.atleast_1d(a).astype(np.float64))  # noqa: E731
        else:
            continue
        for t in range(frames):
            rec.set_time("frame", sequence=t)
            rec.log(path, make(np.asarray(arr[t])))
        written.append(path)
    return written


def visualizer_for(stage_spec):
    """The stage's own `visualize(rec, entry, **inputs)` if it has one, else None."""
    path = stage_spec.viz or f"{stage_spec.module}:visualize"
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name, None)


def inspect_entry(rec, stage_spec, item: str, entry, inputs: dict, *, index: int = 0,
                  logged: frozenset = frozenset()) -> list[str]:
    """Log one entry (with its upstream context, when the stage provides a visualizer).

    A visualizer that takes them gets ``item``, ``index`` (the item's place among those
    overlaid, for its colour) and ``logged`` (the entity paths already in the recording, so
    what the items share is logged once).
    """
    fn = visualizer_for(stage_spec)
    prefix = f"{stage_spec.name}/{item}"
    if fn is None:
        written = log_entry_arrays(rec, prefix, entry)
        for name, up in inputs.items():
            if not isinstance(up, dict):
                written += log_entry_arrays(rec, f"{prefix}/inputs/{name}", up)
        return written
    import inspect

    offered = {"item": item, "index": index, "logged": logged}
    wanted = inspect.signature(fn).parameters
    extra = {k: v for k, v in offered.items() if k in wanted}
    return list(fn(rec, entry, **extra, **inputs) or [])
