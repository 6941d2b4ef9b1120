"""Frame reads of entry arrays straight from their chunk files, checksum and decode in one thread.

Every array the EntryWriter makes has one layout: chunks along the first (frame) axis only, C
order, little-endian, every chunk written (the last one padded), and the codec chain bytes →
[blosc] → crc32c. For that layout a read of frames [start, stop) is, per chunk and in a small
thread pool: read the file, check its crc32c trailer while the bytes are hot in cache, then
decompress (or, uncompressed, read) straight into the output array. zarr's own pipeline checks the
same trailer but on its event-loop thread with a checksum that holds the GIL, after the bytes
have left the cache, and decodes into a temporary it then copies; this path is ~2x faster and the
checksum costs a few percent of it (`bench_read_checksum_overhead`). The files stay standard
zarr v3: any zarr reader opens and checks them. Other layouts and other selections (steps, fancy
indexing) go through zarr.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aina_pipe.engine.crc import crc32c

_POOL: ThreadPoolExecutor | None = None
_LOCAL = threading.local()


class ChunkDamage(Exception):
    """A chunk file that is missing, has the wrong size or fails its crc32c (message: which)."""


_PIECE = 256 << 10  # bytes read and checksummed at a time: well inside a core's L2


@dataclass(frozen=True)
class FrameChunks:
    """Where and how an array's chunks lie: `directory/c/<i>/0/...`, `chunk` frames each."""

    directory: Path
    shape: tuple[int, ...]
    dtype: np.dtype
    chunk: int
    compressed: bool   # blosc between the bytes and the crc32c
    checksummed: bool  # a 4-byte little-endian crc32c trailer (entries before the codec have none)

    @classmethod
    def of(cls, array, directory: Path) -> "FrameChunks | None":
        """The layout of zarr `array` stored in `directory`, or None if it is not the writer's."""
        from zarr.codecs import BloscCodec, BytesCodec, Crc32cCodec
        from zarr.core.chunk_grids import RegularChunkGrid
        from zarr.core.chunk_key_encodings import DefaultChunkKeyEncoding

        m = array.metadata
        if getattr(m, "zarr_format", None) != 3 or len(m.shape) < 1:
            return None
        if not (isinstance(m.chunk_grid, RegularChunkGrid) and isinstance(m.chunk_key_encoding, DefaultChunkKeyEncoding)
                and m.chunk_key_encoding.separator == "/"):
            return None
        chunks = tuple(m.chunk_grid.chunk_shape)
        dtype = np.dtype(array.dtype)
        if chunks[1:] != tuple(m.shape[1:]) or 0 in chunks or dtype.kind not in "biufc" or dtype.str[0] not in "<|":
            return None
        codecs = list(m.codecs)
        if not codecs or not isinstance(codecs[0], BytesCodec):
            return None
        if codecs[0].endian is not None and codecs[0].endian.value != "little":
            return None
        rest = codecs[1:]
        checksummed = bool(rest) and isinstance(rest[-1], Crc32cCodec)
        rest = rest[:-1] if checksummed else rest
        compressed = len(rest) == 1 and isinstance(rest[0], BloscCodec)
        if rest and not compressed:
            return None
        return cls(Path(directory), tuple(m.shape), dtype, chunks[0], compressed, checksummed)

    def file(self, i: int) -> Path:
        return self.directory.joinpath("c", str(i), *("0" for _ in self.shape[1:]))

    @property
    def frame_bytes(self) -> int:
        return int(np.prod(self.shape[1:], dtype=np.int64)) * self.dtype.itemsize

    def read(self, start: int, stop: int) -> np.ndarray:
        """Frames [start, stop) (0 <= start <= stop <= shape[0]) as a new array."""
        out = np.empty((stop - start, *self.shape[1:]), self.dtype)
        if stop <= start:
            return out
        first, last = start // self.chunk, (stop - 1) // self.chunk
        tasks = [(i, max(start, i * self.chunk), min(stop, (i + 1) * self.chunk)) for i in range(first, last + 1)]
        flat = out.reshape(len(out), -1).view(np.uint8)
        if len(tasks) == 1:
            self._read_chunk(flat, start, *tasks[0])
        else:
            list(_pool().map(lambda t: self._read_chunk(flat, start, *t), tasks))
        return out

    def _read_chunk(self, flat: np.ndarray, start: int, i: int, a: int, b: int) -> None:
        """Chunk i's frames [a, b) into rows [a - start, b - start) of `flat` (frames x bytes)."""
        chunk_bytes = self.chunk * self.frame_bytes
        whole = a == i * self.chunk and b == (i + 1) * self.chunk
        dest = flat[a - start:b - start].reshape(-1)
        path = self.file(i)
        try:
            with open(path, "rb", buffering=0) as f:
                body_len = os.fstat(f.fileno()).st_size - (4 if self.checksummed else 0)
                if not self.compressed and body_len != chunk_bytes:
                    raise ChunkDamage(f"{self._key(path)} has the wrong size")
                body = dest if whole and not self.compressed else _scratch(max(body_len, 0))
                self._read_checked(f, memoryview(body), path)
        except FileNotFoundError:
            raise ChunkDamage(f"{self._key(path)} is missing") from None
        if whole and not self.compressed:
            return
        if self.compressed:
            from numcodecs import blosc

            try:
                if _blosc_sizes(memoryview(body)) != (chunk_bytes, len(body)):
                    raise ChunkDamage(f"{self._key(path)} decompresses to the wrong size")
                if whole:
                    blosc.decompress(body, dest)
                    return
                body = np.frombuffer(blosc.decompress(body), np.uint8)
            except (RuntimeError, ValueError) as exc:
                raise ChunkDamage(f"{self._key(path)} does not decompress ({exc})") from None
        offset = (a - i * self.chunk) * self.frame_bytes
        dest[:] = body[offset:offset + len(dest)]

    def _read_checked(self, f, view: memoryview, path: Path) -> None:
        """The rest of file `f` into `view` (exactly: its body) and then its trailer, the body
        checksummed in pieces while each is in cache."""
        got, crc = 0, 0
        while got < len(view):
            n = f.readinto(view[got:got + _PIECE])
            if not n:
                break
            if self.checksummed:
                crc = crc32c(view[got:got + n], crc)
            got += n
        tail = f.read(5)
        if got != len(view) or len(tail) != (4 if self.checksummed else 0):
            raise ChunkDamage(f"{self._key(path)} has the wrong size")
        if self.checksummed and crc.to_bytes(4, "little") != tail:
            raise ChunkDamage(f"{self._key(path)} fails its crc32c checksum")

    def _key(self, path: Path) -> str:
        """The chunk's name in the entry, e.g. depth/c/3/0/0."""
        return f"{self.directory.name}/{path.relative_to(self.directory)}"


def _scratch(nbytes: int) -> np.ndarray:
    """This thread's reusable read buffer, `nbytes` long (no page faults on every chunk)."""
    buf = getattr(_LOCAL, "buf", None)
    if buf is None or len(buf) < nbytes:
        _LOCAL.buf = buf = np.empty(max(nbytes, 1 << 20), np.uint8)
    return buf[:nbytes]


def _blosc_sizes(frame: memoryview) -> tuple[int, int]:
    """(uncompressed, compressed) bytes from a blosc frame's 16-byte header."""
    if len(frame) < 16:
        return -1, len(frame)
    return int.from_bytes(frame[4:8], "little"), int.from_bytes(frame[12:16], "little")


def frame_range(selection, shape: tuple[int, ...]) -> tuple[int, int, bool] | None:
    """(start, stop, drop_first_axis) if `selection` picks whole frames [start, stop) — `:`, `a:b`,
    `...`, an int, or those followed by full slices — else None (zarr handles it)."""
    sel = selection if isinstance(selection, tuple) else (selection,)
    if sel and sel[-1] is Ellipsis:
        sel = sel[:-1]
    frames = shape[0]
    head, tail = (sel[0], sel[1:]) if sel else (slice(None), ())
    if len(tail) >= len(shape) or not all(isinstance(s, slice) and s == slice(None) for s in tail):
        return None
    if head is Ellipsis:
        return 0, frames, False
    if isinstance(head, slice):
        if head.step not in (None, 1):
            return None
        start, stop, _ = head.indices(frames)
        return start, max(start, stop), False
    if isinstance(head, (int, np.integer)) and not isinstance(head, bool) and len(shape) > 1:  # 1-D: zarr's scalar
        i = int(head) + frames if head < 0 else int(head)
        return (i, i + 1, True) if 0 <= i < frames else None
    return None


def _pool() -> ThreadPoolExecutor:
    """A few threads shared by every read: file reads, crc32c and blosc release the GIL."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max(2, min(4, os.cpu_count() or 2)), thread_name_prefix="aina-read")
    return _POOL
