"""In-scene demos from real RGB-D cameras (registry ``kind: rgbd_folder``): a plain folder per
recording, one subfolder per camera, as RealSense tools export it (docs/rgbd-recordings.md).

Layout (``format: aina-rgbd/1``)::

    recording.json                 {"format": "aina-rgbd/1", "cameras": ["cam_a", "cam_b"]}
    hands2d.csv                    optional: 2D hand keypoints from another detector (as the simulator's)
    <camera>/intrinsics.json       rs2_intrinsics of the colour stream: width height fx fy ppx ppy model coeffs
    <camera>/extrinsics.json       {"T_base_camera": 4x4}: robot_base <- camera (OpenCV optical frame), m
    <camera>/frames.csv            frame,timestamp_ns,color,depth (paths relative to the camera folder)
    <camera>/color/*.png|jpg       8-bit colour
    <camera>/depth/*.png           16-bit depth in mm (0 = none), aligned to the colour image

Frames: the first camera's frames set the times (every one, or the nearest to each ``1 / rate_hz``
step when that is slower); every other camera contributes its nearest frame, and a time at which
some camera has no frame within half its frame period is dropped (counted in the attrs). Colour
with Brown–Conrady distortion (rs2 ``brown_conrady``: k1 k2 p1 p2 k3, OpenCV's model) is
undistorted onto the same K; depth alike, nearest-neighbour. Every problem is a
:class:`RecordingError` naming the folder and the file.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from aina_pipe.sources.errors import RecordingError

FORMAT = "aina-rgbd/1"
INTRINSICS_FIELDS = ("width", "height", "fx", "fy", "ppx", "ppy")


def _json(folder: Path, rel: str) -> dict:
    try:
        doc = json.loads((folder / rel).read_text())
    except FileNotFoundError:
        raise RecordingError(folder, f"{rel} is missing") from None
    except ValueError as exc:
        raise RecordingError(folder, f"{rel} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise RecordingError(folder, f"{rel} is not a JSON object")
    return doc


def _intrinsics(folder: Path, cam: str) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int]]:
    """K (3x3), OpenCV distortion (None when there is none) and (width, height) of one camera."""
    rel = f"{cam}/intrinsics.json"
    d = _json(folder, rel)
    missing = [f for f in INTRINSICS_FIELDS if f not in d]
    if missing:
        raise RecordingError(folder, f"{rel} lacks {', '.join(missing)} (rs2_intrinsics fields: "
                                     f"{' '.join(INTRINSICS_FIELDS)} model coeffs)")
    try:
        fx, fy, cx, cy = (float(d[f]) for f in ("fx", "fy", "ppx", "ppy"))
        size = (int(d["width"]), int(d["height"]))
        coeffs = np.asarray(d.get("coeffs") or [0.0] * 5, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RecordingError(folder, f"{rel} has a non-numeric value ({exc})") from None
    if not (fx > 0 and fy > 0 and min(size) > 0):
        raise RecordingError(folder, f"{rel}: focal lengths and image size must be positive")
    model = str(d.get("model", "none")).lower()
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)
    if not np.any(coeffs):
        return K, None, size
    if model != "brown_conrady" or coeffs.size != 5:
        raise RecordingError(folder, f"{rel}: distortion model {d.get('model')!r} with non-zero coefficients is not "
                                     "supported (brown_conrady with 5 coefficients, or undistorted frames with zeros)")
    return K, coeffs, size


def _extrinsics(folder: Path, cam: str) -> np.ndarray:
    rel = f"{cam}/extrinsics.json"
    d = _json(folder, rel)
    try:
        T = np.asarray(d["T_base_camera"], dtype=np.float64)
    except KeyError:
        raise RecordingError(folder, f"{rel} has no T_base_camera (4x4, robot_base <- camera)") from None
    except (TypeError, ValueError):
        raise RecordingError(folder, f"{rel}: T_base_camera is not a 4x4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.isfinite(T).all() or not np.allclose(T[3], [0, 0, 0, 1]):
        raise RecordingError(folder, f"{rel}: T_base_camera must be a 4x4 rigid transform (last row 0 0 0 1)")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
        raise RecordingError(folder, f"{rel}: the rotation of T_base_camera is not a rotation (R Rᵀ ≠ I or det < 0)")
    return T


def _frames(folder: Path, cam: str) -> tuple[np.ndarray, list[tuple[str, str]]]:
    rel = f"{cam}/frames.csv"
    try:
        rows = list(csv.DictReader((folder / rel).open()))
    except FileNotFoundError:
        raise RecordingError(folder, f"{rel} is missing") from None
    if not rows:
        raise RecordingError(folder, f"{rel} lists no frames")
    try:
        ts = np.array([int(r["timestamp_ns"]) for r in rows], np.int64)
        files = [(r["color"], r["depth"]) for r in rows]
    except KeyError as exc:
        raise RecordingError(folder, f"{rel} has no column {exc} (frame,timestamp_ns,color,depth)") from None
    except (TypeError, ValueError) as exc:
        raise RecordingError(folder, f"{rel} has a bad timestamp ({exc})") from None
    if np.any(np.diff(ts) <= 0):
        raise RecordingError(folder, f"{rel}: timestamps are not strictly increasing")
    return ts, files


def _sync(ref_ts: np.ndarray, others: dict[str, np.ndarray], rate_hz: float | None,
          max_frames: int | None) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """Reference frame indices kept, each other camera's frame index per kept time, and the counts."""
    from aina_pipe.sources.sampling import nearest

    period = float(np.median(np.diff(ref_ts))) if ref_ts.size > 1 else np.inf
    native = 1e9 / period
    ref = np.arange(ref_ts.size)
    if rate_hz and ref_ts.size > 1 and rate_hz < 0.95 * native:
        steps = ref_ts[0] + np.round(np.arange(0, ref_ts[-1] - ref_ts[0] + 1, 1e9 / rate_hz)).astype(np.int64)
        ref = np.unique(nearest(ref_ts, steps)[0])
    idx, ok = {}, np.ones(ref.size, bool)
    for cam, ts in others.items():
        idx[cam], off = nearest(ts, ref_ts[ref])
        half = 0.5 * (float(np.median(np.diff(ts))) if ts.size > 1 else period)
        ok &= np.abs(off) <= half
    sel = np.flatnonzero(ok)[:max_frames]
    info = {"native_rate_hz": round(native, 3), "unsynced_frames_dropped": int((~ok).sum()),
            "frames_kept": int(sel.size), "frames_recorded": int(ref_ts.size)}
    return ref[sel], {c: j[sel] for c, j in idx.items()}, info


def read_rgbd_recording(folder: str | Path, *, rate_hz: float | None = None, max_frames: int | None = None) -> dict:
    """Calibration, synchronised frame list and optional 2D detections of an ``aina-rgbd/1`` folder
    (see the module docstring). Images are read later, frame by frame, with :func:`read_color` /
    :func:`read_depth`."""
    from aina_pipe.sources.simulated import read_hands2d_csv

    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(folder, "RGB-D recording folder not found")
    meta = _json(folder, "recording.json")
    if meta.get("format") != FORMAT:
        raise RecordingError(folder, f"recording.json: format is {meta.get('format')!r}, expected {FORMAT!r}")
    names = meta.get("cameras")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise RecordingError(folder, "recording.json: cameras must list the camera folders")
    K, dist, size, T_base, ts, files = {}, {}, {}, {}, {}, {}
    for cam in names:
        if not (folder / cam).is_dir():
            raise RecordingError(folder, f"camera folder {cam}/ is missing")
        K[cam], dist[cam], size[cam] = _intrinsics(folder, cam)
        T_base[cam] = _extrinsics(folder, cam)
        ts[cam], files[cam] = _frames(folder, cam)
    ref = names[0]
    kept, idx, info = _sync(ts[ref], {c: ts[c] for c in names[1:]}, rate_hz, max_frames)
    if kept.size == 0:
        raise RecordingError(folder, f"no frame time at which every camera has a frame ({', '.join(names)}): "
                                     "are the timestamps on one clock?")
    idx = {ref: kept, **idx}
    timestamps = ts[ref][kept]
    offsets = np.stack([ts[c][idx[c]] - timestamps for c in names], axis=1)
    hands = None
    if (folder / "hands2d.csv").is_file():
        frame_of = {int(i): k for k, i in enumerate(kept)}
        hands = read_hands2d_csv(folder, frame_of, names, len(kept))
    return {"cameras": names, "K": K, "dist": dist, "size": size, "T_base_camera": T_base,
            "timestamps_ns": timestamps, "offsets_ns": offsets,
            "files": {c: [files[c][i] for i in idx[c]] for c in names}, "hands2d": hands,
            "attrs": {"source": "rgbd_folder", "format": FORMAT, "reference_camera": ref, **info,
                      "undistorted": [c for c in names if dist[c] is not None],
                      "recording": {k: v for k, v in meta.items() if k not in ("format", "cameras")}}}


def _undistort(img: np.ndarray, K: np.ndarray, dist: np.ndarray | None, nearest: bool) -> np.ndarray:
    if dist is None:
        return img
    import cv2

    h, w = img.shape[:2]
    mx, my = cv2.initUndistortRectifyMap(K, dist, None, K, (w, h), cv2.CV_32FC1)
    return cv2.remap(img, mx, my, cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR)


def _imread(rec: dict, folder: Path, cam: str, k: int, which: int, flags: int) -> tuple[np.ndarray, str]:
    """Frame k's colour (which 0) or depth (1) file of one camera as OpenCV reads it, and its path."""
    import cv2

    rel = f"{cam}/{rec['files'][cam][k][which]}"
    img = cv2.imread(str(folder / rel), flags)
    if img is None:
        raise RecordingError(folder, f"{('colour', 'depth')[which]} image {rel} is missing or unreadable")
    if img.shape[1::-1] != rec["size"][cam]:
        raise RecordingError(folder, f"{('colour', 'depth')[which]} image {rel} is {img.shape[1]}x{img.shape[0]}, "
                                     f"{cam}/intrinsics.json says {rec['size'][cam][0]}x{rec['size'][cam][1]}"
                                     + (" (depth must be aligned to the colour image)" if which else ""))
    return img, rel


def read_color(rec: dict, folder: str | Path, cam: str, k: int) -> np.ndarray:
    """Frame k of one camera's colour stream: (H, W, 3) uint8 RGB, undistorted."""
    import cv2

    img, _ = _imread(rec, Path(folder), cam, k, 0, cv2.IMREAD_COLOR)
    return _undistort(img[..., ::-1], rec["K"][cam], rec["dist"][cam], nearest=False)


def read_depth(rec: dict, folder: str | Path, cam: str, k: int) -> np.ndarray:
    """Frame k of one camera's depth: (H, W) float32 m, NaN where the camera measured none."""
    import cv2

    folder = Path(folder)
    raw, rel = _imread(rec, folder, cam, k, 1, cv2.IMREAD_UNCHANGED)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        kind = f"{raw.dtype}" + (f" with {raw.shape[2]} channels" if raw.ndim == 3 else "")
        raise RecordingError(folder, f"depth image {rel} is {kind}: depth must be single-channel 16-bit (uint16) in mm")
    d = _undistort(raw, rec["K"][cam], rec["dist"][cam], nearest=True).astype(np.float32) * 1e-3
    d[d == 0] = np.nan
    return d


def write_rgbd_recording(folder: str | Path, cameras: dict[str, dict], timestamps_ns: np.ndarray, frames,
                         *, hands2d: tuple[np.ndarray, np.ndarray] | None = None, **meta) -> Path:
    """Write an ``aina-rgbd/1`` folder: ``cameras`` = {name: {"K", "T_base_camera", "width", "height"}},
    ``frames`` yields {name: (rgb (H, W, 3) uint8, depth_mm (H, W) uint16)} per timestamp, all cameras
    at the same times; ``hands2d`` = (keypoints (T, V, 21, 2) px, score (T, V)) in camera order."""
    import cv2

    folder = Path(folder)
    names = list(cameras)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "recording.json").write_text(json.dumps({"format": FORMAT, "cameras": names, **meta}, indent=1))
    rows = {c: ["frame,timestamp_ns,color,depth"] for c in names}
    for c, cal in cameras.items():
        (folder / c / "color").mkdir(parents=True, exist_ok=True)
        (folder / c / "depth").mkdir(parents=True, exist_ok=True)
        K = np.asarray(cal["K"], float)
        (folder / c / "intrinsics.json").write_text(json.dumps(
            {"width": int(cal["width"]), "height": int(cal["height"]), "fx": K[0, 0], "fy": K[1, 1], "ppx": K[0, 2],
             "ppy": K[1, 2], "model": "none", "coeffs": [0.0] * 5}, indent=1))
        (folder / c / "extrinsics.json").write_text(json.dumps(
            {"T_base_camera": np.asarray(cal["T_base_camera"], float).tolist()}, indent=1))
    for k, (ts, views) in enumerate(zip(np.asarray(timestamps_ns, np.int64), frames)):
        for c in names:
            rgb, mm = views[c]
            cv2.imwrite(str(folder / c / "color" / f"{k:06d}.png"), np.ascontiguousarray(rgb[..., ::-1]))
            cv2.imwrite(str(folder / c / "depth" / f"{k:06d}.png"), np.asarray(mm, np.uint16))
            rows[c].append(f"{k},{int(ts)},color/{k:06d}.png,depth/{k:06d}.png")
    for c in names:
        (folder / c / "frames.csv").write_text("\n".join(rows[c]) + "\n")
    if hands2d is not None:
        kp, score = hands2d
        lines = ["frame,timestamp_ns,camera,score," + ",".join(f"u_{i},v_{i}" for i in range(21))]
        for k, ts in enumerate(np.asarray(timestamps_ns, np.int64)):
            for v, c in enumerate(names):
                vals = ",".join("nan" if not np.isfinite(x) else f"{x:.3f}" for x in kp[k, v].reshape(-1))
                lines.append(f"{k},{int(ts)},{c},{score[k, v]:.4f},{vals}")
        (folder / "hands2d.csv").write_text("\n".join(lines) + "\n")
    return folder
