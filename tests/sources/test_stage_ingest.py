"""The ingest stage on the real Aria Gen 2 sample, through the engine, and its errors."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zarr
from aina_pipe.sources.shared import GEN2_SAMPLE_VRS, aria_sample
from conftest import repo_project

REPO = Path(__file__).resolve().parents[2]
VRS = aria_sample(*GEN2_SAMPLE_VRS)
pytestmark = pytest.mark.skipif(not VRS.is_file(), reason=f"Aria sample not found at {VRS}")
pytest.importorskip("projectaria_tools.core", reason="projectaria-tools is not installed")


@pytest.fixture
def project(tmp_path):
    cut = tmp_path / "cut.vrs"
    cut.write_bytes(VRS.read_bytes()[: VRS.stat().st_size // 2])
    root = repo_project(tmp_path / "proj", "aria_sample",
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
    root = repo_project(
        tmp_path / "sim", "toaster",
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


def _mps_dir(root: Path, name: str, T_world_device: np.ndarray, ts_ns: np.ndarray) -> Path:
    """An MPS folder whose closed-loop trajectory holds the given poses (z up, gravity -z)."""
    from aina_pipe.sim.mps_csv import write_trajectory_csv

    (root / name / "slam").mkdir(parents=True)
    path = root / name / "slam" / "closed_loop_trajectory.csv"
    write_trajectory_csv(path, ts_ns, 0, T_world_device, "vio")
    return path


def test_gravity_rate_and_bad_trajectories_are_named_and_the_rest_goes_on(project, tmp_path):
    """The Gen 2 sample's own VIO poses as MPS trajectories: turned y up (read back z up), without
    gravity columns (z up assumed: a warning), with a gravity that tilts 5° (refused, naming the
    csv); the plain recording keeps 1 frame in 3 (10 of 30 Hz), which its entry, log and
    `aina show` say."""
    from aina_pipe.sources.aria import read_aria_recording
    from trajectory_fixtures import R_YUP_ZUP, drop_gravity_columns, rotate_trajectory_csv

    root, env = project
    vio = read_aria_recording(VRS, rate_hz=None, load_images=False)
    pad = np.array([-50_000_000, *([0] * len(vio)), 50_000_000])          # cover the 10 Hz targets
    ts = np.r_[vio.timestamps_ns[0], vio.timestamps_ns, vio.timestamps_ns[-1]] + pad
    T = vio.T_world_device[np.r_[0, np.arange(len(vio)), len(vio) - 1]]
    z_up = _mps_dir(tmp_path / "mps", "z_up", T, ts)
    dirs = {}
    for name in ("y_up", "no_gravity", "tilted"):
        (tmp_path / "mps" / name / "slam").mkdir(parents=True)
        dirs[name] = tmp_path / "mps" / name
    csv_of = {n: d / "slam" / "closed_loop_trajectory.csv" for n, d in dirs.items()}
    rotate_trajectory_csv(z_up, csv_of["y_up"], R_YUP_ZUP)
    drop_gravity_columns(z_up, csv_of["no_gravity"])
    tilt = np.radians(np.linspace(0, 5, len(ts)))[:, None]
    rotate_trajectory_csv(z_up, csv_of["tilted"], np.eye(3), gravity=9.81 * np.c_[0 * tilt, np.sin(tilt), -np.cos(tilt)])
    (root / "data_registry" / "aria_sample.yaml").write_text(
        "name: aria_sample\nrecordings:\n" + f"  - {{id: vio, role: in_the_wild, kind: aria_vrs, path: {VRS}}}\n"
        + "".join(f"  - {{id: {n}, role: in_the_wild, kind: aria_vrs, path: {VRS}, mps_dir: {d}}}\n"
                  for n, d in dirs.items()))
    aina = lambda *a: subprocess.run([sys.executable, "-m", "aina_pipe.cli", *a], cwd=root, env=env,  # noqa: E731
                                     capture_output=True, text=True, timeout=300)
    proc = aina("run", "--json", "ingest", "task=aria_sample", "ingest.rgb_scale=0")
    assert proc.returncode == 1, proc.stderr
    summary = json.loads(proc.stdout)
    by = {o["item"]: o for o in summary["outcomes"]}
    assert {i: o["status"] for i, o in by.items()} == {"vio": "done", "y_up": "done", "no_gravity": "done",
                                                       "tilted": "failed"}
    assert f"{csv_of['tilted']}: the trajectory's gravity direction strays up to 2.5°" in by["tilted"]["error"]
    assert summary["warnings"] == [f"ingest[no_gravity]: {csv_of['no_gravity']}: the trajectory stores no gravity "
                                   "(gravity_x/y/z_world): its world is assumed z up"]

    def entry(item):
        key = json.loads((root / ".aina-cache/refs/aria_sample/ingest" / f"{item}.json").read_text())["key"]
        return zarr.open_group(str(root / ".aina-cache/objects/ingest" / key[:2] / key), mode="r")

    plain, y_up, bare = entry("vio"), entry("y_up"), entry("no_gravity")
    ok = y_up["pose_valid"][:]
    assert ok.sum() >= 2 and y_up.attrs["gravity"]["rotation_deg"] == pytest.approx(90.0)
    np.testing.assert_allclose(y_up["T_world_device"][:][ok], bare["T_world_device"][:][ok], atol=1e-8)
    np.testing.assert_allclose(bare["T_world_device"][:][ok], plain["T_world_device"][:][ok], atol=1e-4)
    assert bare.attrs["gravity"]["source"] == "assumed" and plain.attrs["gravity"]["rotation_deg"] == 0.0
    rate = plain.attrs["frame_rate"]
    assert rate["source_rate_hz"] == pytest.approx(30.0, rel=0.01) and rate["kept_rate_hz"] == 10.0
    assert rate["stride"] == pytest.approx(3.0, rel=0.01) and rate["kept_frames"] == 3
    note = "kept 10 Hz of the cameras' 30 Hz, 1 frame in 3 (ingest.rate_hz=10; null keeps every frame)"
    assert plain.attrs["notes"] == [note]
    log = next((root / ".aina-cache/logs").rglob("ingest/vio.log")).read_text()
    assert f"ingest vio: {note}" in log
    shown = aina("show", "ingest", "vio", "task=aria_sample", "ingest.rgb_scale=0")
    assert shown.returncode == 0 and f"note    {note}" in shown.stdout
    shown = aina("show", "ingest", "no_gravity", "task=aria_sample", "ingest.rgb_scale=0")
    assert "warning " in shown.stdout and "its world is assumed z up" in shown.stdout


def test_a_recording_without_a_trajectory_says_so_in_ingest_and_segment(monkeypatch, tmp_path):
    """The Gen 2 sample read as if its VRS had no VIO (and no mps_dir was given): ingest warns,
    naming the file and why, and segment's "no camera pose" error says the recording has no
    trajectory."""
    from aina_pipe.sources import aria
    from stages.ingest import ingest
    from stages.rectify import rectify
    from stages.segment import segment
    from stereo_fixtures import FakeEntry, run_stage

    monkeypatch.setattr(aria, "_vrs_trajectory", lambda *a: None)
    rec = {"id": "gen2-novio", "kind": "aria_vrs", "path": str(VRS)}
    ing, attrs = run_stage(ingest, tmp_path / "i", recording=rec, simulate=None, rgb_scale=0)
    why = "the VRS file has no 'vio_high_frequency' or 'vio' stream and no mps_dir was given"
    assert "T_world_device" not in ing and attrs["trajectory_missing_reason"] == why
    assert attrs["warnings"] == [f"{VRS}: no trajectory ({why}): segment and the stages after it need camera poses"]
    r, _ = run_stage(rectify, tmp_path / "r", recording=rec, ingest=ing)
    depth = FakeEntry({"depth": np.ones(r["rect_left"].shape, np.float32)})
    with pytest.raises(ValueError, match=r"recording gen2-novio: no frame has both usable depth and a camera pose: "
                                         rf"the recording has no trajectory \({why}\)"):
        run_stage(segment, tmp_path / "s", recording=rec, task={"name": "t", "prompts": ["toaster"]}, ingest=ing,
                  rectify=r, depth=depth)
