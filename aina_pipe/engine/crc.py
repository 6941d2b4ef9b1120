"""crc32c, the checksum of every chunk and every manifest file (Castagnoli, as zarr's crc32c codec).

The `crc32c` package computes it in hardware and releases the GIL, so chunks are checked and
written in parallel threads; google-crc32c (what zarr's own codec uses) holds the GIL.
"""
from __future__ import annotations


def crc32c(data, value: int = 0) -> int:
    """crc32c of a bytes-like object, continuing from `value` (the crc32c of what came before)."""
    import crc32c as _crc32c

    return _crc32c.crc32c(data, value)
