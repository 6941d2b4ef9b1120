"""Same key, same bytes: an entry computed after other stages in one process is byte for byte
the entry a fresh process computes (only the manifest's run-specific fields may differ)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import repo_project

REGISTRY = ("name: toaster\nprompts: [toaster]\nrecordings:\n"
            "  - {id: wild-001, role: in_the_wild, kind: sim_wild, seed: 9, duration_s: 0.3}\n"
            "  - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 8, duration_s: 0.3}\n")
RUN_FIELDS = {"timings", "sealed_at", "peak_rss_mb", "produced_for", "host", "checksum"}  # of one run, not the key


def _project(root: Path, env: dict):
    repo_project(root, "toaster", REGISTRY)

    def aina(*args):
        proc = subprocess.run([sys.executable, "-m", "aina_pipe.cli", "run", "-q", "-j", "1", *args], cwd=root,
                              env={**env, "AINA_PROJECT": str(root)}, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return aina


def _entry(root: Path, stage: str, item: str) -> Path:
    key = json.loads((root / ".aina-cache/refs/toaster" / stage / f"{item}.json").read_text())["key"]
    return root / ".aina-cache/objects" / stage / key[:2] / key


def _differences(a: Path, b: Path) -> list[str]:
    """Files of entry `a` whose bytes differ in entry `b` (the manifest without its run fields)."""
    files = sorted({p.relative_to(d).as_posix() for d in (a, b) for p in d.rglob("*") if p.is_file()})
    out = [f for f in files if f != "manifest.json" and
           (not (a / f).is_file() or not (b / f).is_file() or (a / f).read_bytes() != (b / f).read_bytes())]
    ma, mb = (json.loads((d / "manifest.json").read_text()) for d in (a, b))
    out += [f"manifest.json: {k}" for k in sorted((set(ma) | set(mb)) - RUN_FIELDS) if ma.get(k) != mb.get(k)]
    return out


def test_simulate_and_rectify_entries_do_not_depend_on_what_the_process_ran_before(tmp_path):
    pytest.importorskip("mujoco")
    env = {k: v for k, v in os.environ.items() if not k.startswith("AINA_")}
    env.update(XDG_CACHE_HOME=str(tmp_path / "xdg"), CI="1", MUJOCO_GL=env.get("MUJOCO_GL", "egl"))
    # one process: simulate, ingest, then rectify (simulate builds the rectification it renders for)
    _project(tmp_path / "one", env)("rectify", "--items", "wild-000")
    # fresh processes per stage, each after another recording's work: simulate wild-001 before wild-000,
    # then ingest and rectify wild-001 before wild-000
    many = _project(tmp_path / "many", env)
    many("simulate")
    many("rectify")
    entries = {stage: (_entry(tmp_path / "one", stage, "wild-000"), _entry(tmp_path / "many", stage, "wild-000"))
               for stage in ("simulate", "rectify")}
    assert all(a.name == b.name for a, b in entries.values()), "the two histories gave different keys"
    assert {stage: _differences(a, b) for stage, (a, b) in entries.items()} == {"simulate": [], "rectify": []}
