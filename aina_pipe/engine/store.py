"""The content-addressed entry store on a local disk.

An entry is a Zarr v3 group at `objects/<stage>/<key[:2]>/<key>/` with a
`manifest.json` that lists every file with its size and crc32c. Entries are
written under `staging/<uuid>/`, sealed (checksums, then the manifest), and
published with one atomic directory rename; readers trust only directories that
hold a manifest. A root is a cache only when it holds the marker `aina-cache.json`
(Store._open writes it into a new cache; gc refuses a root without it). See layout.py for the
whole tree.

Reading checks as it goes: opening an entry stats every file against the manifest,
metadata must match its manifest crc32c, and zarr checks each chunk's crc32c codec
(entries written before it had none). Damage raises CorruptEntry naming the entry and
sets the entry aside in quarantine/, so the next run recomputes it.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import functools
import json
import math
import os
import shutil
import socket
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from aina_pipe.engine.layout import CacheLayout, InvalidName, NotACache, check_key, check_name
from aina_pipe.engine.tier import Tier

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


def _children(d: Path, links: list[Path]) -> list[Path]:
    """The sorted children of the real directory `d`, symlinks left out (appended to `links`, never
    followed; so is `d` when it is one). [] when `d` is missing or not a directory."""
    if d.is_symlink():
        links.append(d)
        return []
    try:
        with os.scandir(d) as it:
            entries = sorted(it, key=lambda e: e.name)
    except (FileNotFoundError, NotADirectoryError):
        return []
    kids: list[Path] = []
    for e in entries:
        (links if e.is_symlink() else kids).append(Path(e.path))
    return kids


def _tree_bytes(p: Path) -> int:
    """Bytes of a file, or of the files below a directory, without following symlinks."""
    if p.is_symlink() or not p.is_dir():
        return p.lstat().st_size
    return sum(os.lstat(os.path.join(d, f)).st_size for d, _, files in os.walk(p) for f in files)


def _is_entry_name(stage: str, key: str) -> bool:
    try:
        check_name("stage", stage)
        check_key(key)
    except InvalidName:
        return False
    return True


def _is_empty(d: Path) -> bool:
    with os.scandir(d) as it:
        return next(it, None) is None


def _write_marker(layout: CacheLayout) -> None:
    """Create the root and its marker (when two processes race, the first marker stands)."""
    layout.root.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(layout.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return
    with os.fdopen(fd, "w") as fh:
        json.dump({"format": CacheLayout.FORMAT, "created_at": time.time(), "host": socket.gethostname()}, fh)


class CorruptEntry(RuntimeError):
    """An entry whose files do not match its manifest."""


class _StoreDamage(CorruptEntry):
    """Damage the zarr store finds (Entry.checked names the entry and array)."""


def file_crc32c(path: Path, block: int = 1 << 24) -> str:
    from aina_pipe.engine.crc import crc32c

    crc = 0
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            crc = crc32c(chunk, crc)
    return f"{crc:08x}"


def manifest_checksum(body: dict) -> str:
    """The checksum a sealed manifest carries: sha256 of its canonical JSON, the checksum field left out."""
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


def _canonical_float(text: str):
    """A JSON number as keys.canonical has it (an integral float is an int, inf a string)."""
    v = float(text)
    if math.isinf(v):
        return "Infinity" if v > 0 else "-Infinity"
    return int(v) if v.is_integer() and abs(v) < 2**63 else v


def _manifest_checksum_of(raw: bytes) -> str | None:
    """manifest_checksum of the manifest serialised as `raw`, or None if it is not a JSON object.
    Parsing with canonical's number rules gives canonical's value at C speed (JSON keys are
    strings, so nothing else differs): the cached path checks every manifest this way."""
    try:
        body = json.loads(raw, parse_float=_canonical_float, parse_constant=str)
    except ValueError:
        return None
    if not isinstance(body, dict):
        return None
    body.pop("checksum", None)
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _valid_manifest(m, raw: bytes | None = None) -> bool:
    """Whether `m` is a sealed manifest whose checksum holds (`raw`: its bytes, the faster check)."""
    if not (isinstance(m, dict) and m.get("format") == MANIFEST_FORMAT and isinstance(m.get("files"), dict)):
        return False
    return m.get("checksum") == (manifest_checksum(m) if raw is None else _manifest_checksum_of(raw))


def file_problems(base: str, files: dict, content: bool = False) -> list[str]:
    """Missing or resized files of the manifest `files` under `base` (a path ending in '/'), one
    stat each; with `content`, also files whose crc32c is not the manifest's (every byte read)."""
    problems = []
    for rel, (size, crc) in files.items():
        try:
            got = os.stat(base + rel).st_size
        except OSError:
            problems.append(f"file {rel} is missing")
            continue
        if got != size:
            problems.append(f"file {rel} has {got} bytes, manifest says {size}")
        elif content and (actual := file_crc32c(Path(base + rel))) != crc:
            problems.append(f"file {rel} fails its checksum (crc32c {actual} != {crc})")
    return problems


def _relative_files(root: Path) -> list[str]:
    """Every file below `root` as a relative posix path, the manifest left out."""
    out = [(Path(d) / f).relative_to(root).as_posix() for d, _, files in os.walk(root) for f in files]
    return [rel for rel in out if rel != CacheLayout.MANIFEST]


def brief(problems: list[str], n: int = 3) -> str:
    """The first few problems on one line."""
    more = f" (and {len(problems) - n} more)" if len(problems) > n else ""
    return "; ".join(problems[:n]) + more


def _aside(moved: Path | None) -> str:
    """The end of a damage error: where the entry went, when it could be set aside."""
    return f"; set aside as {moved}, the next run recomputes it" if moved else ""


def strict_store(path: Path, files: dict):
    """A read-only zarr store over a published entry: a missing chunk or listed file raises
    (every chunk of an entry is written, so a missing one means damage, never zeros), and
    metadata must match its size and crc32c in the manifest `files`."""
    from aina_pipe.engine.crc import crc32c
    from zarr.storage import LocalStore

    class StrictStore(LocalStore):
        async def get(self, key, prototype, byte_range=None):
            value = await super().get(key, prototype, byte_range)
            if value is None and (key in files or "/c/" in f"/{key}"):
                raise _StoreDamage(f"{key} is missing")
            if value is not None and byte_range is None and key.rpartition("/")[2] == "zarr.json":
                got = [len(value), f"{crc32c(value.to_bytes()):08x}"]
                if got != files.get(key):
                    raise _StoreDamage(f"{key} does not match the manifest (size, crc32c {got} != {files.get(key)})")
            return value

    return StrictStore(str(path), read_only=True)


@dataclass(frozen=True)
class EntryRef:
    stage: str
    key: str


class _Guarded:
    """An array method or indexer (`oindex`, ...) whose reads go through Entry.checked."""

    def __init__(self, target, entry: "Entry", name: str):
        self._target, self._entry, self._name = target, entry, name

    def __getitem__(self, selection):
        with self._entry.checked(self._name):
            return self._target[selection]

    def __call__(self, *args, **kwargs):
        with self._entry.checked(self._name):
            return self._target(*args, **kwargs)


class EntryArray(_Guarded):
    """A zarr Array of an entry: a read that finds damage raises CorruptEntry. Reads of whole
    frames (`a[:]`, `a[i]`, `a[i:j]`) go straight to the chunk files (engine/chunk_read.py)."""

    def __init__(self, target, entry: "Entry", name: str):
        super().__init__(target, entry, name)
        from aina_pipe.engine.chunk_read import FrameChunks

        self._chunks = FrameChunks.of(target, entry.path / name)

    def __getitem__(self, selection):
        from aina_pipe.engine.chunk_read import frame_range

        frames = frame_range(selection, self._target.shape) if self._chunks else None
        with self._entry.checked(self._name):
            if frames is None:
                return self._target[selection]
            start, stop, drop = frames
            out = self._chunks.read(start, stop)
            return out.reshape(out.shape[1:]) if drop else out

    def __array__(self, dtype=None, copy=None):
        out = self[...] if self._target.ndim else self._target[...]
        return out if dtype is None else out.astype(dtype, copy=False)

    def __getattr__(self, attr: str):
        if attr.startswith("__"):  # e.g. pickle's __setstate__ lookup before _target is set
            raise AttributeError(attr)
        value = getattr(self._target, attr)
        if attr in ("oindex", "vindex", "blocks") or callable(value):
            return _Guarded(value, self._entry, self._name)
        return value

    def __repr__(self) -> str:
        t = self._target
        return f"EntryArray({self._entry.label}, {self._name!r}, shape={t.shape}, dtype={t.dtype})"


class Entry:
    """Read-only, lazy view of a published entry: `entry["depth"]` is a zarr Array (as an
    EntryArray), `entry.attrs` the group attributes; no array data is read until sliced."""

    def __init__(self, path: Path, manifest: dict, on_damage=None):
        self.path = path
        self.manifest = manifest
        self._group = None
        self._on_damage = on_damage  # problem -> where the entry was set aside (or None)

    @property
    def label(self) -> str:
        return f"{self.manifest.get('stage')}/{self.manifest.get('key', '')[:12]} ({self.path})"

    @property
    def group(self):
        if self._group is None:
            import zarr

            with self.checked(None):
                self._group = zarr.open_group(strict_store(self.path, self.manifest["files"]), mode="r")
        return self._group

    @contextlib.contextmanager
    def checked(self, name: str | None):
        """Damage found while reading array `name` (None: the group) raises CorruptEntry naming the
        entry and the array, and sets the entry aside so that the next run recomputes it."""
        from aina_pipe.engine.chunk_read import ChunkDamage

        try:
            yield
        except (_StoreDamage, ChunkDamage) as exc:
            raise self._damaged(name, str(exc)) from exc
        except ValueError as exc:
            if "checksum" not in str(exc):
                raise
            raise self._damaged(name, self._failing_files(name)) from exc

    def _failing_files(self, name: str | None) -> str:
        """Which files of array `name` fail their manifest crc32c (read again: on failure only)."""
        files = {rel: v for rel, v in self.manifest["files"].items() if name is None or rel.startswith(f"{name}/")}
        return brief(file_problems(f"{self.path}/", files, content=True)) or "a chunk fails its crc32c checksum"

    def _damaged(self, name: str | None, problem: str) -> CorruptEntry:
        moved = self._on_damage(problem) if self._on_damage else None
        array = f", array {name!r}" if name else ""
        return CorruptEntry(f"{self.label}{array}: {problem}{_aside(moved)}")

    @property
    def attrs(self) -> dict:
        return dict(self.manifest.get("attrs", {}))

    @property
    def timings(self) -> dict:
        """The stage's own timing figures (seconds, rates; EntryWriter.set_timings): in the manifest only."""
        return dict(self.manifest.get("timings", {}).get("stage", {}))

    def keys(self) -> list[str]:
        return list(self.manifest.get("arrays", {}))

    def __contains__(self, name: str) -> bool:
        return name in self.manifest.get("arrays", {})

    def __getitem__(self, name: str):
        if name not in self:
            raise KeyError(f"entry {self.manifest.get('stage')}/{self.manifest.get('key', '')[:12]} has no array "
                           f"{name!r}; it has {self.keys()}")
        with self.checked(name):
            return EntryArray(self.group[name], self, name)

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


class Store(Tier):
    """One local cache root, the local tier. Opening one creates the cache in a missing or empty
    directory and refuses anything else that is not a cache (see `_open`)."""

    def __init__(self, root: str | Path):
        if isinstance(root, str) and not root.strip():
            raise NotACache("the cache directory is empty: give a path")
        self.layout = CacheLayout(root)
        self.root = self.layout.root
        self.display = str(self.root)
        self._open()

    # -- the root ------------------------------------------------------------------------
    def _open(self) -> None:
        """Keep a marked cache; write the marker into a missing or empty directory, or into a cache
        an older aina-pipe made (see `_older_cache`: it is adopted); raise NotACache otherwise."""
        if self.layout.marker.is_file():
            return
        problem = self._not_a_cache()
        if problem is None:
            _write_marker(self.layout)
        elif not self.layout.marker.is_file():  # not created by a concurrent process meanwhile
            raise NotACache(f"{self.root} is not an aina cache: {problem}")

    def _not_a_cache(self) -> str | None:
        """Why the unmarked root cannot become a cache, or None when it can."""
        if not self.root.exists():
            return None
        if not self.root.is_dir():
            return "it is a file"
        if _is_empty(self.root) or self._older_cache():
            return None
        return (f"it is not empty and has no {CacheLayout.MARKER} (point cache.dir at a new or empty "
                "directory, or at an existing cache)")

    def _older_cache(self) -> bool:
        """Whether the unmarked root is a cache made before the marker existed: nothing at its top
        that the layout does not name, and an entry with a valid manifest in objects/ or a ref to a
        64-hex key in refs/ (a bare staging/ or objects/ of other files is not enough)."""
        with os.scandir(self.root) as it:
            if any(e.name not in CacheLayout.TOP_LEVEL for e in it):
                return False
        if any(self.read_manifest(e.stage, e.key) is not None for e in self.iter_entries()):
            return True
        return any(_is_entry_name(stage, str(ref["key"])) for _, stage, _, ref in self.iter_refs())

    def require_marker(self) -> None:
        """Raise NotACache unless the root holds this version's marker; whatever deletes calls it first."""
        m = read_json(self.layout.marker)
        if not isinstance(m, dict) or m.get("format") != CacheLayout.FORMAT:
            raise NotACache(f"{self.root} is not an aina cache (its {CacheLayout.MARKER} is missing, unreadable "
                            f"or not format {CacheLayout.FORMAT}): refusing to delete anything in it")

    # -- entries -------------------------------------------------------------------------
    def keys(self, stage: str) -> set[str]:
        stage_dir = self.layout.objects / check_name("stage", stage)
        return {d.name for shard in _children(stage_dir, []) for d in _children(shard, [])
                if _is_entry_name(stage, d.name) and (d / CacheLayout.MANIFEST).is_file()}

    def has_entry(self, stage: str, key: str) -> bool:
        return os.path.isfile(self.layout.manifest_str(stage, key))

    def read_manifest(self, stage: str, key: str) -> dict | None:
        m = read_json(self.layout.manifest_path(stage, key))
        return m if _valid_manifest(m) else None

    def check_entry(self, stage: str, key: str) -> list[str] | None:
        """The cheap check (manifest valid, every listed file there at its size; one stat per
        file, no data read): None when there is no entry, else its problems ([]: none found)."""
        return self._stat_entry(stage, key)[1]

    def _stat_entry(self, stage: str, key: str) -> tuple[dict | None, list[str] | None]:
        path = self.layout.manifest_str(stage, key)
        raw = b""
        try:
            with open(path, "rb") as fh:
                raw = fh.read()
            m = json.loads(raw)
        except FileNotFoundError:
            return None, None
        except (OSError, ValueError):
            m = None
        if not _valid_manifest(m, raw):
            return None, ["manifest unreadable or altered"]
        return m, file_problems(path[: -len(CacheLayout.MANIFEST)], m["files"])

    def open_entry(self, stage: str, key: str) -> Entry:
        """A published entry, checked cheaply first; a damaged one is set aside and raises CorruptEntry."""
        d = self.layout.entry_dir(stage, key)
        manifest, problems = self._stat_entry(stage, key)
        if problems is None:
            raise CorruptEntry(f"{stage}/{key[:12]}: no valid manifest at {d}")
        if problems:
            raise self._damage(stage, key, problems)
        return Entry(d, manifest, on_damage=functools.partial(self._set_aside, stage, key, manifest["checksum"]))

    def open_verified(self, stage: str, key: str) -> Entry:
        """open_entry, then every file's crc32c against the manifest: for commands that vouch for an
        entry without reading its arrays (`aina show`); a damaged one is set aside and raises."""
        entry = self.open_entry(stage, key)
        if problems := file_problems(f"{entry.path}/", entry.manifest["files"], content=True):
            raise self._damage(stage, key, problems)
        return entry

    def _damage(self, stage: str, key: str, problems: list[str]) -> CorruptEntry:
        """Set (stage, key) aside; the one-line error naming it."""
        moved = self.quarantine(stage, key, brief(problems))
        return CorruptEntry(f"{stage}/{key[:12]} ({self.layout.entry_dir(stage, key)}) is damaged: "
                            f"{brief(problems)}{_aside(moved)}")

    def _set_aside(self, stage: str, key: str, checksum: str, problem: str) -> Path | None:
        """Quarantine (stage, key) unless it was replaced since it was opened (its manifest differs)."""
        current = read_json(self.layout.manifest_path(stage, key))
        if current is not None and current.get("checksum") != checksum:
            return None
        return self.quarantine(stage, key, problem)

    def verify_entry(self, stage: str, key: str) -> list[str]:
        """Problems found by re-reading every file of an entry (empty list: intact)."""
        d = self.layout.entry_dir(stage, key)
        manifest = self.read_manifest(stage, key)
        if manifest is None:
            return [f"{stage}/{key[:12]}: manifest missing, unreadable or altered"]
        problems = file_problems(f"{d}/", manifest["files"], content=True)
        problems += [f"unexpected file {rel}" for rel in sorted(set(_relative_files(d)) - set(manifest["files"]))]
        return [f"{stage}/{key[:12]}: {p}" for p in problems]

    def iter_entries(self) -> Iterator[EntryRef]:
        """Every published entry; symlinks under objects/ are not followed."""
        for stage, d in self._entry_paths([]):
            if _is_entry_name(stage, d.name) and (d / CacheLayout.MANIFEST).is_file():
                yield EntryRef(stage, d.name)

    def _entry_paths(self, links: list[Path]) -> Iterator[tuple[str, Path]]:
        """(stage, path) of everything at objects/<stage>/<shard>/, symlinks appended to `links`."""
        for stage_dir in _children(self.layout.objects, links):
            for shard in _children(stage_dir, links):
                for d in _children(shard, links):
                    yield stage_dir.name, d

    def quarantine(self, stage: str, key: str, reason: str = "") -> Path | None:
        """Move a damaged entry out of objects/ into quarantine/ (gc deletes it later), with a note
        saying why; return where it went (None: nothing there, or it cannot be moved)."""
        self.require_marker()
        d = self.layout.entry_dir(stage, key)
        dest = self.layout.quarantine_dir(stage, key)
        if not d.is_dir():
            return None
        try:
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(dest, ignore_errors=True)  # an earlier damaged copy of this key
            os.rename(d, dest)
            os.utime(dest)  # gc's grace period counts from now
            write_json_atomic(Path(self.layout.quarantine_note(stage, key)),
                              {"reason": reason, "time": time.time(), "path": str(dest)})
        except OSError:  # e.g. a read-only shared cache: the caller still reports the damage
            return None
        return dest

    def withdraw(self, stage: str, key: str, reason: str = "") -> None:
        self.quarantine(stage, key, reason)

    def quarantined(self, stage: str, key: str) -> str | None:
        """Why (stage, key) was set aside as damaged, while it is not published again."""
        note = read_json(self.layout.quarantine_note(stage, key))
        return (note.get("reason") or "set aside as damaged") if note else None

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
        manifest["checksum"] = manifest_checksum(json.loads(json.dumps(manifest, default=str)))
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
                self._forget_quarantine(stage, key)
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
                    self._forget_quarantine(stage, key)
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

    def _forget_quarantine(self, stage: str, key: str) -> None:
        """Drop the note that (stage, key) was set aside: it is published again (gc removes the old copy)."""
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.layout.quarantine_note(stage, key))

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
            if isinstance(ref, dict) and isinstance(ref.get("key"), str):  # anything else is not a ref
                yield path.parts[-3], path.parts[-2], path.stem, ref

    # -- garbage collection ---------------------------------------------------------------
    def gc(self, *, grace_seconds: float = 3600.0, dry_run: bool = False,
           links: list[Path] | None = None) -> list[tuple[str, Path, int]]:
        """Remove staging leftovers, abandoned leases and entries no ref points to (a ref's current key
        and its few recent ones count), if older than the grace period. Refuses a root without the
        marker. Symlinks under staging/, locks/ and objects/ are never followed nor removed: they are
        appended to `links`. Returns (reason, path, bytes) for everything removed (or, dry, removable)."""
        self.require_marker()
        links = [] if links is None else links
        now = time.time()
        removed = []

        def drop(reason: str, p: Path) -> None:
            removed.append((reason, p, _tree_bytes(p)))
            if not dry_run:
                self._remove(p)

        for p in self._staging_leftovers(now - grace_seconds, links):
            drop("staging leftover", p)
        if not dry_run:
            self._remove_orphan_locks()
        for p in self._quarantined(now - grace_seconds, links):
            drop("quarantined (damaged)", p)
        for p in self._abandoned_leases(now - max(grace_seconds, 120.0), links):  # live ones refresh every few s
            drop("abandoned lease", p)
        for reason, p in self._unreachable_entries(now - grace_seconds, links):
            drop(reason, p)
        return removed

    def _remove(self, p: Path) -> None:
        """Delete a file or a real directory (out of objects/ in one rename, then deleted: never a
        half-deleted entry)."""
        if p.is_symlink() or not p.is_dir():
            p.unlink(missing_ok=True)
            return
        aside = self.layout.staging / f"gc-{uuid.uuid4().hex}"
        self.layout.staging.mkdir(parents=True, exist_ok=True)
        os.rename(p, aside)
        shutil.rmtree(aside, ignore_errors=True)

    def _staging_leftovers(self, cutoff: float, links: list[Path]) -> Iterator[Path]:
        for p in _children(self.layout.staging, links):
            if p.suffix != ".lock" and not _is_locked(p) and p.lstat().st_mtime <= cutoff:
                yield p

    def _remove_orphan_locks(self) -> None:
        """Delete the lock files of staging dirs that are gone (and that no live process holds)."""
        for lock in (p for p in _children(self.layout.staging, []) if p.suffix == ".lock"):
            base = lock.with_suffix("")
            if not os.path.lexists(base) and not _is_locked(base):
                lock.unlink(missing_ok=True)

    def _quarantined(self, cutoff: float, links: list[Path]) -> Iterator[Path]:
        """Set-aside entries (and their notes) older than the cutoff."""
        for stage_dir in _children(self.layout.quarantine, links):
            for p in _children(stage_dir, links):
                if p.lstat().st_mtime <= cutoff:
                    yield p

    def _abandoned_leases(self, cutoff: float, links: list[Path]) -> Iterator[Path]:
        for stage_dir in _children(self.root / "locks", links):
            for p in _children(stage_dir, links):
                if p.name.endswith(".lease") and p.lstat().st_mtime <= cutoff:
                    yield p

    def _unreachable_entries(self, cutoff: float, links: list[Path]) -> Iterator[tuple[str, Path]]:
        reachable = {(stage, k) for _, stage, _, ref in self.iter_refs() for k in (ref["key"], *ref.get("recent", ()))}
        for stage, d in self._entry_paths(links):
            if (stage, d.name) in reachable:
                continue
            marker = d / CacheLayout.MANIFEST
            sealed = marker.is_file()
            if (marker if sealed else d).lstat().st_mtime <= cutoff:
                yield ("unreachable from refs" if sealed else "entry without manifest"), d
