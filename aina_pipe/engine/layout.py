"""On-disk layout of a cache root, defined in one place.

    aina-cache.json                    the marker: this directory is an aina cache ({"format": 1, ...});
                                       written when the cache is created, required by gc and verify
    objects/<stage>/<key[:2]>/<key>/   one Zarr v3 group per entry, manifest.json inside
    staging/<uuid>/                    entries being written (garbage after a crash)
    refs/<task>/<stage>/<item>.json    last successful key (+ its key record) per item
    failures/<task>/<stage>/<item>.json last failure of an item, removed on success
    ledger/<run_id>.parquet            one row per stage execution
    logs/<run_id>/<stage>/<item>.log   tracebacks of failed executions
    locks/<stage>/<key>.lease          who is computing an entry right now (lease.py)
    checkpoints/<stage>/<key>/         a long stage's resumable state (e.g. training), kept across
                                       a killed run, removed once the entry is published
    memo/                              memoised source hashes and code fingerprints
    inspect/<task>/<stage>-<item>.rrd  recordings written by `aina inspect`
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
_KEY = re.compile(r"^[0-9a-f]{64}$")


class InvalidName(ValueError):
    """A stage, item, task or key name that could escape the cache root."""


class NotACache(ValueError):
    """A cache directory that is not one: a file, or a non-empty folder without the marker."""


@functools.lru_cache(maxsize=65536)
def check_name(kind: str, name: str) -> str:
    """Return `name` if it is a safe path component, else raise InvalidName."""
    if not isinstance(name, str) or not _NAME.match(name) or ".." in name:
        raise InvalidName(
            f"invalid {kind} name {name!r}: use letters, digits, '.', '_' or '-' "
            "(at most 128 characters, not starting with '.' or '-', no '..')"
        )
    return name


@functools.lru_cache(maxsize=65536)
def check_key(key: str) -> str:
    if not isinstance(key, str) or not _KEY.match(key):
        raise InvalidName(f"invalid cache key {key!r}: expected 64 lowercase hex digits")
    return key


class CacheLayout:
    """Paths inside one cache root. Every path handed out is validated."""

    MANIFEST = "manifest.json"
    MARKER = "aina-cache.json"
    FORMAT = 1  # of the whole layout, recorded in the marker
    TOP_LEVEL = frozenset({MARKER, "objects", "staging", "refs", "failures", "ledger", "logs", "locks",
                           "checkpoints", "memo", "inspect"})

    def __init__(self, root: str | Path):
        self.root = Path(root).expanduser().resolve()
        self._root = str(self.root)

    @property
    def marker(self) -> Path:
        return self.root / self.MARKER

    @property
    def objects(self) -> Path:
        return self.root / "objects"

    @property
    def staging(self) -> Path:
        return self.root / "staging"

    @property
    def ledger(self) -> Path:
        return self.root / "ledger"

    @property
    def memo(self) -> Path:
        return self.root / "memo"

    def entry_dir(self, stage: str, key: str) -> Path:
        check_name("stage", stage)
        check_key(key)
        return self.objects / stage / key[:2] / key

    def manifest_path(self, stage: str, key: str) -> Path:
        return Path(self.manifest_str(stage, key))

    def manifest_str(self, stage: str, key: str) -> str:
        """The manifest's path as a string: the hot path of a cached check (no Path objects)."""
        check_name("stage", stage)
        check_key(key)
        return f"{self._root}/objects/{stage}/{key[:2]}/{key}/{self.MANIFEST}"

    def lease_path(self, stage: str, key: str) -> Path:
        return self.root / "locks" / check_name("stage", stage) / f"{check_key(key)}.lease"

    def checkpoint_dir(self, stage: str, key: str) -> Path:
        return self.root / "checkpoints" / check_name("stage", stage) / check_key(key)

    def ref_path(self, task: str, stage: str, item: str) -> Path:
        return Path(self.ref_str(task, stage, item))

    def ref_str(self, task: str, stage: str, item: str) -> str:
        return f"{self._root}/refs/{check_name('task', task)}/{check_name('stage', stage)}/{check_name('item', item)}.json"

    def refs_dir(self) -> Path:
        return self.root / "refs"

    def failure_path(self, task: str, stage: str, item: str) -> Path:
        return Path(self.failure_str(task, stage, item))

    def failure_str(self, task: str, stage: str, item: str) -> str:
        return f"{self._root}/failures/{check_name('task', task)}/{check_name('stage', stage)}/{check_name('item', item)}.json"

    def log_path(self, run_id: str, stage: str, item: str) -> Path:
        return self.root / "logs" / check_name("run", run_id) / check_name("stage", stage) / f"{check_name('item', item)}.log"
