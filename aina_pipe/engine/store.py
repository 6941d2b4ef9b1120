"""The content-addressed entry store on a local disk.

An entry is a Zarr v3 group at `objects/<stage>/<key[:2]>/<key>/` with a
`manifest.json` that lists every file with its size and crc32c. Entries are
written under `staging/<uuid>/`, sealed (checksums, then the manifest), and
published with one atomic directory rename; readers trust only directories that
hold a manifest. See layout.py for the whole tree.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import socket
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from aina_pipe.engine.layout import CacheLayout

MANIFEST_FORMAT = 1
_STAGING_LOCKS: dict[str, int] = {}  # staging dir -> fd holding its flock, in this process


def _release_staging_lock(staging: Path) -> None:
    fd = _STAGING_LOCKS.pop(str(staging), None)
    if fd is not None:
        Path(f"{staging}.lock").unlink(missing_ok=True)
        os.close(fd)


def _is_locked(staging: Path) -> bool:
    """Whether a live process holds the staging dir's lock."""
    if str(staging) in _STAGING_LOCKS:
        return True
    try:
        fd = os.open(f"{staging}.lock", os.O_WRONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def exchange_dirs(a: Path, b: Path) -> bool:
    """Swap two directories in one atomic step (Linux renameat2 RENAME_EXCHANGE), so a replaced
    entry is never absent; False where the system or filesystem cannot."""
    import ctypes
    import errno

    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(code, os.strerror(code), str(a), None, str(b))


class CorruptEntry(RuntimeError):
    """An entry whose files do not match its manifest."""


def file_crc32c(path: Path, block: int = 1 << 24) -> str:
    import google_crc32c

    crc = 0
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            crc = google_crc32c.extend(crc, chunk)
    return f"{crc:08x}"


def checksum_tree(root: Path, skip: tuple[str, ...] = (CacheLayout.MANIFEST,)) -> dict[str, list]:
    """{relative posix path: [size, crc32c]} of every file below `root`."""
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = Path(dirpath) / f
            rel = p.relative_to(root).as_posix()
            if rel in skip:
                continue
            out[rel] = [p.stat().st_size, file_crc32c(p)]
    return dict(sorted(out.items()))


def _manifest_checksum(body: dict) -> str:
    from aina_pipe.engine.keys import canonical_json
    import hashlib

    return hashlib.sha256(canonical_json({k: v for k, v in body.items() if k != "checksum"}).encode()).hexdigest()


def write_json_atomic(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=str))
    os.replace(tmp, path)


def read_json(path: Path | str) -> dict | None:
    try:
        with open(path, "rb") as fh:
            return json.loads(fh.read())
    except (OSError, ValueError):
        return None


def strict_store(path: Path):
    """A read-only zarr store over a published entry that raises on a missing chunk
    (every chunk of an entry is written, so a missing one means damage, never zeros)."""
    from zarr.storage import LocalStore

    class StrictStore(LocalStore):
        async def get(self, key, prototype, byte_range=None):
            value = await super().get(key, prototype, byte_range)
            if value is None and "/c/" in f"/{key}":
                raise CorruptEntry(f"{path}: chunk {key} is missing")
            return value

    return StrictStore(str(path), read_only=True)


@dataclass(frozen=True)
class EntryRef:
    stage: str
    key: str


class Entry:
    """Read-only, lazy view of a published entry: `entry["depth"]` is a zarr Array,
    `entry.attrs` the group attributes; no array data is read until sliced."""

    def __init__(self, path: Path, manifest: dict):
        self.path = path
        self.manifest = manifest
        self._group = None

    @property
    def group(self):
        if self._group is None:
            import zarr

            self._group = zarr.open_group(strict_store(self.path), mode="r")
        return self._group

    @property
    def attrs(self) -> dict:
        return dict(self.manifest.get("attrs", {}))

    def keys(self) -> list[str]:
        return list(self.manifest.get("arrays", {}))

    def __contains__(self, name: str) -> bool:
        return name in self.manifest.get("arrays", {})

    def __getitem__(self, name: str):
        if name not in self:
            raise KeyError(f"entry {self.manifest.get('stage')}/{self.manifest.get('key', '')[:12]} has no array "
                           f"{name!r}; it has {self.keys()}")
        return self.group[name]

    def files(self, name: str) -> Path:
        """A directory of file outputs (see EntryWriter.files); read-only by convention."""
        if name not in self.manifest.get("file_dirs", []):
            raise KeyError(f"entry {self.manifest.get('stage')}/{self.manifest.get('key', '')[:12]} has no file "
                           f"output {name!r}; it has {self.manifest.get('file_dirs', [])}")
        return self.path / name

    def array_attrs(self, name: str) -> dict:
        return dict(self.manifest["arrays"][name].get("attrs", {}))

    def __repr__(self) -> str:
        return f"Entry({self.manifest.get('stage')}, {self.manifest.get('key', '')[:12]}, arrays={self.keys()})"


class Store:
    """One local cache root."""

    def __init__(self, root: str | Path):
        self.layout = CacheLayout(root)
        self.root = self.layout.root

    # -- entries -------------------------------------------------------------------------
    def has_entry(self, stage: str, key: str) -> bool:
        return os.path.isfile(self.layout.manifest_str(stage, key))

    def read_manifest(self, stage: str, key: str) -> dict | None:
        m = read_json(self.layout.manifest_path(stage, key))
        if m is None or m.get("format") != MANIFEST_FORMAT or m.get("checksum") != _manifest_checksum(m):
            return None
        return m

    def open_entry(self, stage: str, key: str) -> Entry:
        manifest = self.read_manifest(stage, key)
        if manifest is None:
            raise CorruptEntry(f"{stage}/{key[:12]}: no valid manifest at {self.layout.entry_dir(stage, key)}")
        return Entry(self.layout.entry_dir(stage, key), manifest)

    def verify_entry(self, stage: str, key: str) -> list[str]:
        """Problems found by re-reading every file of an entry (empty list: intact)."""
        d = self.layout.entry_dir(stage, key)
        manifest = self.read_manifest(stage, key)
        if manifest is None:
            return [f"{stage}/{key[:12]}: manifest missing, unreadable or altered"]
        problems = []
        found = checksum_tree(d)
        for rel, (size, crc) in manifest["files"].items():
            got = found.get(rel)
            if got is None:
                problems.append(f"{stage}/{key[:12]}: file {rel} is missing")
            elif got[0] != size:
                problems.append(f"{stage}/{key[:12]}: file {rel} has {got[0]} bytes, manifest says {size}")
            elif got[1] != crc:
                problems.append(f"{stage}/{key[:12]}: file {rel} fails its checksum (crc32c {got[1]} != {crc})")
        for rel in sorted(set(found) - set(manifest["files"])):
            problems.append(f"{stage}/{key[:12]}: unexpected file {rel}")
        return problems

    def iter_entries(self) -> Iterator[EntryRef]:
        if not self.layout.objects.is_dir():
            return
        for stage_dir in sorted(self.layout.objects.iterdir()):
            for shard in sorted(p for p in stage_dir.iterdir() if p.is_dir()):
                for d in sorted(shard.iterdir()):
                    if (d / CacheLayout.MANIFEST).is_file():
                        yield EntryRef(stage_dir.name, d.name)

    def quarantine(self, stage: str, key: str) -> Path | None:
        """Move a corrupt entry out of objects/ (gc deletes it later); return where it went."""
        d = self.layout.entry_dir(stage, key)
        if not d.exists():
            return None
        dest = self.layout.staging / f"corrupt-{stage}-{key[:12]}-{uuid.uuid4().hex[:8]}"
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.rename(d, dest)
        return dest

    # -- writing -------------------------------------------------------------------------
    def new_staging_dir(self) -> Path:
        """A fresh staging dir, with `<dir>.lock` flock-ed by this process until the dir is
        published or discarded (gc never touches a locked one; a dead process's lock is free)."""
        d = self.layout.staging / uuid.uuid4().hex
        d.mkdir(parents=True)
        fd = os.open(f"{d}.lock", os.O_CREAT | os.O_WRONLY, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)
        _STAGING_LOCKS[str(d)] = fd
        return d

    def discard_staging(self, staging: Path) -> None:
        shutil.rmtree(staging, ignore_errors=True)
        _release_staging_lock(staging)

    def seal(self, staging: Path, body: dict, written: dict[str, list] | None = None) -> dict:
        """Write the manifest (the commit marker) into `staging`, listing every file with
        its size and crc32c: taken from `written` (checksums recorded while writing) where
        it covers a file at its current size, computed from disk otherwise."""
        files = {}
        for dirpath, _, names in os.walk(staging):
            for f in names:
                p = Path(dirpath) / f
                rel = p.relative_to(staging).as_posix()
                known = (written or {}).get(rel)
                files[rel] = known if known and known[0] == p.stat().st_size else [p.stat().st_size, file_crc32c(p)]
        manifest = {"format": MANIFEST_FORMAT, **body, "files": dict(sorted(files.items())),
                    "host": socket.gethostname(), "sealed_at": time.time()}
        manifest["checksum"] = _manifest_checksum(json.loads(json.dumps(manifest, default=str)))
        (staging / CacheLayout.MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True, default=str))
        return manifest

    def publish(self, staging: Path, stage: str, key: str, *, replace: bool = False) -> bool:
        """Atomically move a sealed staging dir into place. Returns False (and discards the
        staging dir) when an entry with this key already exists and `replace` is False:
        the first publish of a key wins. `replace` (--force) swaps the new entry in with one
        atomic exchange where the filesystem allows, so the key never reads as absent."""
        dest = self.layout.entry_dir(stage, key)
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            if replace and dest.is_dir() and exchange_dirs(staging, dest):  # staging now holds the old entry
                os.rename(staging, self.layout.staging / f"replaced-{uuid.uuid4().hex}")
                return True
            for _ in range(3):
                if dest.is_dir() and (replace or self.read_manifest(stage, key) is None):
                    # replacing (--force), or a leftover without a valid manifest: set it aside
                    try:
                        os.rename(dest, self.layout.staging / f"replaced-{uuid.uuid4().hex}")
                    except FileNotFoundError:
                        pass
                    replace = False
                try:
                    os.rename(staging, dest)
                    return True
                except OSError:
                    if not dest.is_dir():
                        raise
                    if self.read_manifest(stage, key) is not None:  # another publish of this key won
                        shutil.rmtree(staging, ignore_errors=True)
                        return False
            raise OSError(f"could not publish {stage}/{key[:12]}: {dest} keeps reappearing without a manifest")
        finally:
            _release_staging_lock(staging)
            for old in self.layout.staging.glob("replaced-*"):
                if not _is_locked(old):
                    shutil.rmtree(old, ignore_errors=True)

    # -- refs and failures ----------------------------------------------------------------
    def read_ref(self, task: str, stage: str, item: str) -> dict | None:
        return read_json(self.layout.ref_str(task, stage, item))

    def write_ref(self, task: str, stage: str, item: str, ref: dict) -> None:
        write_json_atomic(self.layout.ref_path(task, stage, item), ref)

    def read_failure(self, task: str, stage: str, item: str) -> dict | None:
        return read_json(self.layout.failure_str(task, stage, item))

    def write_failure(self, task: str, stage: str, item: str, failure: dict) -> None:
        write_json_atomic(self.layout.failure_path(task, stage, item), failure)

    def clear_failure(self, task: str, stage: str, item: str) -> None:
        try:
            os.unlink(self.layout.failure_str(task, stage, item))
        except FileNotFoundError:
            pass

    def iter_refs(self) -> Iterator[tuple[str, str, str, dict]]:
        """(task, stage, item, ref) for every ref in the cache."""
        base = self.layout.refs_dir()
        if not base.is_dir():
            return
        for path in sorted(base.glob("*/*/*.json")):
            ref = read_json(path)
            if ref and "key" in ref:
                yield path.parts[-3], path.parts[-2], path.stem, ref

    # -- garbage collection ---------------------------------------------------------------
    def gc(self, *, grace_seconds: float = 3600.0, dry_run: bool = False) -> list[tuple[str, Path, int]]:
        """Remove staging leftovers and entries no ref points to (a ref's current key and its
        few recent ones count), if older than the grace period. Returns (reason, path, bytes)
        for everything removed (or, dry, removable)."""
        now = time.time()
        removed = []

        def size_of(p: Path) -> int:
            return sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) if p.is_dir() else p.stat().st_size

        def drop(reason: str, p: Path) -> None:
            removed.append((reason, p, size_of(p)))
            if dry_run:
                return
            if p.is_dir():  # out of objects/ in one rename, then delete: never a half-deleted entry
                aside = self.layout.staging / f"gc-{uuid.uuid4().hex}"
                self.layout.staging.mkdir(parents=True, exist_ok=True)
                os.rename(p, aside)
                shutil.rmtree(aside, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)

        if self.layout.staging.is_dir():
            for p in sorted(self.layout.staging.iterdir()):
                if p.suffix == ".lock" or _is_locked(p) or now - p.stat().st_mtime < grace_seconds:
                    continue
                drop("staging leftover", p)
                Path(f"{p}.lock").unlink(missing_ok=True)
            for lock in self.layout.staging.glob("*.lock"):
                if not Path(str(lock)[:-5]).exists() and not _is_locked(Path(str(lock)[:-5])):
                    lock.unlink(missing_ok=True)
        locks = self.root / "locks"
        for p in sorted(locks.glob("*/*.lease")) if locks.is_dir() else []:
            if now - p.stat().st_mtime >= max(grace_seconds, 120.0):  # live holders refresh theirs every few s
                drop("abandoned lease", p)
        reachable = {(stage, k) for _, stage, _, ref in self.iter_refs() for k in (ref["key"], *ref.get("recent", ()))}
        if self.layout.objects.is_dir():
            for stage_dir in sorted(self.layout.objects.iterdir()):
                for shard in sorted(p for p in stage_dir.iterdir() if p.is_dir()):
                    for d in sorted(shard.iterdir()):
                        if (stage_dir.name, d.name) in reachable:
                            continue
                        marker = d / CacheLayout.MANIFEST
                        age = now - (marker.stat().st_mtime if marker.exists() else d.stat().st_mtime)
                        if age >= grace_seconds:
                            drop("unreachable from refs" if marker.exists() else "entry without manifest", d)
        return removed

