"""Shared fixtures: a fresh copy of the toy project (tests/toy_project) with raw
recordings, and a runner for the `aina` CLI in a subprocess (so code edits made
by a test are what runs)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# MuJoCo picks its OpenGL platform at first import: headless EGL (Mesa llvmpipe) for every test
os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
# the shared helpers (stereo_fixtures, trajectory_fixtures) import from every package folder
sys.path.insert(0, str(Path(__file__).resolve().parent))
TOY = Path(__file__).resolve().parent / "toy_project"
RECORDINGS = ["rec-0", "rec-1", "rec-2", "scene-0"]


def repo_project(root: Path, task: str, registry: str) -> Path:
    """A project at `root` that runs this checkout's pipeline.yaml and stages on one registry,
    data_registry/<task>.yaml holding `registry` (YAML text)."""
    root.mkdir()
    shutil.copy(REPO / "pipeline.yaml", root)
    for d in ("stages", "aina_pipe"):
        (root / d).symlink_to(REPO / d)
    (root / "data_registry").mkdir()
    (root / "data_registry" / f"{task}.yaml").write_text(registry)
    return root


def stage_params(stage: str, *overrides: str, **values) -> dict:
    """The params `aina run` passes `stage` in this checkout (pipeline.yaml composed with its
    params class and `overrides`, e.g. "task=toy"), `values` over them, checked by the class:
    what a test that calls a stage function directly gives it."""
    from aina_pipe.engine.config import stage_params as composed

    return composed(REPO, stage, list(overrides), **values)


def make_raw(project: Path, frames: int = 12, points: int = 40) -> dict[str, np.ndarray]:
    raw = {}
    (project / "raw").mkdir(exist_ok=True)
    for i, name in enumerate(RECORDINGS):
        raw[name] = np.random.default_rng(i).standard_normal((frames, points, 3)).astype(np.float32)
        np.save(project / "raw" / f"{name}.npy", raw[name])
    return raw


class Toy:
    def __init__(self, root: Path, env: dict):
        self.root = root
        self.env = env
        self.cache = root / ".aina-cache"

    def aina(self, *args: str, check: bool | None = True, timeout: float = 120) -> subprocess.CompletedProcess:
        proc = subprocess.run([sys.executable, "-m", "aina_pipe.cli", *args], cwd=self.root, env=self.env,
                              capture_output=True, text=True, timeout=timeout)
        if check and proc.returncode != 0:
            raise AssertionError(f"aina {' '.join(args)} exited {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
        return proc

    def run_json(self, *args: str, expect_rc: int = 0) -> dict:
        proc = self.aina("run", "--json", *args, check=False)
        assert proc.returncode == expect_rc, f"rc={proc.returncode}\n{proc.stdout}\n{proc.stderr}"
        return json.loads(proc.stdout)

    def executed(self, summary: dict) -> set[tuple[str, str]]:
        return {(o["stage"], o["item"]) for o in summary["outcomes"] if o["status"] in ("done", "failed")}

    def edit(self, rel: str, old: str, new: str) -> None:
        p = self.root / rel
        text = p.read_text()
        assert old in text, f"{old!r} not in {rel}"
        p.write_text(text.replace(old, new))


@pytest.fixture
def toy(tmp_path) -> Toy:
    root = tmp_path / "toy"
    shutil.copytree(TOY, root, ignore=shutil.ignore_patterns(".aina-cache", "__pycache__", "raw"))
    make_raw(root)
    env = {k: v for k, v in os.environ.items() if not k.startswith("AINA_")}
    env.update(AINA_PROJECT=str(root), XDG_CACHE_HOME=str(tmp_path / "xdg"), CI="1",
               PYTHONPATH=os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    return Toy(root, env)
