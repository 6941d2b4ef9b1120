"""Errors raised by the recording readers in :mod:`aina_pipe.sources`."""

from __future__ import annotations

import os

__all__ = ["RecordingError"]


class RecordingError(ValueError):
    """A recording (or one of its side files) is missing, unreadable or unusable.

    The message always starts with the path of the offending file, then says
    what was wrong with it, e.g.::

        /data/run3.vrs: VRS file is truncated: the record at byte 994,448 needs
        45,258 bytes but the file ends at byte 994,573 (45,133 bytes missing)

    ``path`` and ``problem`` are kept as attributes so callers (the engine's
    error report, a CLI) can show them separately.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self):  # keep it picklable (Dask ships exceptions between processes)
        return (type(self), (self.path, self.problem))
