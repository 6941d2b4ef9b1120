"""Sensor models applied to rendered images: :func:`add_sensor_noise` (exposure, gain, shot + read
noise, vignetting), :func:`highlight_limited_exposure` (auto-exposure's highlight protection) and
:func:`realsense_depth_noise` (stereo depth noise growing with depth^2, holes at depth edges and
random dropouts, 1 mm quantisation). Images are 8-bit; depths metres along the optical axis."""
from __future__ import annotations

from functools import lru_cache

import numpy as np


def add_sensor_noise(
    img: np.ndarray,
    rng: np.random.Generator,
    *,
    exposure: float = 1.0,
    gain: float = 1.0,
    read_noise: float = 1.5,
    vignetting: float = 0.25,
    full_well: float = 4000.0,
    valid_mask: np.ndarray | None = None,
) -> np.ndarray:
    """Simple camera sensor model on an 8-bit rendered image (grey (H, W) or RGB (H, W, 3)).

    ``signal = img * exposure * (1 - vignetting * (r / r_max)^2)`` (r from the image
    centre, r_max the half diagonal), then photon shot noise (``full_well`` electrons at
    255 DN), analogue ``gain``, Gaussian read noise (``read_noise`` DN before gain), rounding
    and clipping to uint8. Pixels outside ``valid_mask`` (e.g. a fisheye's valid radius) stay 0.
    Shot noise is drawn as its normal limit, N(λ, λ) electrons for λ = signal · full_well / 255:
    λ ≥ 15 above 1 DN, where the Poisson and normal laws differ by less than the 8-bit
    rounding, and one normal draw per pixel is 8× faster than a Poisson and a normal.
    """
    if exposure < 0 or gain <= 0 or read_noise < 0 or not 0 <= vignetting < 1 or full_well <= 0:
        raise ValueError("exposure >= 0, gain > 0, read_noise >= 0, 0 <= vignetting < 1, full_well > 0")
    x = np.asarray(img)
    if x.ndim not in (2, 3):
        raise ValueError(f"img must be (H, W) or (H, W, C), got shape {x.shape}")
    vig = _vignetting_map(x.shape[0], x.shape[1], float(vignetting))
    signal = x.astype(np.float32) * (vig[..., None] if x.ndim == 3 else vig)
    signal *= np.float32(exposure)
    np.maximum(signal, 0.0, out=signal)  # DN (before gain)
    sigma = np.sqrt(signal * np.float32(255.0 / full_well) + np.float32(read_noise ** 2))  # DN: shot + read
    out = signal + sigma * rng.standard_normal(signal.shape, dtype=np.float32)
    out *= np.float32(gain)
    out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    if valid_mask is not None:
        out[~np.asarray(valid_mask, dtype=bool)] = 0
    return out


def highlight_limited_exposure(
    img: np.ndarray,
    exposure: float,
    gain: float = 1.0,
    *,
    vignetting: float = 0.25,
    valid_mask: np.ndarray | None = None,
    clip_fraction: float = 0.01,
    white_dn: float = 250.0,
) -> float:
    """``exposure`` lowered (never raised) so that at most ``clip_fraction`` of the valid pixels
    of the rendered 8-bit ``img`` reach ``white_dn`` in :func:`add_sensor_noise`'s noise-free
    signal (``img * exposure * vignetting map * gain``; RGB: the brightest channel).

    Auto-exposure's highlight protection: a camera that exposes by itself (Aria's do) does not
    leave a large bright surface clipped to a flat 255 — without this, a white drawer under a
    drawn exposure × gain of up to 1.7 lost half its pixels, and its texture, to saturation.
    """
    if not 0 < clip_fraction < 1 or white_dn <= 0 or gain <= 0:
        raise ValueError("0 < clip_fraction < 1, white_dn > 0, gain > 0")
    x = np.asarray(img)
    grey = x if x.ndim == 2 else x.max(axis=2)
    signal = grey.astype(np.float32) * _vignetting_map(grey.shape[0], grey.shape[1], float(vignetting))
    values = signal[np.asarray(valid_mask, dtype=bool)] if valid_mask is not None else signal.ravel()
    if values.size == 0:
        return float(exposure)
    k = int((1.0 - clip_fraction) * (values.size - 1))
    high = float(np.partition(values, k)[k])  # the (1 - clip_fraction) quantile, O(n)
    if high <= 0:
        return float(exposure)
    return float(min(exposure, white_dn / (high * gain)))


@lru_cache(maxsize=16)
def _vignetting_map(h: int, w: int, vignetting: float) -> np.ndarray:
    """(h, w) float32 gain 1 - vignetting * (r / r_max)^2 (read-only, cached per size)."""
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
    vig = (1.0 - vignetting * r2).astype(np.float32)
    vig.setflags(write=False)
    return vig


def realsense_depth_noise(
    depth: np.ndarray,
    rng: np.random.Generator,
    baseline_m: float = 0.05,
    focal_px: float = 383.0,
    subpixel: float = 0.08,
    *,
    edge_threshold_m: float = 0.03,
    edge_width_px: int = 1,
    dropout: float = 0.003,
    min_depth_m: float = 0.17,
    max_depth_m: float = 6.0,
    depth_unit_m: float = 0.001,
) -> np.ndarray:
    """RealSense-D4xx-like measured depth from true z-depth. Invalid pixels are 0 (RealSense convention).

    - Noise in disparity: ``d = f B / z + N(0, subpixel)``, ``z' = f B / d``, so
      ``sigma_z ~ z^2 * subpixel / (f B)`` (D435: B = 50 mm, f ~ 383 px at 640x480,
      subpixel RMS ~ 0.08 px).
    - Holes at depth edges: a pixel is invalid if the true depth within its 3x3
      neighbourhood spans more than ``edge_threshold_m`` (or it touches a pixel
      with no depth), dilated by ``edge_width_px``; plus random dropouts
      (fraction ``dropout``) and out-of-range depths (< ``min_depth_m`` or > ``max_depth_m``).
    - Quantisation to ``depth_unit_m`` (1 mm: the Z16 format's default unit).

    Args:
        depth: (H, W) true depth in metres (NaN / <= 0 = no surface).
    Returns:
        (H, W) float32 metres, 0 where invalid.
    """
    z = np.asarray(depth, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {z.shape}")
    if baseline_m <= 0 or focal_px <= 0 or subpixel < 0:
        raise ValueError("baseline_m and focal_px must be > 0, subpixel >= 0")
    fb = focal_px * baseline_m
    has = np.isfinite(z) & (z > 0)
    import cv2

    # local depth range in 3x3; a neighbour without depth makes an edge (inf span)
    k3 = np.ones((3, 3), np.uint8)
    zmax = cv2.dilate(np.where(has, z, np.inf).astype(np.float32), k3, borderType=cv2.BORDER_REPLICATE)
    zmin = cv2.erode(np.where(has, z, -np.inf).astype(np.float32), k3, borderType=cv2.BORDER_REPLICATE)
    edge = ~((zmax - zmin) <= edge_threshold_m)
    if edge_width_px > 0:
        k = np.ones((2 * edge_width_px + 1,) * 2, np.uint8)
        edge = cv2.dilate(edge.astype(np.uint8), k).astype(bool)
    disp = fb / np.where(has, z, 1.0)
    disp = disp + rng.normal(0.0, subpixel, size=z.shape)
    ok = has & ~edge & (disp > 0) & (rng.random(z.shape) >= dropout)
    zn = np.where(ok, fb / np.where(disp > 0, disp, 1.0), 0.0)
    ok &= (zn >= min_depth_m) & (zn <= max_depth_m)
    zn = np.where(ok, np.rint(zn / depth_unit_m) * depth_unit_m, 0.0)
    return zn.astype(np.float32)
