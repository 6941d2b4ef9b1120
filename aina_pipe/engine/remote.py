"""The remote tier: any fsspec URL (s3://bucket/prefix, gs://…, file://…) holding the
same entry layout as the local cache.

    <root>/objects/<stage>/<key[:2]>/<key>/…files…, manifest.json   (manifest uploaded last)
    <root>/index/<stage>/<key>                                       (listing aid, after the manifest)

Read-through: a remote entry is downloaded into local staging, every file checked
against the manifest's size and crc32c, then published locally; anything that does
not match is reported, never used, and its remote manifest withdrawn so the entry
is recomputed and re-uploaded. Write-through: a newly published local entry is
uploaded, manifest last; the first manifest of a key wins. Manifests are JSON,
never pickle. Every call has a deadline, connecting included (the filesystem is made on
the first call, so a run that needs nothing from the remote never contacts it); the first
failure marks the remote unavailable for the rest of the process, with one warning, and
the run goes on locally. Messages name the URL without its credentials; s3 credentials
in the URL (s3://KEY:SECRET@bucket/x) reach s3fs as key/secret, not in the bucket name.
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from urllib.parse import unquote, urlsplit, urlunsplit

from aina_pipe.engine.layout import CacheLayout, check_key, check_name
from aina_pipe.engine.redact import redact_text, redact_url, url_secrets
from aina_pipe.engine.store import Store, brief, file_problems, manifest_checksum
from aina_pipe.engine.tier import Tier


class RemoteUnavailable(RuntimeError):
    pass


class RemoteCorrupt(RuntimeError):
    pass


def _with_deadline(fn, seconds: float, what: str):
    """Run fn() in a daemon thread; raise RemoteUnavailable if it takes longer than `seconds`."""
    box: dict = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    t = threading.Thread(target=target, daemon=True, name=f"remote:{what}")
    t.start()
    t.join(seconds)
    if t.is_alive():
        raise RemoteUnavailable(f"{what}: no answer within {seconds:.0f} s")
    if "error" in box:
        err = box["error"]
        if isinstance(err, (RemoteCorrupt, RemoteUnavailable)):
            raise err
        if isinstance(err, FileNotFoundError):
            raise err
        raise RemoteUnavailable(f"{what}: {type(err).__name__}: {err}") from err
    return box.get("value")


class RemoteTier(Tier):
    """The remote tier at an fsspec URL (see the module docstring)."""

    def __init__(self, url: str, options: dict | None = None, *, timeout_s: float = 20.0, retries: int = 2):
        self.url = url.rstrip("/")
        self.display = redact_url(self.url)
        self.spec = {"url": self.url, "options": dict(options or {}), "timeout_s": timeout_s, "retries": retries}
        self.timeout_s = float(timeout_s)
        self._secrets = url_secrets(self.url)
        self._fs_url, self._fs_options = _fs_arguments(self.url, dict(options or {}), self.timeout_s, retries)
        self._fs = self._root = None
        self._connect_lock = threading.Lock()
        self.available = True
        self.warning: str | None = None

    # -- plumbing ------------------------------------------------------------------------
    def _connected(self):
        """(filesystem, root), made on first use (an FTP filesystem connects as it is made)."""
        import fsspec

        with self._connect_lock:
            if self._fs is None:
                self._fs, self._root = fsspec.core.url_to_fs(self._fs_url, **self._fs_options)
        return self._fs, self._root

    @property
    def fs(self):
        return self._connected()[0]

    @property
    def root(self) -> str:
        return self._connected()[1]

    def _call(self, what: str, fn, timeout: float | None = None):
        if not self.available:
            raise RemoteUnavailable(self.warning or "remote marked unavailable")
        try:
            return _with_deadline(fn, timeout or self.timeout_s, what)
        except RemoteUnavailable as exc:
            self.available = False
            self.warning = (f"remote cache {self.display} unavailable ({redact_text(str(exc), self._secrets)}); "
                            "continuing with the local cache only")
            raise RemoteUnavailable(self.warning) from None

    def _entry(self, stage: str, key: str) -> str:
        return f"{self.root}/objects/{check_name('stage', stage)}/{check_key(key)[:2]}/{key}"

    def _index(self, stage: str, key: str | None = None) -> str:
        base = f"{self.root}/index/{check_name('stage', stage)}"
        return base if key is None else f"{base}/{check_key(key)}"

    # -- queries -------------------------------------------------------------------------
    def keys(self, stage: str) -> set[str]:
        """Keys of the stage's entries on the remote (one listing call)."""
        def ls():
            try:
                names = self.fs.ls(self._index(stage), detail=False, refresh=True)
            except FileNotFoundError:
                return set()
            return {n.rstrip("/").rsplit("/", 1)[-1] for n in names}
        return {k for k in self._call(f"list {stage}", ls) if len(k) == 64}

    def has_entry(self, stage: str, key: str) -> bool:
        return bool(self._call(f"stat {stage}/{key[:12]}",
                               lambda: self.fs.exists(f"{self._entry(stage, key)}/{CacheLayout.MANIFEST}")))

    def read_manifest(self, stage: str, key: str) -> dict | None:
        def cat():
            try:
                return self.fs.cat_file(f"{self._entry(stage, key)}/{CacheLayout.MANIFEST}")
            except FileNotFoundError:
                return None
        raw = self._call(f"read manifest {stage}/{key[:12]}", cat)
        if raw is None:
            return None
        try:
            m = json.loads(raw)
        except ValueError:
            raise RemoteCorrupt(f"{stage}/{key[:12]}: remote manifest is not valid JSON") from None
        if m.get("checksum") != manifest_checksum(m) or m.get("key") != key or m.get("stage") != stage:
            raise RemoteCorrupt(f"{stage}/{key[:12]}: remote manifest fails its checksum")
        return m

    # -- transfer ------------------------------------------------------------------------
    def fetch(self, stage: str, key: str, store: Store) -> int:
        """Copy a remote entry into the local tier, verified. Returns bytes fetched.
        Raises RemoteCorrupt (and withdraws the remote manifest) if anything mismatches."""
        m = self.read_manifest(stage, key)
        if m is None:
            raise FileNotFoundError(f"{stage}/{key[:12]} is not on {self.display}")
        staging = store.new_staging_dir()
        try:
            files = sorted(m["files"])
            for rel in files:
                check_relpath(rel)
            remote = [f"{self._entry(stage, key)}/{rel}" for rel in files]
            local = [str(staging / rel) for rel in files]
            for p in local:
                Path(p).parent.mkdir(parents=True, exist_ok=True)
            if files:
                nbytes = sum(size for size, _ in m["files"].values())
                self._call(f"download {stage}/{key[:12]}", lambda: self.fs.get(remote, local),
                           timeout=self.timeout_s + nbytes / 20e6)
            if bad := file_problems(f"{staging}/", m["files"], content=True):
                self.withdraw(stage, key)
                raise RemoteCorrupt(f"{stage}/{key[:12]} on {self.display}: {brief(bad)}")
            (staging / CacheLayout.MANIFEST).write_text(json.dumps(m, indent=1, sort_keys=True))
            store.publish(staging, stage, key)
            staging = None
            return sum(size for size, _ in m["files"].values())
        finally:
            if staging is not None:
                store.discard_staging(staging)

    def upload(self, stage: str, key: str, store: Store) -> int:
        """Upload a local entry (files, then manifest, then index). Returns bytes uploaded,
        0 if the remote already had it."""
        if self.has_entry(stage, key):
            return 0
        d = store.layout.entry_dir(stage, key)
        m = store.read_manifest(stage, key)
        if m is None:
            raise FileNotFoundError(f"{stage}/{key[:12]} has no valid local manifest")
        files = sorted(m["files"])
        if files:
            nbytes = sum(size for size, _ in m["files"].values())
            self._call(f"upload {stage}/{key[:12]}",
                       lambda: self.fs.put([str(d / rel) for rel in files],
                                           [f"{self._entry(stage, key)}/{rel}" for rel in files]),
                       timeout=self.timeout_s + nbytes / 20e6)
        manifest_bytes = (d / CacheLayout.MANIFEST).read_bytes()
        self._call(f"upload manifest {stage}/{key[:12]}",
                   lambda: self.fs.pipe_file(f"{self._entry(stage, key)}/{CacheLayout.MANIFEST}", manifest_bytes))
        self._call(f"index {stage}/{key[:12]}", lambda: self.fs.pipe_file(self._index(stage, key), b""))
        return sum(size for size, _ in m["files"].values())

    def withdraw(self, stage: str, key: str, reason: str = "") -> None:
        """Remove a bad entry's index and manifest (its files become orphans for gc); the remote
        keeps no note of the reason, the run that found the damage reports it."""
        paths = (lambda: self._index(stage, key), lambda: f"{self._entry(stage, key)}/{CacheLayout.MANIFEST}")
        for path in paths:  # made inside the call: the root is known once connected
            try:
                self._call(f"withdraw {stage}/{key[:12]}", lambda p=path: self.fs.rm_file(p()))
            except FileNotFoundError:
                pass

    # -- gc ------------------------------------------------------------------------------
    def gc(self, *, grace_seconds: float, dry_run: bool) -> list[tuple[str, str, int]]:
        """Remove entry folders without a manifest (interrupted uploads, withdrawn entries)
        older than the grace period. Returns (reason, path, bytes)."""
        def scan():
            try:
                found = self.fs.find(f"{self.root}/objects", detail=True, refresh=True)
            except FileNotFoundError:
                return {}
            return found
        found = self._call("scan objects", scan, timeout=self.timeout_s * 6)
        entries: dict[str, dict] = {}
        prefix = f"{self.root}/objects/"
        for path, info in found.items():
            rel = path[len(prefix):] if path.startswith(prefix) else path
            parts = rel.split("/")
            if len(parts) < 4:
                continue
            e = entries.setdefault("/".join(parts[:3]), {"manifest": False, "bytes": 0, "newest": 0.0})
            e["manifest"] |= parts[3] == CacheLayout.MANIFEST and len(parts) == 4
            e["bytes"] += int(info.get("size") or 0)
            e["newest"] = max(e["newest"], _mtime(info))
        now = time.time()
        removed = []
        for rel, e in sorted(entries.items()):
            if e["manifest"] or now - e["newest"] < grace_seconds:
                continue
            removed.append(("remote entry without manifest", f"{self.display}/objects/{rel}", e["bytes"]))
            if not dry_run:
                self._call(f"remove {rel}", lambda r=rel: self.fs.rm(f"{prefix}{r}", recursive=True))
        return removed


def _mtime(info: dict) -> float:
    for k in ("mtime", "LastModified", "last_modified", "updated", "created"):
        v = info.get(k)
        if v is None:
            continue
        if isinstance(v, (int, float)):
            return float(v)
        if hasattr(v, "timestamp"):
            return v.timestamp()
        try:
            from datetime import datetime

            return datetime.fromisoformat(str(v).replace("Z", "+00:00")).timestamp()
        except ValueError:
            continue
    return time.time()


def check_relpath(rel: str) -> str:
    """A manifest's file path must stay inside its entry."""
    parts = rel.split("/")
    if rel.startswith("/") or any(p in ("", ".", "..") for p in parts) or "\\" in rel:
        raise RemoteCorrupt(f"manifest lists an unsafe path {rel!r}")
    return rel


def _fs_arguments(url: str, options: dict, timeout_s: float, retries: int) -> tuple[str, dict]:
    """The URL and options fsspec gets: for a local folder, parents made on write; for s3,
    bounded botocore waits and the URL's credentials as key/secret (inside the URL s3fs
    would take them for the bucket name)."""
    parts = urlsplit(url)
    if parts.scheme in ("", "file", "local"):
        options.setdefault("auto_mkdir", True)  # an upload's put() writes into folders not made yet
        return url, options
    if parts.scheme not in ("s3", "s3a"):
        return url, options
    ck = dict(options.pop("config_kwargs", {}) or {})
    ck.setdefault("connect_timeout", min(5.0, timeout_s))
    ck.setdefault("read_timeout", timeout_s)
    ck.setdefault("retries", {"max_attempts": int(retries) + 1, "mode": "standard"})
    options["config_kwargs"] = ck
    if parts.username or parts.password:
        options.setdefault("key", unquote(parts.username or ""))
        options.setdefault("secret", unquote(parts.password or ""))
        url = urlunsplit(parts._replace(netloc=parts.netloc.rpartition("@")[2]))
    return url, options


_TIERS: dict[str, RemoteTier] = {}


def tier_from_spec(spec: dict) -> RemoteTier:
    """One RemoteTier per spec and process (worker processes reuse theirs across jobs)."""
    ident = json.dumps(spec, sort_keys=True, default=str)
    if ident not in _TIERS:
        _TIERS[ident] = RemoteTier(spec["url"], spec.get("options"), timeout_s=spec.get("timeout_s", 20.0),
                                   retries=spec.get("retries", 2))
    return _TIERS[ident]


def remote_from_config(cache_cfg: dict) -> RemoteTier | None:
    url = (cache_cfg or {}).get("remote")
    if not url:
        return None
    return RemoteTier(str(url), dict(cache_cfg.get("remote_options") or {}),
                      timeout_s=float(cache_cfg.get("remote_timeout_s", 20.0)),
                      retries=int(cache_cfg.get("remote_retries", 2)))
