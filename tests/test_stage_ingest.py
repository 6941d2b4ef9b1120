"""The ingest stage on the real Aria Gen 2 sample, through the engine, and its errors."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zarr

REPO = Path(__file__).resolve().parents[1]
VRS = REPO.parent / "shared/data/aria/gen2/aria_gen2_unit_test_sequence.vrs"
pytestmark = pytest.mark.skipif(not VRS.is_file(), reason=f"Aria sample not found at {VRS}")
pytest.importorskip("projectaria_tools.core", reason="projectaria-tools is not installed")


@pytest.fixture
def project(tmp_path):
    root = tmp_path / "proj"
    root.mkdir()
    shutil.copy(REPO / "pipeline.yaml", root)
    for d in ("stages", "aina_pipe"):
        (root / d).symlink_to(REPO / d)
    (root / "data_registry").mkdir()
    cut = tmp_path / "cut.vrs"
    cut.write_bytes(VRS.read_bytes()[: VRS.stat().st_size // 2])
    (root / "data_registry" / "aria_sample.yaml").write_text(
        "name: aria_sample\nrecordings:\n"
        f"  - {{id: good, role: in_the_wild, kind: aria_vrs, path: {VRS}}}\n"
        f"  - {{id: truncated, role: in_the_wild, kind: aria_vrs, path: {cut}}}\n")
    env = {**os.environ, "AINA_PROJECT": str(root), "XDG_CACHE_HOME": str(tmp_path / "xdg"), "CI": "1"}
    return root, env


def test_ingest_reads_the_real_recording_and_names_the_bad_one(project):
    root, env = project
    proc = subprocess.run([sys.executable, "-m", "aina_pipe.cli", "run", "--json", "ingest", "task=aria_sample"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    by = {o["item"]: o for o in json.loads(proc.stdout)["outcomes"]}
    assert by["good"]["status"] == "done"
    assert by["truncated"]["status"] == "failed"
    assert "cut.vrs" in by["truncated"]["error"] and "RecordingError" in by["truncated"]["error"]
    ref = json.loads((root / ".aina-cache/refs/aria_sample/ingest/good.json").read_text())
    g = zarr.open_group(str(root / ".aina-cache/objects/ingest" / ref["key"][:2] / ref["key"]), mode="r")
    T = g["timestamps_ns"].shape[0]
    assert T == 3 and g["slam_left"].shape == (T, 512, 512) and g["slam_left"].dtype == np.uint8
    assert np.all(np.diff(g["timestamps_ns"][:]) == 100_000_000)  # 10 Hz on the device clock
    assert g["T_world_device"].attrs["frame"] == "world<-device"
    R = g["T_world_device"][0][:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert g["hand_landmarks"].shape == (T, 21, 3) and g["hand_landmarks"].attrs["frame"] == "device"
    assert abs(g.attrs["baseline_m"] - 0.1357) < 1e-3
    # the RGB camera at the same times, downscaled 4x with its calibration rescaled alike
    assert g["rgb"].shape == (T, 378, 504, 3) and g["rgb"].dtype == np.uint8 and g["rgb"][:].std() > 5
    c = g.attrs["calib_rgb"]
    assert (c["width"], c["height"]) == (504, 378) and c["label"] == "camera-rgb"
    assert abs(c["params"][0] - 0.25 * 878.166) < 2.0          # the Gen 2 RGB focal, scaled
    assert np.abs(g["rgb_offsets_ns"][:]).max() < 50_000_000
    # the native library's console output went to the job log, not the terminal
    assert "VrsDataProvider" not in proc.stdout
    assert list((root / ".aina-cache/logs").rglob("good.log"))


def test_simulated_recordings_flow_through_simulate_and_ingest(tmp_path):
    pytest.importorskip("mujoco")
    root = tmp_path / "sim"
    root.mkdir()
    shutil.copy(REPO / "pipeline.yaml", root)
    for d in ("stages", "aina_pipe"):
        (root / d).symlink_to(REPO / d)
    (root / "data_registry").mkdir()
    (root / "data_registry" / "toaster.yaml").write_text(
        "name: toaster\nprompts: [toaster]\nrecordings:\n"
        "  - {id: scene-000, role: in_scene, kind: sim_scene, seed: 7, duration_s: 0.3}\n"
        "  - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 8, duration_s: 0.3}\n"
        "presets:\n  one:\n    recordings:\n      - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 8, duration_s: 0.3}\n")
    env = {**os.environ, "AINA_PROJECT": str(root), "XDG_CACHE_HOME": str(tmp_path / "xdg"), "CI": "1"}
    run = lambda *a: subprocess.run([sys.executable, "-m", "aina_pipe.cli", *a], cwd=root, env=env,  # noqa: E731
                                    capture_output=True, text=True, timeout=600)
    proc = run("run", "--json", "ingest", "simulate.render_rgb=false", "-j", "2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    refs = root / ".aina-cache/refs/toaster"

    def entry(stage, item):
        key = json.loads((refs / stage / f"{item}.json").read_text())["key"]
        return root / ".aina-cache/objects" / stage / key[:2] / key

    wild = zarr.open_group(str(entry("ingest", "wild-000")), mode="r")
    gt = zarr.open_group(str(entry("simulate", "wild-000") / "recording" / "gt.zarr"), mode="r")
    T = wild["timestamps_ns"].shape[0]
    assert T == gt["timestamps_ns"].shape[0] >= 3 and wild["slam_left"].shape == (T, 512, 512)
    assert "rgb" not in wild and "calib_rgb" not in wild.attrs      # simulate.render_rgb=false: no RGB stream
    np.testing.assert_array_equal(wild["timestamps_ns"][:], gt["timestamps_ns"][:])
    # the device poses read back from the MPS csv are the simulator's (within its ~1 mm noise)
    assert np.nanmax(np.abs(wild["T_world_device"][:, :3, 3] - gt["T_world_device"][:, :3, 3])) < 0.01
    # hand landmarks from the MPS hand csv (device frame) match the true hand mapped into the device frame
    ok = wild["hand_valid"][:]
    if ok.any():
        T_dw = np.linalg.inv(gt["T_world_device"][:])
        true_dev = np.einsum("tij,tkj->tki", T_dw[:, :3, :3], gt["hand_landmarks"][:]) + T_dw[:, None, :3, 3]
        err = np.linalg.norm(wild["hand_landmarks"][:][ok] - true_dev[ok], axis=-1)
        assert np.median(err) < 0.012
    scene = zarr.open_group(str(entry("ingest", "scene-000")), mode="r")
    assert scene["depth_front_left"].shape[1:] == (480, 640) and scene["rgb_front_left"].shape[-1] == 3
    assert scene["hands2d"].shape[1:] == (2, 21, 2)
    assert np.isnan(scene["depth_front_left"][0]).any() and np.nanmin(scene["depth_front_left"][0]) > 0.1
    # the preset switches the recording set; the shared recording is cached
    again = run("run", "--json", "ingest", "simulate.render_rgb=false", "preset=one")
    assert again.returncode == 0 and {o["status"] for o in json.loads(again.stdout)["outcomes"]} == {"cached"}
