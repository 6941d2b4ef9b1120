"""The byte stream between our venv and LeRobot's: a sequence of ``.npy`` records.

Each record is one array in NumPy's ``.npy`` format; a message (a JSON-able dict) travels as a
uint8 array of its UTF-8 JSON.  The exporter sends a ``dataset`` message, then per episode an
``episode`` message followed by one array per frame feature (in the message's ``arrays`` order,
each (T, ...) for the episode's T frames), then ``end``.  Only NumPy and the standard library
are used: both venvs import this module.
"""
from __future__ import annotations

import json

import numpy as np
from numpy.lib import format as fmt


def send_message(stream, message: dict) -> None:
    """Write ``message`` (JSON-able) as one record."""
    send_array(stream, np.frombuffer(json.dumps(message).encode(), np.uint8))


def send_array(stream, array: np.ndarray) -> None:
    """Write ``array`` as one record (NumPy's own writer wants a seekable file; a pipe is not)."""
    a = np.ascontiguousarray(array)
    if a.dtype.hasobject:
        raise TypeError(f"cannot send an object array ({a.dtype})")
    fmt.write_array_header_1_0(stream, fmt.header_data_from_array_1_0(a))
    stream.write(memoryview(a.reshape(-1)).cast("B"))


def read_array(stream) -> np.ndarray:
    """The next record as an array."""
    version = fmt.read_magic(stream)
    shape, fortran, dtype = (fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0)(stream)
    buf = bytearray(int(np.prod(shape, dtype=np.int64)) * dtype.itemsize)
    view, got = memoryview(buf), 0
    while got < len(buf):
        n = stream.readinto(view[got:])
        if not n:
            raise EOFError(f"the stream ended {len(buf) - got} bytes into an array of {len(buf)}")
        got += n
    a = np.frombuffer(buf, dtype)
    return a.reshape(shape[::-1]).T if fortran else a.reshape(shape)


def read_message(stream) -> dict:
    """The next record as a message."""
    return json.loads(read_array(stream).tobytes().decode())
