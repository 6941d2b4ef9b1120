"""Run the `aina` CLI in this process and SIGKILL it at a chosen point inside the engine.

    python tests/chaos/killpoint.py POINT aina-args...

POINT names a moment (see POINTS); the patch kills the process the first time the moment is
reached in a job of the stage `smooth` (or, for cache-wide moments, at the first one). The
engine is not changed: the moment is found by wrapping the engine's own functions.
"""
from __future__ import annotations

import os
import signal
import sys


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _wrap(owner, name: str, before=None, after=None, count: int = 1) -> None:
    """Replace owner.name with a wrapper that dies before/after the `count`-th matching call."""
    original = getattr(owner, name)
    seen = [0]

    def wrapper(*args, **kwargs):
        hit = (before or after)(*args, **kwargs)
        if hit:
            seen[0] += 1
        if hit and before and seen[0] == count:
            _die()
        result = original(*args, **kwargs)
        if hit and after and seen[0] == count:
            _die()
        return result

    setattr(owner, name, wrapper)


def _smooth_stage(*args, **kwargs) -> bool:
    return "smooth" in [a for a in args if isinstance(a, str)] + [kwargs.get("stage")]


def install(point: str) -> None:
    from aina_pipe.engine import store, writer

    if point == "first-chunk-written":
        _wrap(writer.EntryWriter, "_write_block", after=lambda self, name, *a: name == "points")
    elif point == "mid-stream":
        _wrap(writer.FrameStream, "append", before=lambda self, frame: self._array.name.endswith("points"), count=6)
    elif point == "before-seal":
        _wrap(store.Store, "seal", before=lambda self, staging, body, *a, **k: body.get("stage") == "smooth")
    elif point == "after-seal-before-publish":
        _wrap(store.Store, "publish", before=lambda self, staging, stage, key, **k: stage == "smooth")
    elif point == "after-publish-before-ref":
        _wrap(store.Store, "write_ref", before=lambda self, task, stage, item, ref: stage == "smooth")
    elif point == "force-replacing":  # --force: the new entry swapped in, the old one not yet removed
        _wrap(store, "exchange_dirs", after=lambda a, b: True)
    elif point == "mid-ledger-write":
        from aina_pipe.engine import ledger

        _wrap(ledger, "append_rows", before=lambda *a, **k: True)
    elif point == "mid-gc":
        import shutil

        _wrap(shutil, "rmtree", after=lambda path, *a, **k: "gc-" in str(path))
    elif point == "mid-push":
        from aina_pipe.engine import remote

        _wrap(remote.RemoteTier, "upload", after=lambda self, stage, key, st: True, count=3)
    else:
        raise SystemExit(f"unknown kill point {point!r}")


if __name__ == "__main__":
    install(sys.argv[1])
    from aina_pipe.cli import main

    sys.exit(main(sys.argv[2:]))
