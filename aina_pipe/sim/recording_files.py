"""How a simulated recording is written: its folder, JSON and PNG files, and ``gt.zarr`` (zarr v3,
Blosc zstd, camera streams written frame by frame in batches). Every writer is deterministic: the
same inputs give the same bytes."""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any, Sequence

import numpy as np

DEPTH_MANTISSA_BITS = 14  # GT depth stored to a relative precision of 3e-5 (0.03 mm at 1 m)


def dir_size(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def prepare_out(out_dir: Path) -> Path:
    """Create ``out_dir``; an existing one is replaced only if it is empty or a previous recording
    (has ``recording.json`` or ``gt.zarr``), never an unrelated folder."""
    out = Path(out_dir)
    if out.exists():
        if not out.is_dir():
            raise FileExistsError(f"{out}: exists and is not a directory")
        if any(out.iterdir()) and not ((out / "recording.json").exists() or (out / "gt.zarr").exists()):
            raise FileExistsError(f"{out}: not empty and not a simulated recording; refusing to overwrite")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    return out


def write_json(path: Path, doc: Any) -> None:
    path.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")


def jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def imwrite(path: Path, img: np.ndarray) -> None:
    import cv2

    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"{path}: cv2.imwrite failed")



class GroundTruth:
    """gt.zarr of one recording. Blosc zstd level 1: level 3 took 1.8x the CPU per image frame
    for 13% fewer bytes."""

    def __init__(self, path: Path):
        import zarr

        self.root = zarr.open_group(str(path), mode="w", zarr_format=3)
        self._streams: list[FrameBatcher] = []

    def array(self, name: str, data=None, *, shape=None, dtype=None, chunks=None, attrs: dict | None = None):
        if data is not None:
            data = np.asarray(data)
            shape, dtype = data.shape, data.dtype
        from zarr.codecs import BloscCodec

        fill = np.nan if np.dtype(dtype).kind == "f" else 0
        a = self.root.create_array(name, shape=shape, dtype=dtype, chunks=chunks or "auto", fill_value=fill,
                                   compressors=[BloscCodec(cname="zstd", clevel=1, shuffle="shuffle")],
                                   attributes=jsonable(attrs or {}))
        if data is not None:
            a[...] = data
        return a

    def camera_streams(self, cams: dict, n: int, depth_kind: str) -> tuple[dict, dict]:
        """Per camera label, (n, H, W) z-depth (float32 m, NaN invalid) and instance-mask (int16)
        arrays, one chunk per frame, written frame by frame through :class:`FrameBatcher`."""
        depth, mask = {}, {}
        for lab, c in cams.items():
            shape, chunks = (n, c.height, c.width), (1, c.height, c.width)
            depth[lab] = self._stream(self.array(
                f"cameras/{lab}/depth", shape=shape, dtype=np.float32, chunks=chunks,
                attrs={"frame": lab, "units": "m", "kind": depth_kind, "mantissa_bits": DEPTH_MANTISSA_BITS,
                       "invalid": "NaN"}))
            mask[lab] = self._stream(self.array(
                f"cameras/{lab}/mask", shape=shape, dtype=np.int16, chunks=chunks,
                attrs={"frame": lab, "units": "instance id",
                       "legend": "0 background, 1..K prompts, -1 hand, 100+i distractor i"}))
        return depth, mask

    def _stream(self, array) -> "FrameBatcher":
        s = FrameBatcher(array)
        self._streams.append(s)
        return s

    def flush(self) -> None:
        """Write the frames the camera streams still hold."""
        for s in self._streams:
            s.flush()


class FrameBatcher:
    """Frames 0, 1, 2, ... of a (T, H, W) zarr array, written ``batch`` at a time (a 512 x 512
    depth + mask frame: 4.4 ms of CPU against 5.1 ms one call per frame, and zarr compresses the
    batch's chunks on its threads)."""

    def __init__(self, array, batch: int = 16):
        self.array = array
        self.buffer = np.empty((min(batch, array.shape[0]), *array.shape[1:]), array.dtype)
        self.start = self.held = 0

    def __setitem__(self, k: int, frame: np.ndarray) -> None:
        if k != self.start + self.held:
            raise IndexError(f"{self.array.name}: frame {k} written out of order (next is {self.start + self.held})")
        self.buffer[self.held] = frame
        self.held += 1
        if self.held == len(self.buffer):
            self.flush()

    def flush(self) -> None:
        if self.held:
            self.array[self.start:self.start + self.held] = self.buffer[:self.held]
            self.start += self.held
            self.held = 0


def round_mantissa(x: np.ndarray, keep_bits: int = DEPTH_MANTISSA_BITS) -> np.ndarray:
    """float32 with the mantissa rounded to ``keep_bits`` bits (relative error <= 2**-(keep_bits+1)):
    GT depth maps compress ~3x better and stay far below a millimetre of error."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    b = x.view(np.uint32).copy()
    drop = 23 - int(keep_bits)
    fin = np.isfinite(x)
    b[fin] = (b[fin] + np.uint32(1 << (drop - 1))) & np.uint32((0xFFFFFFFF << drop) & 0xFFFFFFFF)
    return b.view(np.float32)


def prompt_slices(point_inst: np.ndarray, prompts: Sequence[str]) -> dict[str, list[int]]:
    """prompt -> [start, stop) of its points along N (points are grouped by prompt, in order)."""
    out = {}
    for k, p in enumerate(prompts, 1):
        idx = np.flatnonzero(point_inst == k)
        out[p] = [int(idx[0]), int(idx[-1]) + 1] if len(idx) else [0, 0]
    return out


def chunks_frames(shape) -> tuple:
    return (1, *shape[1:])
