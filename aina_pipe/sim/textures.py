"""Procedural surface textures (PNG bytes for MuJoCo assets): the fine, irregular detail real
surfaces have (wood grain, laminate speckle, brushed metal, fabric), so that images of the
simulated scenes carry the texture a stereo matcher or point tracker relies on in real scenes.

Every texture is a deterministic function of its seed. Sizes are in texels; callers map them
to metres with MuJoCo's ``texuniform`` + ``texrepeat`` (repeats per metre).
"""
from __future__ import annotations

import numpy as np

KINDS = ("wood", "speckle", "brushed", "fabric")


def _octave_noise(rng: np.random.Generator, size: int, scales=(2, 4, 8, 16, 32), falloff: float = 1.25) -> np.ndarray:
    """Sum of smoothly upsampled white noise at several scales (texels; each coarser octave
    ``falloff`` times stronger, like natural surfaces), normalised to ~N(0, 1)."""
    import cv2

    out = np.zeros((size, size), np.float32)
    amp = 1.0
    for s in scales:
        n = max(2, size // s)
        coarse = rng.standard_normal((n, n)).astype(np.float32)
        out += amp * cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)
        amp *= falloff
    return (out - out.mean()) / (out.std() + 1e-6)


def texture_image(kind: str, rgb1, rgb2, seed: int, size: int = 512, contrast: float = 0.5) -> np.ndarray:
    """(size, size, 3) uint8 RGB: a ``kind`` texture blending colours rgb1/rgb2 (0..1)."""
    import cv2

    rng = np.random.default_rng(seed)
    if kind not in KINDS:
        raise ValueError(f"unknown texture kind {kind!r} (choose one of {KINDS})")
    if kind == "wood":
        yy = np.mgrid[0:size, 0:size][0].astype(np.float32)
        warp = 6.0 * _octave_noise(rng, size, (16, 32, 64))
        rings = np.sin(2 * np.pi * (yy + warp) / rng.uniform(10, 18))
        t = 0.6 * rings + 0.8 * _octave_noise(rng, size, (2, 4, 8, 16))
    elif kind == "speckle":
        t = _octave_noise(rng, size, (2, 4, 8, 16, 32))
    elif kind == "brushed":
        n = rng.standard_normal((size, size)).astype(np.float32)
        t = cv2.GaussianBlur(n, (0, 0), sigmaX=12.0, sigmaY=0.8)
        t = 0.6 * t / (t.std() + 1e-6) + _octave_noise(rng, size, (4, 8, 16, 32))
    else:  # fabric: a fine weave plus irregular fibres
        yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
        weave = np.sin(2 * np.pi * xx / 4.0) * np.sin(2 * np.pi * yy / 4.0)
        t = 0.4 * weave + _octave_noise(rng, size, (2, 4, 8, 16))
    w = np.clip(0.5 + contrast * 0.25 * t / (t.std() + 1e-6), 0.0, 1.0)[..., None]
    img = (1 - w) * np.asarray(rgb1, np.float32) + w * np.asarray(rgb2, np.float32)
    return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)


def texture_png(kind: str, rgb1, rgb2, seed: int, size: int = 512, contrast: float = 0.5) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", texture_image(kind, rgb1, rgb2, seed, size, contrast)[..., ::-1])
    if not ok:
        raise RuntimeError("PNG encoding of a procedural texture failed")
    return buf.tobytes()
