"""Per-key leases, so that concurrent runs on one cache compute each entry once.

A lease is a file `locks/<stage>/<key>.lease` created with O_EXCL, holding the
holder's host, pid and run. The holder refreshes its mtime every `ttl/4` seconds.
Another process that finds the lease waits for the entry to appear. A lease is
stale, and is broken (atomically renamed away by exactly one waiter), when its
holder's pid is dead on this host, or when it has not been refreshed for `ttl`
seconds (a holder on another host, or a hung one). If a holder dies, at most
`ttl` seconds are lost and a waiter computes the entry; if a "stale" holder was
only slow, both publish and the first publish wins (entries are content-addressed,
so both are correct).
"""
from __future__ import annotations

import json
import os
import socket
import threading
import time
import uuid
from pathlib import Path


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Lease:
    def __init__(self, path: Path, *, ttl: float = 30.0, run_id: str = ""):
        self.path = Path(path)
        self.ttl = ttl
        self.run_id = run_id
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def try_acquire(self) -> bool:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as fh:
            json.dump({"host": socket.gethostname(), "pid": os.getpid(), "run_id": self.run_id, "time": time.time()}, fh)
        self._thread = threading.Thread(target=self._heartbeat, daemon=True, name="lease-heartbeat")
        self._thread.start()
        return True

    def _heartbeat(self) -> None:
        while not self._stop.wait(self.ttl / 4):
            try:
                os.utime(self.path)
            except FileNotFoundError:
                return

    def holder(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def is_stale(self) -> bool:
        try:
            age = time.time() - self.path.stat().st_mtime
        except FileNotFoundError:
            return False
        holder = self.holder()
        if holder and holder.get("host") == socket.gethostname() and not _pid_alive(int(holder.get("pid", -1))):
            return True
        return age > self.ttl

    def break_stale(self) -> bool:
        """Remove a stale lease; True for the one caller whose rename won."""
        aside = self.path.with_name(f"{self.path.name}.broken-{uuid.uuid4().hex[:8]}")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return False
        aside.unlink(missing_ok=True)
        return True

    def release(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1)
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
