"""The VRS container: a completeness check of the record chain, and opening a recording with
``projectaria_tools`` (imported inside the functions, so importing this module is cheap).

Truncated files: VRS itself silently drops records past the end of a cut file (it logs "N records
are beyond the end of the file" to stderr and carries on), so a truncated recording would
otherwise just look shorter. Before opening a VRS file :func:`open_vrs` therefore walks its record
chain (every record header stores its own size and its predecessor's size, see vrs/FileFormat.h)
and refuses files whose last record runs past the end or whose chain is broken. Limitation: a file
cut exactly on a record boundary is indistinguishable from a shorter complete recording by this
check.
"""
from __future__ import annotations

import mmap
import os
import struct
from pathlib import Path

import numpy as np

from .errors import RecordingError

_VRS_MAGIC = (b"Visi", b"onRe", b"cord")  # FileHeader.magicHeader1/2/3
_VRS_MIN_HEADER = 80  # sizeof(vrs::FileFormat::FileHeader) in format version 2/3


def check_vrs_file(vrs_path: str | os.PathLike[str]) -> int:
    """Check that ``vrs_path`` is a complete VRS container; return its record count.

    Reads only the record headers (the linked list of record sizes), not the
    payloads, so this costs one pass over the record headers and no decoding.

    Raises:
        RecordingError: file missing, empty, not a VRS file, truncated, or with
            a broken record chain.
    """
    path = Path(vrs_path)
    if not path.exists():
        raise RecordingError(path, "file not found")
    if not path.is_file():
        raise RecordingError(path, "not a regular file")
    size = path.stat().st_size
    if size == 0:
        raise RecordingError(path, "file is empty (0 bytes), not a VRS recording")
    if size < _VRS_MIN_HEADER:
        raise RecordingError(
            path, f"file is {size} bytes, too short for a VRS file header ({_VRS_MIN_HEADER} bytes)"
        )
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
        if (m[0:4], m[4:8], m[72:76]) != _VRS_MAGIC:
            raise RecordingError(path, "not a VRS file (bad magic bytes in the file header)")
        header_size, record_header_size = struct.unpack_from("<II", m, 16)
        index_offset, description_offset = struct.unpack_from("<qq", m, 24)
        if header_size < _VRS_MIN_HEADER or record_header_size < 8 or header_size > size:
            raise RecordingError(
                path,
                f"corrupt VRS file header (header size {header_size}, "
                f"record header size {record_header_size}, file size {size})",
            )
        for name, off in (("index", index_offset), ("description", description_offset)):
            if off >= size:
                raise RecordingError(
                    path,
                    f"VRS file is truncated: its {name} record should be at byte {off:,} "
                    f"but the file ends at byte {size:,}",
                )
        offset, previous, count = header_size, 0, 0
        unpack = struct.Struct("<II").unpack_from
        while offset < size:
            if offset + record_header_size > size:
                raise RecordingError(
                    path,
                    f"VRS file is truncated: record #{count} at byte {offset:,} has only "
                    f"{size - offset} of its {record_header_size} header bytes",
                )
            record_size, previous_size = unpack(m, offset)
            if previous_size != previous or record_size < record_header_size:
                raise RecordingError(
                    path,
                    f"VRS file is corrupt: the record chain is broken at byte {offset:,} "
                    f"(record #{count}: size {record_size}, previous size {previous_size}, "
                    f"expected previous size {previous})",
                )
            if offset + record_size > size:
                missing = offset + record_size - size
                raise RecordingError(
                    path,
                    f"VRS file is truncated: record #{count} at byte {offset:,} needs "
                    f"{record_size:,} bytes but the file ends at byte {size:,} "
                    f"({missing:,} bytes missing)",
                )
            previous = record_size
            offset += record_size
            count += 1
    return count


def open_vrs(vrs_path: str | os.PathLike[str], check_integrity: bool = True):
    """Open a VRS file with projectaria_tools (after :func:`check_vrs_file` when ``check_integrity``),
    turning every failure into RecordingError."""
    path = Path(vrs_path)
    if check_integrity:
        check_vrs_file(path)
    elif not path.is_file():
        raise RecordingError(path, "file not found")
    from projectaria_tools.core import data_provider

    try:
        provider = data_provider.create_vrs_data_provider(str(path))
    except Exception as exc:  # pybind raises RuntimeError for unreadable configuration records
        raise RecordingError(path, f"projectaria_tools cannot read it: {exc}") from exc
    if provider is None:
        raise RecordingError(path, "projectaria_tools cannot open it as a VRS recording")
    return provider


def stream_labels(provider) -> list[str]:
    """The labels of every stream in the VRS file, sorted."""
    return sorted(
        lab for sid in provider.get_all_streams() if (lab := provider.get_label_from_stream_id(sid))
    )


def image_stream(provider, path: Path, label: str):
    """(stream id, (N,) int64 capture timestamps on the device clock, ns) of the image stream
    ``label``, checked: present, an image stream, not empty, strictly increasing."""
    from projectaria_tools.core.sensor_data import SensorDataType, TimeDomain

    sid = provider.get_stream_id_from_label(label)
    if sid is None:
        raise RecordingError(
            path, f"no '{label}' stream in the VRS file (streams: {', '.join(stream_labels(provider))})"
        )
    if provider.get_sensor_data_type(sid) != SensorDataType.IMAGE:
        raise RecordingError(path, f"stream '{label}' is not an image stream")
    ts = np.asarray(provider.get_timestamps_ns(sid, TimeDomain.DEVICE_TIME), dtype=np.int64)
    if ts.size == 0:
        raise RecordingError(path, f"stream '{label}' has no frames")
    if np.any(np.diff(ts) <= 0):
        raise RecordingError(path, f"stream '{label}' has non-increasing capture timestamps")
    return sid, ts


def measured_rate(ts: np.ndarray) -> float:
    """Frame rate (Hz) from the median spacing of the timestamps ``ts`` (ns); NaN for one frame."""
    return float(1e9 / np.median(np.diff(ts))) if ts.size > 1 else float("nan")
