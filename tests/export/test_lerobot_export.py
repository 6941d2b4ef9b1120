"""The LeRobot exports: the training set and the robot's executions written by LeRobot's own API in
its venv (.venv-lerobot, built here from requirements-lerobot.txt when missing), then loaded back
with ``LeRobotDataset(repo_id, root=…)`` in that venv and compared with what the cache holds; and
the one-line messages for bad input."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from stereo_fixtures import FakeEntry, run_stage  # noqa: E402

REPO = Path(__file__).resolve().parents[2]

# run in the LeRobot venv: load the dataset, iterate every frame, report what a test compares
LOAD = r"""
import json, sys
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

ds = LeRobotDataset(sys.argv[1], root=sys.argv[2])
picks = [int(i) for i in sys.argv[3].split(",")]
frames = [ds[i] for i in range(len(ds))]
ep = ds.meta.episodes
print(json.dumps({
    "fps": ds.fps, "episodes": ds.num_episodes, "frames": ds.num_frames, "iterated": len(frames),
    "features": {k: list(v["shape"]) for k, v in ds.features.items()},
    "shapes": {k: list(v.shape) for k, v in frames[0].items() if hasattr(v, "shape")},
    "tasks": sorted({f["task"] for f in frames}),
    "picked": [{k: (np.asarray(v).tolist() if not k.startswith("observation.images") else
                    float(np.asarray(v, np.float64).mean() * 255))
                for k, v in frames[i].items() if hasattr(v, "shape")} for i in picks],
    "columns": {c: list(ep[c]) for c in ep.column_names if c.startswith("aina/")},
    "lengths": list(ep["length"]),
}))
"""


@pytest.fixture(scope="session")
def lerobot_venv():
    """LeRobot's venv and FFmpeg's Debian libraries, by `make lerobot-venv`: a dpkg check when built.
    Building it the first time (~17 min, ~4 GB from PyPI, 8.3 GB on disk) would double the suite's
    time, so it happens only under `make test-lerobot` (AINA_LEROBOT_TESTS=1); `make test` runs these
    tests where the venv exists and names the command where it does not."""
    from aina_pipe.export.lerobot_env import lerobot_python

    if not (REPO / ".venv-lerobot" / ".installed").is_file() and os.environ.get("AINA_LEROBOT_TESTS") != "1":
        pytest.skip("LeRobot's venv is not built: `make test-lerobot` builds it (~17 min, 8.3 GB) and runs these tests")
    proc = subprocess.run(["make", "-s", "lerobot-venv"], cwd=REPO, capture_output=True, text=True, timeout=2400)
    assert proc.returncode == 0, f"make lerobot-venv failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return lerobot_python()


def params(stage: str, **override) -> dict:
    """The stage's params as pipeline.yaml sets them (the defaults live there only)."""
    from aina_pipe.engine.config import compose_config

    return {**compose_config(REPO, ["task=toaster"])["stages"][stage]["params"], **override}


def load_back(repo_id: str, root: Path, picks: list[int]) -> dict:
    from aina_pipe.export.lerobot_env import run_in_lerobot

    proc = run_in_lerobot(LOAD, repo_id, str(root), ",".join(map(str, picks)))
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _gradient(T, h, w, channels=None, shift=0):
    """Smooth frames (a moving ramp): lossy video keeps them close."""
    y, x = np.mgrid[:h, :w]
    frames = np.stack([((x + y + 4 * t + shift) * 2) % 200 + 20 for t in range(T)]).astype(np.uint8)
    return np.repeat(frames[..., None], channels, -1) if channels else frames


def _training_inputs(T=12, N=8):
    rng = np.random.default_rng(0)
    objects = rng.normal(0.5, 0.1, (2 * T, N, 3)).astype(np.float32)
    tips = rng.normal(0.4, 0.1, (2 * T, 5, 3)).astype(np.float32)
    mask = np.ones((2, N), bool)
    mask[1, -3:] = False
    augment = FakeEntry({"objects": objects, "fingertips": tips, "object_mask": mask,
                         "episode_start": np.array([0, T]), "episode_length": np.array([T, T]),
                         "episode_split": np.array([0, 1], np.uint8)},
                        {"recordings": ["scene-000", "wild-000"], "sources": ["in_scene", "aligned"],
                         "variant": "aina", "fingertips": "robot"},
                        {"episode_split": {"codes": ["train", "val"]}})
    stamps = (np.arange(T) * 1e8).astype(np.int64)   # 10 Hz
    ingest = {"scene-000": FakeEntry({"timestamps_ns": stamps, "rgb_cam_a": _gradient(T, 48, 64, 3),
                                      "rgb_cam_b": _gradient(T, 48, 64, 3, shift=50)}, {"cameras": ["cam_a", "cam_b"]}),
              "wild-000": FakeEntry({"timestamps_ns": stamps})}
    rectify = {"wild-000": FakeEntry({"rect_left": _gradient(T, 64, 64)})}
    align = {"wild-000": FakeEntry({}, {"yaw_deg": 12.5, "object_fit_m": 0.004, "doubts": []})}
    task = {"name": "toaster", "instruction": "push the toaster's lever down"}
    return dict(task=task, augment=augment, align=align, ingest=ingest, rectify=rectify)


@pytest.mark.timeout(2400)
def test_training_set_export_loads_in_lerobot_with_the_cache_values(lerobot_venv, tmp_path):
    from stages.lerobot_training import lerobot_training

    inputs = _training_inputs()
    _, attrs = run_stage(lerobot_training, tmp_path / "e", **inputs, **params("lerobot_training"))
    assert attrs["repo_id"] == "aina/toaster-aina-demos" and attrs["episodes"] == 2 and attrs["frames"] == 24
    got = load_back(attrs["repo_id"], tmp_path / "e" / attrs["dataset"], [0, 12 + 5])
    assert got["fps"] == 10 and got["episodes"] == 2 and got["frames"] == got["iterated"] == 24
    assert got["tasks"] == ["push the toaster's lever down"]
    assert got["shapes"]["observation.state"] == [15] and got["shapes"]["action"] == [15]
    assert got["shapes"]["observation.environment_state"] == [24] and got["shapes"]["observation.object_mask"] == [8]
    assert got["shapes"]["observation.images.glasses"] == [3, 64, 64]
    assert got["shapes"]["observation.images.cam_a"] == [3, 48, 64]
    aug = inputs["augment"]
    wild = got["picked"][1]   # wild-000, frame 5
    np.testing.assert_array_equal(np.float32(wild["observation.state"]), aug["fingertips"][17].reshape(15))
    np.testing.assert_array_equal(np.float32(wild["action"]), aug["fingertips"][18].reshape(15))
    seen = np.where(aug["object_mask"][1][:, None], aug["objects"][17], 0.0)   # masked points are zeros
    np.testing.assert_array_equal(np.float32(wild["observation.environment_state"]), seen.reshape(24))
    assert wild["observation.object_mask"] == [True] * 5 + [False] * 3
    assert abs(wild["observation.images.glasses"] - inputs["rectify"]["wild-000"]["rect_left"][5].mean()) < 3
    assert wild["observation.images.cam_a"] < 1            # no in-scene camera in the wild: black
    scene = got["picked"][0]
    assert abs(scene["observation.images.cam_a"] - inputs["ingest"]["scene-000"]["rgb_cam_a"][0].mean()) < 3
    assert scene["observation.images.glasses"] < 1
    cols = got["columns"]
    assert cols["aina/recording"] == ["scene-000", "wild-000"] and cols["aina/split"] == ["train", "val"]
    assert cols["aina/source"] == ["in_scene", "aligned"] and cols["aina/variant"] == ["aina", "aina"]
    assert json.loads(cols["aina/alignment"][1])["yaw_deg"] == 12.5 and json.loads(cols["aina/alignment"][0]) == {}


@pytest.mark.timeout(2400)
def test_robot_episodes_export_the_replay_stages_executions(lerobot_venv, tmp_path):
    """The replay stage keeps each execution's steps; the export makes each (episode, seed) one
    LeRobot episode: measured joints + fingertips, commanded set-points, success and end reason."""
    from aina_pipe.evaluation.replay import retarget_to_robot, scene_demo, trim_approach
    from aina_pipe.export.robot_cameras import render_execution, rollout_config
    from stages.lerobot_robot import lerobot_robot
    from stages.replay import replay

    demo = trim_approach(retarget_to_robot(scene_demo("toaster", 1000, simulate=False)))
    F = demo.fingertips
    O = np.repeat(demo.anchor_points[None, :200], len(F), axis=0)
    away = np.repeat(F[:1] + [0.0, 0.0, 0.3], len(F), axis=0)
    episodes = [(O, F, "in_scene", "train"), (O, away, "aligned", "train")]
    lengths = np.array([len(F), len(F)])
    augment = FakeEntry({"objects": np.concatenate([O, O]).astype(np.float32),
                         "fingertips": np.concatenate([F, away]).astype(np.float32),
                         "object_mask": np.ones((2, 200), bool), "object_prompt": np.zeros((2, 200), np.int16),
                         "episode_start": np.array([0, len(F)]), "episode_length": lengths,
                         "episode_split": np.zeros(2, np.uint8)},
                        {"recordings": ["scene-000", "wild-000"], "sources": [e[2] for e in episodes],
                         "variant": "aina"})
    task = {"name": "toaster", "success": "lever down", "prompts": ["toaster"],
            "instruction": "push the toaster's lever down"}
    rep, _ = run_stage(replay, tmp_path / "r", task=task, augment=augment, seeds=1, seed0=5, execute_steps=10,
                            start="above_table", jobs=1)
    n = rep["rollout_length"]
    assert n.shape == (2, 1) and (n > 0).all() and len(rep["rollout_q"]) == n.sum()
    assert rep["rollout_object_points"].shape == (n.sum(), 500, 3) and rep["rollout_q_target"].shape == (n.sum(), 13)
    assert len(rep["rollout_qpos"]) == n.sum()
    _, attrs = run_stage(lerobot_robot, tmp_path / "e", task=task, replay=rep, augment=augment,
                         **params("lerobot_robot", camera_px=[96, 72]))
    assert attrs["repo_id"] == "aina/toaster-aina-robot" and attrs["episodes"] == 2
    k = int(n[0, 0]) + 3       # the second execution, step 3
    got = load_back(attrs["repo_id"], tmp_path / "e" / attrs["dataset"], [k])
    assert got["fps"] == 10 and got["episodes"] == 2 and got["frames"] == got["iterated"] == int(n.sum())
    assert got["lengths"] == n[:, 0].tolist()
    assert got["shapes"]["observation.state"] == [28] and got["shapes"]["action"] == [13]
    assert got["shapes"]["observation.environment_state"] == [1500]
    assert got["shapes"]["observation.images.front_left"] == got["shapes"]["observation.images.front_right"] == [3, 72, 96]
    frame = got["picked"][0]
    views = render_execution("toaster", 5, rollout_config(rep.attrs["rollout_config"]),
                             rep["rollout_qpos"][int(n[0, 0]):int(n.sum())], width=96, height=72)
    for cam in ("front_left", "front_right"):   # the video holds the re-rendered scene (lossy: the mean)
        assert abs(frame[f"observation.images.{cam}"] - views[cam][3].mean()) < 3, cam
    np.testing.assert_array_equal(np.float32(frame["observation.state"]),
                                  np.concatenate([rep["rollout_q"][k], rep["rollout_fingertips"][k].reshape(15)]))
    np.testing.assert_array_equal(np.float32(frame["action"]), rep["rollout_q_target"][k])
    np.testing.assert_array_equal(np.float32(frame["observation.environment_state"]),
                                  rep["rollout_object_points"][k].astype(np.float32).reshape(1500))
    cols = got["columns"]
    assert cols["aina/success"] == rep["success"][:, 0].tolist() == [True, False]
    assert cols["aina/recording"] == ["scene-000", "wild-000"] and cols["aina/seed"] == [5, 5]
    codes = rep.array_attrs("rollout_reason")["codes"]
    assert cols["aina/reason"] == [codes[i] for i in rep["rollout_reason"][:, 0]]


def _aina(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "aina_pipe.cli", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": str(REPO), **(env or {})})


def test_bad_export_input_is_one_line_without_a_traceback(tmp_path):
    from aina_pipe.export.episodes import instruction
    from aina_pipe.export.lerobot_env import LeRobotUnavailable, lerobot_python

    with pytest.raises(LeRobotUnavailable, match="make lerobot-venv"):
        lerobot_python(tmp_path)
    (tmp_path / "requirements-lerobot.txt").write_text("lerobot==0.4.4\n")
    (tmp_path / ".venv-lerobot" / "bin").mkdir(parents=True)
    (tmp_path / ".venv-lerobot" / "bin" / "python").touch()
    (tmp_path / ".venv-lerobot" / ".installed").write_text("0" * 64 + "  requirements-lerobot.txt\n")
    with pytest.raises(LeRobotUnavailable, match="other pins"):
        lerobot_python(tmp_path)
    with pytest.raises(ValueError, match="no `instruction`"):
        instruction({"name": "mine"})
    for args in (["export"], ["export", "lerobot", "sideways"], ["export", "lerobot", "task=nope"],
                 ["export", "lerobot", "task=toaster", "preset=quick", f"cache.dir={tmp_path / 'empty'}"]):
        proc = _aina(*args)
        err = proc.stderr.strip()
        assert proc.returncode != 0 and "Traceback" not in err and len(err.splitlines()) == 1, (args, err)
    assert "not built yet" in err and "aina run dataset task=toaster preset=quick" in err


@pytest.mark.timeout(2400)
def test_a_failing_export_is_one_line_and_leaves_no_writer_waiting(lerobot_venv, tmp_path):
    """LeRobot rejecting a frame is one line naming the dataset; a recording that fails on our side
    while the writer waits for it raises its own error and ends the writer."""
    from aina_pipe.export.lerobot_env import write_dataset

    spec = {"repo_id": "aina/bad", "root": str(tmp_path / "bad"), "fps": 10, "robot_type": "x",
            "features": {"observation.state": {"dtype": "float32", "shape": [15], "names": None}}}
    wrong = [({"task": "t", "length": 2, "metadata": {}}, {"observation.state": np.zeros((2, 14), np.float32)})]
    with pytest.raises(RuntimeError) as err:
        write_dataset(spec, wrong)
    assert "aina/bad" in str(err.value) and "\n" not in str(err.value), err.value

    def broken():
        yield {"task": "t", "length": 2, "metadata": {}}, {"observation.state": np.zeros((2, 15), np.float32)}
        raise ValueError("recording wild-007: no frames")

    with pytest.raises(ValueError, match="wild-007"):
        write_dataset({**spec, "root": str(tmp_path / "bad2")}, broken())
