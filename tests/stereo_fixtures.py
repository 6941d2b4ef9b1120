"""Test helpers for the stereo stages: an in-memory stand-in for a cache entry, the stage
writer on a temporary directory, and an exactly known stereo scene (a textured plane seen by
the real Gen 2 front SLAM calibrations through projectaria_tools)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import zarr


class FakeEntry:
    """What a stage sees of an upstream entry: arrays by name, attrs, per-array attrs."""

    def __init__(self, arrays: dict, attrs: dict | None = None, array_attrs: dict | None = None):
        self._arrays = {k: np.asarray(v) for k, v in arrays.items()}
        self.attrs = dict(attrs or {})
        self._array_attrs = dict(array_attrs or {})

    def keys(self):
        return list(self._arrays)

    def __contains__(self, name):
        return name in self._arrays

    def __getitem__(self, name):
        return self._arrays[name]

    def array_attrs(self, name):
        return dict(self._array_attrs.get(name, {}))


def run_stage(fn, tmp: Path, **inputs) -> tuple[FakeEntry, dict]:
    """Call a stage function (of stages/<stage>.py) with the real EntryWriter and the params `aina run`
    gives it, the keyword arguments that are params over them; return its output as an entry + attrs."""
    from conftest import stage_params

    from aina_pipe.engine.writer import EntryWriter

    params = stage_params(fn.__module__.rpartition(".")[2])
    params = stage_params(fn.__module__.rpartition(".")[2], **{k: v for k, v in inputs.items() if k in params})
    tmp.mkdir(parents=True, exist_ok=True)
    out = EntryWriter(tmp, checkpoint_dir=tmp.with_name(tmp.name + ".checkpoint"))
    fn(out=out, **{**inputs, **params})
    out.finish()
    g = zarr.open_group(str(tmp), mode="r")
    arrays = {k: g[k][...] for k in g.array_keys()}
    return FakeEntry(arrays, dict(g.attrs), {k: dict(g[k].attrs) for k in arrays}), dict(g.attrs)


def gen2_front_calibrations():
    from aina_pipe.sim.aria_rig import read_calibration_snapshot

    c = read_calibration_snapshot()
    return c["slam-front-left"], c["slam-front-right"]


def plane_texture(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A smooth, aperiodic intensity pattern on the plane (x, y in metres) → uint8."""
    v = (np.sin(97 * x) * np.cos(61 * y) + 0.6 * np.sin(211 * x + 37 * y) + 0.5 * np.cos(173 * y - 59 * x)
         + 0.4 * np.sin(331 * x * y + 13 * x))
    return np.clip(128 + 45 * v, 0, 255).astype(np.uint8)


def render_plane_pair(calib_left, calib_right, depth_m: float, R_rect_left: np.ndarray | None = None):
    """Fisheye images (uint8) of the plane z = depth_m in a frame ``P`` = the left camera
    rotated by ``R_rect_left`` (P ← left); ground truth is exact (ray–plane intersection for every
    fisheye pixel through projectaria_tools' ``unproject``)."""
    from aina_pipe.sources.aria import unproject_pixels

    R = np.eye(3) if R_rect_left is None else R_rect_left
    T_left_right = np.linalg.inv(calib_left.T_device_camera) @ calib_right.T_device_camera
    images = []
    for calib, T_left_cam in ((calib_left, np.eye(4)), (calib_right, T_left_right)):
        vv, uu = np.mgrid[0:calib.height, 0:calib.width]
        rays = unproject_pixels(calib, np.stack([uu.ravel(), vv.ravel()], 1).astype(float))
        d = rays @ (R @ T_left_cam[:3, :3]).T           # ray directions in P
        o = R @ T_left_cam[:3, 3]                        # camera centre in P
        with np.errstate(invalid="ignore", divide="ignore"):
            s = (depth_m - o[2]) / d[:, 2]
            hit = np.isfinite(s) & (s > 0)
            X = o[None, :] + s[:, None] * d
        img = np.zeros(len(d), np.uint8)
        img[hit] = plane_texture(X[hit, 0], X[hit, 1])
        images.append(img.reshape(calib.height, calib.width))
    return images
