"""The recording simulator (aina_pipe.sim.recording): real physics and rendering, tiny recordings.

Checks the ground truth against the stored calibration (reprojection, depth, masks), the MPS csvs
against the project's readers, the folder layout, determinism, and a full toaster demo's success.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

pytest.importorskip("mujoco")
pytest.importorskip("projectaria_tools")
zarr = pytest.importorskip("zarr")

from aina_pipe.sim import mps_csv  # noqa: E402
from aina_pipe.sim import recording as R  # noqa: E402
from aina_pipe.sim.episode import demo_outcome  # noqa: E402
from aina_pipe.sim.recording_files import GroundTruth  # noqa: E402
from aina_pipe.sources.shared import aria_sample  # noqa: E402
from aina_pipe.world.layout import SceneLayout  # noqa: E402
from aina_pipe.sources.aria import (  # noqa: E402
    camera_calibration_from_dict,
    read_mps_hand_tracking,
    read_mps_trajectory,
)

SHARED_MPS = aria_sample("gen1_mps")
WILD_FRAMES = 4
SCENE_FRAMES = 4


def folder_hash(root: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def wild(tmp_path_factory):
    out = tmp_path_factory.mktemp("wild") / "toaster-0"
    summary = R.simulate_wild_recording("toaster", 0, out, max_frames=WILD_FRAMES, rate_hz=10.0)
    return out, summary


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    out = tmp_path_factory.mktemp("scene") / "toaster-0"
    summary = R.simulate_scene_recording("toaster", 0, out, max_frames=SCENE_FRAMES)
    return out, summary


def _cam_points(T_world_cam, P):
    T = np.linalg.inv(T_world_cam)
    return P @ T[:3, :3].T + T[:3, 3]


# ------------------------------------------------------------------------------------------ wild


def test_wild_layout_and_summary(wild):
    out, s = wild
    assert s["frames"] == WILD_FRAMES and s["bytes"] > 0 and s["sim_fps"] > 0
    for lab in ("slam-front-left", "slam-front-right", "camera-rgb"):
        pngs = sorted((out / lab).glob("*.png"))
        assert [p.name for p in pngs] == [f"{k:06d}.png" for k in range(WILD_FRAMES)]
    import cv2

    img = cv2.imread(str(out / "slam-front-left" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert img.shape == (512, 512) and img.dtype == np.uint8 and img.std() > 5
    rgb = cv2.imread(str(out / "camera-rgb" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert rgb.ndim == 3 and rgb.shape[2] == 3
    cal = json.loads((out / "calibration.json").read_text())
    assert cal["device"] == "Aria Gen 2 (simulated)"
    assert set(cal["cameras"]) == {"slam-front-left", "slam-front-right", "camera-rgb"}
    meta = json.loads((out / "recording.json").read_text())
    assert meta["format"] == R.WILD_FORMAT and meta["frames"] == WILD_FRAMES
    rows = (out / "frames.csv").read_text().strip().splitlines()
    assert len(rows) == WILD_FRAMES + 1
    g = zarr.open_group(str(out / "gt.zarr"), mode="r")
    assert g["T_world_device"].shape == (WILD_FRAMES, 4, 4)
    assert g["object_points"].shape == (WILD_FRAMES, 500, 3)
    assert g["cameras/slam-front-left/depth"].shape == (WILD_FRAMES, 512, 512)
    assert g["cameras/slam-front-left/depth"].dtype == np.float32
    assert g["cameras/slam-front-left/mask"].dtype == np.int16
    assert g["hand_landmarks"].shape == (WILD_FRAMES, 21, 3) and g["fingertips"].shape == (WILD_FRAMES, 5, 3)
    for name, a in g.arrays():
        assert "frame" in a.attrs and "units" in a.attrs, name
    for name in ("slam-front-left", "slam-front-right", "camera-rgb"):
        for sub in ("depth", "mask", "tracks_2d", "visible", "in_image", "hand_2d", "exposure"):
            a = g[f"cameras/{name}/{sub}"]
            assert "frame" in a.attrs and "units" in a.attrs
        # auto-exposure's highlight protection: never above the drawn exposure (x 1.1 for flicker), and
        # no image clips more than a sliver of its pixels
        e = g[f"cameras/{name}/exposure"][:]
        assert e.shape == (WILD_FRAMES,) and np.all(e > 0)
        assert np.all(e <= 1.1 * R.RENDER_HEADROOM * g[f"cameras/{name}"].attrs["exposure"])
        for k in range(WILD_FRAMES):
            im = cv2.imread(str(out / name / f"{k:06d}.png"), cv2.IMREAD_UNCHANGED)
            lit = im.max(axis=2) if im.ndim == 3 else im
            assert (lit[lit > 0] == 255).mean() < 0.02, (name, k)
    assert 0.55 <= g.attrs["table_height_m"] <= 1.05
    # world is gravity-aligned: device poses are proper rotations, head above the table
    T = g["T_world_device"][:]
    assert np.allclose(np.einsum("kji,kjl->kil", T[:, :3, :3], T[:, :3, :3]), np.eye(3), atol=1e-9)
    assert np.all(T[:, 2, 3] > g.attrs["table_height_m"] + 0.25)


def test_wild_gt_reprojects_through_stored_calibration(wild):
    out, _ = wild
    g = zarr.open_group(str(out / "gt.zarr"), mode="r")
    cal = json.loads((out / "calibration.json").read_text())
    T_wd, O, inst = g["T_world_device"][:], g["object_points"][:], g["point_instance"][:]
    for lab in ("slam-front-left", "slam-front-right", "camera-rgb"):
        calib = camera_calibration_from_dict(cal["cameras"][lab])
        T_dc = np.asarray(cal["T_device_camera"][lab])
        tracks = g[f"cameras/{lab}/tracks_2d"][:]
        vis = g[f"cameras/{lab}/visible"][:]
        depth = g[f"cameras/{lab}/depth"][:]
        mask = g[f"cameras/{lab}/mask"][:]
        assert vis.mean() > 0.2, lab
        dz, agree = [], []
        for k in range(len(T_wd)):
            Pc = _cam_points(T_wd[k] @ T_dc, O[k])
            uv = calib.project(Pc)
            ok = np.isfinite(tracks[k, :, 0])
            assert ok.sum() > 100
            assert np.array_equal(ok, np.isfinite(uv[:, 0]))
            assert np.abs(uv[ok] - tracks[k, ok]).max() < 1e-3  # sub-pixel (numerically exact)
            px = np.rint(tracks[k, vis[k]]).astype(int)
            dz.append(np.abs(depth[k][px[:, 1], px[:, 0]] - Pc[vis[k], 2]))
            agree.append(mask[k][px[:, 1], px[:, 0]] == inst[vis[k]])
        dz, agree = np.concatenate(dz), np.concatenate(agree)
        assert np.median(dz) < 0.003, lab  # GT depth = the point's camera z (few mm)
        assert np.percentile(dz, 75) < 0.006, lab
        assert agree.mean() > 0.95, lab
        assert set(np.unique(mask)) <= {-1, 0, 1} | set(range(100, 110))


def test_wild_hand_is_rendered(wild):
    out, _ = wild
    g = zarr.open_group(str(out / "gt.zarr"), mode="r")
    cal = json.loads((out / "calibration.json").read_text())
    lab = "slam-front-left" if (g["cameras/slam-front-left/mask"][:] == -1).any() else "slam-front-right"
    mask = g[f"cameras/{lab}/mask"][:]
    assert (mask == -1).sum() > 200  # the primitive hand shows up in the images
    # and the hand pixels' depth is consistent with the true landmarks' distance
    calib = camera_calibration_from_dict(cal["cameras"][lab])
    T_wc = g["T_world_device"][0] @ np.asarray(cal["T_device_camera"][lab])
    z = _cam_points(T_wc, g["hand_landmarks"][0])[:, 2]
    d = g[f"cameras/{lab}/depth"][0][mask[0] == -1]
    if d.size:
        assert z.min() - 0.05 < np.nanmedian(d) < z.max() + 0.05
    assert calib.width == 512


def test_wild_mps_csvs_parse_with_project_readers(wild):
    out, _ = wild
    g = zarr.open_group(str(out / "gt.zarr"), mode="r")
    ts, T = g["timestamps_ns"][:], g["T_world_device"][:]
    traj = read_mps_trajectory(out / "mps" / "slam" / "closed_loop_trajectory.csv")
    assert len(traj) == WILD_FRAMES
    np.testing.assert_array_equal(traj.timestamps_ns, ts)
    assert np.abs(traj.T_world_device[:, :3, 3] - T[:, :3, 3]).max() < 0.005
    assert np.abs(traj.T_world_device[:, :3, :3] - T[:, :3, :3]).max() < 0.01

    hands = read_mps_hand_tracking(out / "mps" / "hand_tracking" / "hand_tracking_results.csv")
    assert len(hands) == WILD_FRAMES
    np.testing.assert_array_equal(hands.timestamps_ns, ts)
    tracked = g["hand_tracked"][:]
    np.testing.assert_array_equal(hands.right_valid, tracked)
    assert not hands.left_valid.any()
    T_dw = np.linalg.inv(T)
    lm = np.einsum("kij,knj->kni", T_dw[:, :3, :3], g["hand_landmarks"][:]) + T_dw[:, None, :3, 3]
    err = np.linalg.norm(hands.right_landmarks_device[tracked] - lm[tracked], axis=-1)
    assert 0.002 < err.mean() < 0.007 and err.max() < 0.02  # ~3-5 mm tracking noise
    wrist = hands.right_T_device_wrist[tracked][:, :3, 3]
    assert np.abs(wrist - lm[tracked][:, 5]).max() < 0.02
    # wrist orientation round-trips through the csv's (x, y, z, w) quaternions (~2 deg noise)
    R_true = (T_dw @ g["T_world_wrist"][:])[tracked][:, :3, :3]
    R_csv = hands.right_T_device_wrist[tracked][:, :3, :3]
    cos = (np.einsum("kij,kij->k", R_true, R_csv) - 1.0) / 2.0
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 10.0


def test_mps_headers_match_real_samples():
    if not SHARED_MPS.is_dir():
        pytest.skip(f"real MPS samples not found at {SHARED_MPS}")
    hdr = (SHARED_MPS / "hand_tracking" / "hand_tracking_results_v2.csv").read_text().splitlines()[0]
    assert mps_csv.mps_hand_tracking_header() == hdr
    traj = (SHARED_MPS / "trajectory" / "closed_loop_trajectory_geo_available.csv").read_text().splitlines()[0]
    assert traj.startswith(mps_csv.mps_trajectory_header() + ",")


def test_wild_same_seed_identical_other_seed_differs(wild, tmp_path):
    out, _ = wild
    again = tmp_path / "again"
    R.simulate_wild_recording("toaster", 0, again, max_frames=WILD_FRAMES, rate_hz=10.0)
    assert folder_hash(again) == folder_hash(out)
    other = tmp_path / "other"
    R.simulate_wild_recording("toaster", 1, other, max_frames=2, rate_hz=10.0, render_rgb=False)
    assert not (other / "camera-rgb").exists()
    g0 = zarr.open_group(str(out / "gt.zarr"), mode="r")
    g1 = zarr.open_group(str(other / "gt.zarr"), mode="r")
    assert g0.attrs["table_height_m"] != g1.attrs["table_height_m"]
    assert not np.allclose(g0["hand_landmarks"][:2], g1["hand_landmarks"][:2])
    a = (out / "slam-front-left" / "000000.png").read_bytes()
    b = (other / "slam-front-left" / "000000.png").read_bytes()
    assert a != b


def test_a_recording_frees_the_gl_contexts_it_made(tmp_path):
    """Each context holds ~100 MB of framebuffers for one model: a worker simulating recording after
    recording kept them all (+310 MB per recording) until simulate freed its own."""
    from aina_pipe.sim import cameras as C

    before = dict(C._RENDERERS)
    R.simulate_wild_recording("toaster", 2, tmp_path / "w", max_frames=1, render_rgb=False)
    assert C._RENDERERS == before


def test_rendering_for_a_rectification_keeps_what_it_reads_and_blacks_out_the_rest(tmp_path):
    import cv2

    from aina_pipe.geometry.rectify import fisheye_pixels_read

    params = {"focal_scale": 1.25, "width": 512, "height": 512, "min_depth_m": 0.25}
    out = tmp_path / "w"
    R.simulate_wild_recording("toaster", 2, out, max_frames=1, render_rgb=False, render_for_rectification=params)
    assert json.loads((out / "recording.json").read_text())["slam_rendered_for_rectification"] == params
    cal = json.loads((out / "calibration.json").read_text())["cameras"]
    cl, cr = (camera_calibration_from_dict(cal[k]) for k in ("slam-front-left", "slam-front-right"))
    regions = fisheye_pixels_read(cl, cr, **params)
    gt = zarr.open_group(str(out / "gt.zarr"), mode="r")
    for label, region in regions.items():
        img = cv2.imread(str(out / label / "000000.png"), cv2.IMREAD_UNCHANGED)
        assert np.all(img[~region] == 0) and (img[region] > 0).mean() > 0.95
        depth = np.asarray(gt[f"cameras/{label}/depth"][0])
        assert np.all(np.isnan(depth[~region])) and np.isfinite(depth[region]).mean() > 0.9


# ------------------------------------------------------------------------------------------ scene


def test_scene_layout_reprojection_and_depth(scene):
    import cv2

    out, s = scene
    assert s["frames"] == SCENE_FRAMES
    cal = json.loads((out / "calibration.json").read_text())
    g = zarr.open_group(str(out / "gt.zarr"), mode="r")
    O = g["object_points"][:]
    assert O.shape == (SCENE_FRAMES, 500, 3)
    # object on the robot's table (the pipeline's layout), in the base frame
    assert abs(np.median(O[0][:, 2]) - SceneLayout().table_height) < 0.2 and 0.2 < np.median(O[0][:, 0]) < 0.9
    for lab in ("front_left", "front_right"):
        c = cal["cameras"][lab]
        K, T_bc = np.asarray(c["K"]), np.asarray(c["T_base_camera"])
        assert (c["width"], c["height"]) == (640, 480)
        rgbs = sorted((out / lab / "rgb").glob("*.png"))
        deps = sorted((out / lab / "depth").glob("*.png"))
        assert len(rgbs) == len(deps) == SCENE_FRAMES
        tracks, vis = g[f"cameras/{lab}/tracks_2d"][:], g[f"cameras/{lab}/visible"][:]
        depth_gt = g[f"cameras/{lab}/depth"][:]
        assert vis.mean() > 0.2
        for k in range(SCENE_FRAMES):
            Pc = _cam_points(T_bc, O[k])
            uv = (Pc[:, :2] / Pc[:, 2:]) * np.diag(K)[:2] + K[:2, 2]
            assert np.abs(uv - tracks[k]).max() < 1e-6
            px = np.rint(uv[vis[k]]).astype(int)
            dz = np.abs(depth_gt[k][px[:, 1], px[:, 0]] - Pc[vis[k], 2])
            assert np.median(dz) < 0.003
            mm = cv2.imread(str(deps[k]), cv2.IMREAD_UNCHANGED)
            assert mm.dtype == np.uint16 and mm.shape == (480, 640)
            ok = (mm > 0) & np.isfinite(depth_gt[k])
            assert ok.mean() > 0.5
            assert np.median(np.abs(mm[ok] / 1000.0 - depth_gt[k][ok])) < 0.006  # RealSense-like noise
            rgb = cv2.imread(str(rgbs[k]), cv2.IMREAD_UNCHANGED)
            assert rgb.shape == (480, 640, 3)


def test_scene_hands2d_detector_output(scene):
    out, _ = scene
    g = zarr.open_group(str(out / "gt.zarr"), mode="r")
    lines = (out / "hands2d.csv").read_text().strip().splitlines()
    header = lines[0].split(",")
    assert header[:4] == ["frame", "timestamp_ns", "camera", "score"] and len(header) == 4 + 42
    rows = [ln.split(",") for ln in lines[1:]]
    assert len(rows) == 2 * SCENE_FRAMES
    for row in rows:
        k, lab = int(row[0]), row[2]
        assert int(row[1]) == int(g["timestamps_ns"][k])
        uv = np.array([float(x) for x in row[4:]]).reshape(21, 2)
        true = g[f"cameras/{lab}/hand_2d"][k]
        ok = np.isfinite(uv[:, 0])
        if ok.any():
            assert np.abs(uv[ok] - true[ok]).max() < 15  # ~2-3 px noise


def test_scene_same_seed_identical(scene, tmp_path):
    out, _ = scene
    again = tmp_path / "again"
    R.simulate_scene_recording("toaster", 0, again, max_frames=SCENE_FRAMES)
    assert folder_hash(again) == folder_hash(out)


# ------------------------------------------------------------------------------------------ physics


def test_full_toaster_demo_presses_the_lever(tmp_path):
    """A full-length demo (2 Hz cameras to keep it cheap; physics at the scene's timestep, task
    progress sampled every 10 ms) pushes the lever past 80 % of its travel, by contact only."""
    s = R.simulate_wild_recording("toaster", 3, tmp_path / "full", rate_hz=2.0, render_rgb=False)
    g = zarr.open_group(str(tmp_path / "full" / "gt.zarr"), mode="r")
    assert s["success"] and g.attrs["success"]
    assert g.attrs["progress_max"] > 0.8
    prog = g["progress"][:]
    assert prog[0] < 0.05  # lever up before the hand arrives
    assert s["seconds"] > 3.0


def _quick_recordings():
    import yaml

    reg = Path(__file__).resolve().parents[2] / "data_registry"
    for task in ("toaster", "drawer", "toy"):
        doc = yaml.safe_load((reg / f"{task}.yaml").read_text())
        for rec in doc["presets"]["quick"]["recordings"]:
            yield task, rec["kind"], rec["seed"]


@pytest.mark.parametrize("task,kind,seed", list(_quick_recordings()))
def test_quick_preset_demos_succeed(task, kind, seed):
    """Every demo of the quick preset does its task in the physics (lever pressed, drawer
    opened, toy lifted and dropped into the bowl, at rest), by contact alone."""
    from conftest import stage_params

    layout = SceneLayout.of(stage_params("simulate")["layout"])  # the in-scene layout the pipeline simulates
    out = demo_outcome(task, seed, kind, **({"layout": layout} if kind == "sim_scene" else {}))
    assert out["success"], (task, kind, seed, out)
    if task != "toaster":  # the lever springs back when released; drawer and toy stay put
        assert out["success_final"], (task, kind, seed, out)


def test_scene_ground_truth_is_in_the_base_frame(scene, tmp_path):
    """Moving the robot base in the simulated world (turned and shifted, at the layout's height)
    changes nothing in base-frame outputs."""
    out, _ = scene
    c, s_ = np.cos(0.8), np.sin(0.8)
    T_wb = np.array([[c, -s_, 0, 1.5], [s_, c, 0, -0.7], [0, 0, 1, SceneLayout().base_height], [0, 0, 0, 1]])
    moved = tmp_path / "moved"
    R.simulate_scene_recording("toaster", 0, moved, max_frames=1, T_world_base=T_wb)
    g0 = zarr.open_group(str(out / "gt.zarr"), mode="r")
    g1 = zarr.open_group(str(moved / "gt.zarr"), mode="r")
    np.testing.assert_allclose(g1["object_points"][0], g0["object_points"][0], atol=1e-6)
    # the planner's tremor directions are drawn in the world frame: sub-millimetre differences
    np.testing.assert_allclose(g1["hand_landmarks"][0], g0["hand_landmarks"][0], atol=2e-3)
    vis0, vis1 = g0["cameras/front_left/visible"][0], g1["cameras/front_left/visible"][0]
    assert (vis0 == vis1).mean() > 0.97


@pytest.mark.parametrize("bad", [{"focal_scale": 1.25}, "1.25", {"focal_scale": 1.25, "width": 512, "height": 512,
                                                                "min_depth_m": 0.25, "size": 3}])
def test_a_malformed_render_for_rectify_is_a_clear_error(bad):
    from conftest import stage_params
    from stages.simulate import simulate

    with pytest.raises(ValueError, match=r"wild-007: simulate.render_for_rectify must be null or give exactly "
                                         r"focal_scale, width, height, min_depth_m"):
        simulate({"id": "wild-007", "kind": "sim_wild", "seed": 1}, {"name": "toaster"}, None,
                 **{**stage_params("simulate"), "render_for_rectify": bad})  # past the params class's type check


def test_refuses_to_overwrite_unrelated_folder(tmp_path):
    (tmp_path / "precious.txt").write_text("keep me")
    with pytest.raises(FileExistsError):
        R.simulate_scene_recording("toaster", 0, tmp_path, max_frames=1)
    assert (tmp_path / "precious.txt").exists()


def test_camera_streams_write_every_frame_in_batches_and_refuse_a_skipped_one(tmp_path):
    class Cam:
        width, height = 6, 4

    gt = GroundTruth(tmp_path / "gt.zarr")
    depth, mask = gt.camera_streams({"cam": Cam()}, 37, "z-depth")  # 37 = 2 batches of 16 and 5 left over
    frames = np.random.default_rng(0).random((37, 4, 6)).astype(np.float32)
    for k in range(37):
        depth["cam"][k] = frames[k]
        mask["cam"][k] = np.full((4, 6), k, np.int16)
    gt.flush()
    stored = zarr.open_group(str(tmp_path / "gt.zarr"), mode="r")
    np.testing.assert_array_equal(stored["cameras/cam/depth"][:], frames)
    np.testing.assert_array_equal(stored["cameras/cam/mask"][:, 0, 0], np.arange(37))
    with pytest.raises(IndexError, match="frame 2 written out of order"):
        d2, _ = gt.camera_streams({"cam2": Cam()}, 4, "z-depth")
        d2["cam2"][0] = frames[0]
        d2["cam2"][2] = frames[2]
