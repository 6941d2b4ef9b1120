"""The writer a stage receives as `out`: arrays go into the staging Zarr group,
large per-frame arrays can be streamed frame by frame with bounded memory.

Chunking: arrays are chunked along their first (time) axis into ~4 MB chunks, so
one frame or a few frames make a chunk and readers can slice frames cheaply.
Every chunk ends with zarr's crc32c codec (after compression): zarr checks it on
each read, so a damaged chunk raises instead of decoding to wrong values.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

CHUNK_BYTES = 4 << 20


def jsonable(value: Any) -> Any:
    """Attribute values as plain JSON types (numpy scalars/arrays to Python)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):
        return value.tolist()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"attribute value {value!r} ({type(value).__name__}) is not JSON-serialisable")


def frame_chunks(shape: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    if len(shape) == 0:
        return ()
    frame = max(1, math.prod(shape[1:]) * itemsize)
    n = max(1, min(shape[0], CHUNK_BYTES // frame)) if shape[0] else 1
    return (n, *[max(1, s) for s in shape[1:]])


class FrameStream:
    """Append frames of a (T, ...) array in order; writes a chunk whenever one is full."""

    def __init__(self, array, shape: tuple[int, ...], dtype, write_block):
        import numpy as np

        self._write_block = write_block  # (array, first frame, frames) -> None
        self._array = array
        self._shape = shape
        self._n = 0
        self._chunk = array.chunks[0] if shape else 1
        self._buf = np.empty((self._chunk, *shape[1:]), dtype=dtype)
        self._fill = 0

    def append(self, frame) -> None:
        import numpy as np

        if self._n + self._fill >= self._shape[0]:
            raise IndexError(f"stream {self._array.name!r} is full: it was declared with {self._shape[0]} frames")
        frame = np.asarray(frame)
        if frame.shape != self._buf.shape[1:]:
            raise ValueError(f"stream {self._array.name!r}: frame {self._n + self._fill} has shape {frame.shape}, "
                             f"expected {self._buf.shape[1:]}")
        if not np.can_cast(frame.dtype, self._buf.dtype, "same_kind"):
            raise TypeError(f"stream {self._array.name!r}: frame dtype {frame.dtype} does not fit {self._buf.dtype}")
        self._buf[self._fill] = frame
        self._fill += 1
        if self._fill == self._chunk:
            self._flush()

    def _flush(self) -> None:
        if self._fill:
            self._write_block(self._array, self._n, self._buf[: self._fill])
            self._n += self._fill
            self._fill = 0

    def close(self) -> None:
        self._flush()
        if self._n != self._shape[0]:
            raise ValueError(f"stream {self._array.name!r} got {self._n} of its {self._shape[0]} frames")

    def __enter__(self) -> "FrameStream":
        return self

    def __exit__(self, exc_type, *_):
        if exc_type is None:
            self.close()


def checksumming_store(directory: Path):
    """A zarr LocalStore that records (size, crc32c) of every object as it is written,
    so sealing an entry need not read its files back."""
    from aina_pipe.engine.crc import crc32c
    from zarr.storage import LocalStore

    class ChecksummingStore(LocalStore):
        written: dict[str, list]

        async def _set(self, key, value, exclusive: bool = False):
            view = memoryview(value.as_buffer_like()).cast("B")
            self.written[key] = [view.nbytes, f"{crc32c(view):08x}"]
            await super()._set(key, value, exclusive=exclusive)

    store = ChecksummingStore(str(directory))
    store.written = {}
    return store


PROGRESS_FILE = "progress.json"


def read_progress(checkpoint_dir: Path) -> str | None:
    """The note a running stage last reported with ``EntryWriter.progress``, or None."""
    try:
        p = json.loads((Path(checkpoint_dir) / PROGRESS_FILE).read_text())
    except (OSError, ValueError):
        return None
    return f"{100 * p['fraction']:.0f}% {p['text']}"


class EntryWriter:
    """Writes one entry's arrays into a staging directory (engine-owned)."""

    def __init__(self, directory: Path, codec: str = "auto", checkpoint_dir: Path | None = None,
                 checksums: bool = True):
        import zarr

        self.directory = Path(directory)
        self._checkpoint_dir = checkpoint_dir
        self._store = checksumming_store(self.directory)
        self._group = zarr.open_group(self._store, mode="w")
        self._codec = codec
        self._checksums = checksums  # False writes chunks as before the crc32c codec (benchmarks, tests)
        self._streams: list[FrameStream] = []
        self.arrays: dict[str, dict] = {}
        self.file_dirs: list[str] = []
        self.attrs: dict = {}
        self.timings: dict = {}
        self._raw: set[str] = set()  # arrays whose chunks are written directly (no compressor)

    def _compressors(self, dtype) -> list:
        """The bytes-to-bytes codecs: the compressor (if any), then the crc32c checksum."""
        from zarr.codecs import BloscCodec, Crc32cCodec

        checksum = [Crc32cCodec()] if self._checksums else []
        codec = self._codec
        if codec == "auto":  # see README: lz4 writes at ~0.7 GB/s, far faster than any stage computes
            codec = "lz4:3"
        if codec in (None, "none"):
            return checksum
        cname, _, level = codec.partition(":")
        return [BloscCodec(cname=cname, clevel=int(level or 3), shuffle="shuffle"), *checksum]

    def _create(self, name: str, shape, dtype, attrs: dict):
        import numpy as np

        from aina_pipe.engine.layout import check_name

        check_name("array", name)
        if name in self.arrays or name == "manifest.json":
            raise ValueError(f"array {name!r} written twice or reserved")
        dtype = np.dtype(dtype)
        if dtype.kind not in "biufc":
            raise TypeError(f"array {name!r}: dtype {dtype} is not numeric/bool; put text in attrs")
        shape = tuple(int(s) for s in shape)
        attrs = jsonable(attrs)
        compressors = self._compressors(dtype)
        arr = self._group.create_array(name, shape=shape, dtype=dtype, chunks=frame_chunks(shape, dtype.itemsize),
                                       compressors=compressors, attributes=attrs, fill_value=0,
                                       # skip zarr's per-chunk "all equal to fill value?" scan (~40% of write time)
                                       config={"write_empty_chunks": True})
        self.arrays[name] = {"shape": list(shape), "dtype": dtype.str, "chunks": list(arr.chunks), "attrs": attrs}
        if self._codec in (None, "none") and len(shape) >= 1 and dtype.str[0] in "<|":
            self._raw.add(name)
        return arr

    def _write_block(self, name: str, arr, start: int, data) -> None:
        """Frames [start, start + len(data)) of an array. Uncompressed little-endian arrays skip
        zarr's per-chunk pipeline: each chunk's bytes go straight to its file (the bytes zarr would
        write: C order, the last chunk padded with the fill value 0, then the crc32c codec's
        4-byte little-endian checksum), checksummed on the way."""
        import numpy as np

        if name not in self._raw:
            arr[start:start + len(data)] = data
            return
        from aina_pipe.engine.crc import crc32c

        c = arr.chunks[0]
        if start % c:
            raise ValueError(f"array {name!r}: block at frame {start} is not chunk-aligned ({c})")
        zeros = "/".join("0" for _ in arr.shape[1:])
        (self.directory / name / "c").mkdir(parents=True, exist_ok=True)

        def put(i0: int) -> tuple[str, list]:
            block = np.ascontiguousarray(data[i0:i0 + c], dtype=arr.dtype)
            if len(block) < c:
                padded = np.zeros((c, *block.shape[1:]), dtype=arr.dtype)
                padded[:len(block)] = block
                block = padded
            key = f"{name}/c/{(start + i0) // c}" + (f"/{zeros}" if zeros else "")
            path = self.directory / key
            path.parent.mkdir(parents=True, exist_ok=True)
            view = memoryview(block).cast("B")
            crc = crc32c(view)
            tail = crc.to_bytes(4, "little") if self._checksums else b""  # what zarr's Crc32cCodec appends
            with open(path, "wb") as f:  # crc32c and write release the GIL: chunks go in parallel
                f.write(view)
                f.write(tail)
            return key, [view.nbytes + len(tail), f"{crc32c(tail, crc):08x}"]

        starts = range(0, len(data), c)
        if len(starts) > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(2) as pool:
                results = list(pool.map(put, starts))
        else:
            results = [put(i0) for i0 in starts]
        self._store.written.update(results)

    def write(self, name: str, data, **attrs) -> None:
        """Write a whole array. Keyword arguments become the array's attrs (frame, units, ...)."""
        import numpy as np

        data = np.asarray(data)
        arr = self._create(name, data.shape, data.dtype, attrs)
        if data.size:
            if data.ndim:
                self._write_block(name, arr, 0, data)
            else:
                arr[...] = data

    def stream(self, name: str, shape, dtype, **attrs) -> FrameStream:
        """Open a (T, ...) array to be filled frame by frame with `.append(frame)`."""
        import numpy as np

        if len(shape) < 1:
            raise ValueError(f"stream {name!r} needs a leading frame axis, got shape {shape}")
        s = FrameStream(self._create(name, shape, dtype, attrs), tuple(shape), np.dtype(dtype),
                        write_block=lambda arr, start, data: self._write_block(name, arr, start, data))
        self._streams.append(s)
        return s

    def set_attrs(self, **attrs) -> None:
        self.attrs.update(jsonable(attrs))

    def set_timings(self, **figures) -> None:
        """How long parts of the stage took (seconds, rates): they go into the manifest's
        ``timings``, not into the Zarr metadata, so an entry's files are the same bytes for the same key."""
        self.timings.update(jsonable(figures))

    def files(self, name: str) -> Path:
        """An empty directory inside the entry for outputs that are files in their own
        format (e.g. a simulated recording's PNGs and CSVs). Everything written there is
        checksummed and published with the entry; readers get it via `entry.files(name)`."""
        from aina_pipe.engine.layout import check_name

        check_name("files", name)
        if name in self.arrays or name in self.file_dirs or name == "manifest.json":
            raise ValueError(f"output {name!r} written twice or reserved")
        d = self.directory / name
        d.mkdir()
        self.file_dirs.append(name)
        return d

    def checkpoint_dir(self) -> Path:
        """A directory for resumable state that outlives a killed run (same key = same
        directory): a stage that checkpoints there continues where the last attempt stopped.
        The engine removes it once the entry is published; it is not part of the entry."""
        if self._checkpoint_dir is None:
            raise RuntimeError("this writer has no checkpoint directory (not run by the engine)")
        self._checkpoint_dir.mkdir(parents=True, exist_ok=True)
        return self._checkpoint_dir

    def progress(self, fraction: float, text: str) -> None:
        """Report how far a long stage is (0..1) and a short note (e.g. "epoch 12/30, val ADE
        3.1 cm, ETA 2 min"); the runner shows it beside the stage's progress bar."""
        d = self.checkpoint_dir()
        tmp = d / f".progress.{os.getpid()}.tmp"
        tmp.write_text(json.dumps({"fraction": float(fraction), "text": str(text), "time": time.time()}))
        os.replace(tmp, d / PROGRESS_FILE)

    def finish(self) -> dict[str, list]:
        """Flush open streams, write the group attributes; return {file: [size, crc32c]}
        of everything written."""
        for s in self._streams:
            s.close()
        self._group.attrs.update(self.attrs)
        written = dict(sorted(self._store.written.items()))
        for name, a in self.arrays.items():  # every chunk is written (write_empty_chunks): check them all
            expected = math.prod(math.ceil(n / c) for n, c in zip(a["shape"], a["chunks"])) if all(a["shape"]) else 0
            got = sum(1 for k in written if k.startswith(f"{name}/c/") or k == f"{name}/c")
            if f"{name}/zarr.json" not in written or got != expected:
                raise RuntimeError(f"array {name!r} is incomplete: {got} of {expected} chunks written")
        return written
