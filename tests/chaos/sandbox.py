"""A fresh copy of the toy project (tests/toy_project) with its own cache, driven through the
`aina` CLI in subprocesses, and the checks every probe ends with."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
REPO = TESTS.parent
sys.path.insert(0, str(TESTS))
from conftest import TOY, make_raw  # noqa: E402  (one definition of the toy project's raw data)


class Sandbox:
    """One toy project under `root`; its cache is `root/.aina-cache`."""

    def __init__(self, root: Path, fresh: bool = True):
        self.root = root
        self.cache = root / ".aina-cache"
        if fresh:
            shutil.copytree(TOY, root, ignore=shutil.ignore_patterns(".aina-cache", "__pycache__", "raw"))
            make_raw(root)
        env = {k: v for k, v in os.environ.items() if not k.startswith("AINA_")}
        env.update(AINA_PROJECT=str(root), XDG_CACHE_HOME=str(root.parent / f"{root.name}-xdg"), CI="1",
                   PYTHONPATH=os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep))
        self.env = env

    def aina(self, *args: str, timeout: float = 120, stdin: str | None = None) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "aina_pipe.cli", *args], cwd=self.root, env=self.env,
                              capture_output=True, text=True, timeout=timeout, input=stdin)

    def shell(self, command: str, timeout: float = 120) -> subprocess.CompletedProcess:
        """`command` in a shell where `aina` is this sandbox's CLI (for pipes such as `| head`)."""
        aina = f"{sys.executable} -m aina_pipe.cli"
        return subprocess.run(command.replace("aina ", f"{aina} ", 1), shell=True, cwd=self.root, env=self.env,
                              capture_output=True, text=True, timeout=timeout)

    def start(self, *args: str) -> subprocess.Popen:
        """A CLI run in its own session (so a probe can kill its whole process group)."""
        return subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", *args], cwd=self.root, env=self.env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)

    def run_json(self, *args: str) -> dict | None:
        return parse_json(self.aina("run", "--json", *args).stdout)

    def copy(self, root: Path, *, with_cache: bool) -> "Sandbox":
        """Another sandbox at `root`: the same project and raw data, and this one's cache if asked."""
        shutil.copytree(self.root, root, symlinks=True,
                        ignore=None if with_cache else shutil.ignore_patterns(".aina-cache"))
        return Sandbox(root, fresh=False)

    def entries(self) -> set[tuple[str, str]]:
        """(stage, key) of every published entry (a directory with a manifest)."""
        return {(d.parts[-3], d.name) for d in (self.cache / "objects").glob("*/*/*") if (d / "manifest.json").is_file()}

    def intact(self) -> set[tuple[str, str]]:
        """The published entries whose every file matches its manifest."""
        from aina_pipe.engine.store import Store

        store = Store(self.cache)
        return {(s, k) for s, k in self.entries() if not store.verify_entry(s, k)}

    def referenced(self) -> set[tuple[str, str]]:
        """(stage, key) of every entry a ref points to (what gc must keep)."""
        from aina_pipe.engine.store import Store

        return {(stage, ref["key"]) for _, stage, _, ref in Store(self.cache).iter_refs()}

    def pooled(self):
        """The task's final output (pool's centroids) under the default params, or None."""
        import numpy as np

        from aina_pipe.engine.store import Store

        ref = Store(self.cache).read_ref("demo", "pool", "demo")
        if not ref:
            return None
        try:
            return np.asarray(Store(self.cache).open_entry("pool", ref["key"])["centroids"][:])
        except Exception:  # noqa: BLE001  (a damaged entry reads as no output)
            return None


def parse_json(text: str) -> dict | None:
    try:
        return json.loads(text)
    except ValueError:
        return None


def wait_for(condition, timeout_s: float = 60.0, poll_s: float = 0.005) -> bool:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if condition():
            return True
        time.sleep(poll_s)
    return False


def has_traceback(*texts: str) -> bool:
    return any("Traceback (most recent call last)" in (t or "") for t in texts)
