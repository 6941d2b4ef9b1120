"""Tests of the real-Aria readers (aina_pipe.sources.aria) on the projectaria_tools sample files.

The samples live outside the repository, in ``<repo>/../shared/data/aria`` (never
copied into the project); the tests skip with a reason when that folder or
projectaria_tools is absent.
"""

from __future__ import annotations

import csv
import json
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aina_pipe.sources.shared import aria_sample

DATA = aria_sample()
GEN2_VRS = DATA / "gen2/aria_gen2_unit_test_sequence.vrs"
MPS_DIR = DATA / "gen1_mps"
MPS_TRAJ = MPS_DIR / "trajectory/closed_loop_trajectory_geo_available.csv"
MPS_HANDS = {v: MPS_DIR / f"hand_tracking/hand_tracking_results_{v}.csv" for v in ("v1", "v2")}
REPO = Path(__file__).resolve().parents[2]

if not GEN2_VRS.is_file():
    pytest.skip(
        f"Aria sample data not found at {DATA} (expected shared/data/aria beside the repository)",
        allow_module_level=True,
    )
pytest.importorskip(
    "projectaria_tools.core", reason="projectaria-tools is not installed (pip install projectaria-tools==2.3.0)"
)

from aina_pipe.sources import aria  # noqa: E402
from aina_pipe.sources.errors import RecordingError  # noqa: E402

LEFT, RIGHT = "slam-front-left", "slam-front-right"


@pytest.fixture(scope="module")
def device():
    return aria.read_aria_device_calibration(GEN2_VRS)


@pytest.fixture(scope="module")
def rec():
    return aria.read_aria_recording(GEN2_VRS, rate_hz=10.0)


@pytest.fixture(scope="module")
def rec_all():
    return aria.read_aria_recording(GEN2_VRS, rate_hz=None)


@pytest.fixture(scope="module")
def provider():
    from projectaria_tools.core import data_provider

    return data_provider.create_vrs_data_provider(str(GEN2_VRS))


def _assert_rigid(T: np.ndarray) -> None:
    assert T.shape == (4, 4) and T.dtype == np.float64
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


# ---------------------------------------------------------------- module hygiene


def test_import_does_not_load_projectaria_tools():
    code = (
        "import sys, aina_pipe.sources.aria, aina_pipe.sources.errors; "
        "print(any(m.startswith('projectaria_tools') for m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert out.stdout.strip() == "False"


# ---------------------------------------------------------------- calibration


def test_stream_and_camera_labels(device, provider):
    streams = {provider.get_label_from_stream_id(s) for s in provider.get_all_streams()}
    assert {LEFT, RIGHT, "slam-side-left", "slam-side-right", "handtracking", "vio",
            "vio_high_frequency"} <= streams
    assert device.device_version == "Gen2"
    assert device.front_slam_labels == (LEFT, RIGHT)
    assert device.origin_label == LEFT
    for cam in (device.slam_left, device.slam_right):
        assert cam.model == "FISHEYE624"
        assert cam.params.shape == (15,) and cam.params.dtype == np.float64  # f, cx, cy, k0-5, p0-1, s0-3
        assert cam.image_size == (512, 512)
        assert cam.valid_radius_px == pytest.approx(300.0)
        # Fisheye624 has a single focal length
        assert cam.focal_lengths[0] == pytest.approx(cam.focal_lengths[1])
    assert device.slam_left.params[0] == pytest.approx(245.0603, abs=1e-3)
    np.testing.assert_allclose(device.slam_left.principal_point, [254.0866, 259.1346], atol=1e-3)


def test_T_device_camera_is_rigid_and_left_is_origin(device):
    for cam in device.cameras.values():
        _assert_rigid(cam.T_device_camera)
    np.testing.assert_allclose(device.slam_left.T_device_camera, np.eye(4), atol=1e-12)


def test_front_slam_baseline_and_divergence(device):
    T_lr = device.T_left_right
    _assert_rigid(T_lr)
    baseline = device.baseline_m
    print(f"front SLAM baseline: {baseline:.4f} m, translation {T_lr[:3, 3]}")
    assert 0.12 < baseline < 0.15  # measured 0.1357 m on the sample device
    np.testing.assert_allclose(T_lr[:3, 3], [0.1275, 0.0206, -0.0416], atol=1e-3)
    axes_deg = math.degrees(math.acos(T_lr[:3, :3][:, 2] @ np.array([0.0, 0.0, 1.0])))
    print(f"front SLAM optical axes diverge by {axes_deg:.1f} deg")
    assert 30.0 < axes_deg < 45.0  # ~36.5 deg on Gen 2


def test_project_unproject_round_trip(device):
    rng = np.random.default_rng(0)
    for cam in (device.slam_left, device.slam_right):
        # directions up to 55 deg off axis, depths 0.2-3 m: inside the 300 px valid radius
        theta = rng.uniform(0, math.radians(55), 200)
        phi = rng.uniform(-math.pi, math.pi, 200)
        d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], 1)
        pts = d * rng.uniform(0.2, 3.0, (200, 1))
        px = cam.project(pts)
        assert px.shape == (200, 2) and np.all(np.isfinite(px))
        assert np.all((px >= 0) & (px < 512))
        rays = aria.unproject_pixels(cam, px)
        np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
        err = np.linalg.norm(rays - d, axis=1)
        assert err.max() < 1e-6, err.max()
        # and pixel -> ray -> pixel
        np.testing.assert_allclose(aria.project_points(cam.calib, rays), px, atol=1e-6)
        # single point API and invalid points
        assert cam.project(pts[0]).shape == (2,)
        assert np.all(np.isnan(cam.project([0.0, 0.0, -1.0])))  # behind the camera
        assert np.all(np.isnan(cam.unproject([5.0, 5.0])))  # corner: outside the valid radius


def test_calibration_dict_and_pickle_round_trip(device):
    cam = device.slam_right
    d = json.loads(json.dumps(cam.to_dict()))
    rebuilt = aria.camera_calibration_from_dict(d)
    pickled = pickle.loads(pickle.dumps(cam))
    pts = np.array([[0.1, -0.05, 0.6], [-0.3, 0.2, 1.5], [0.0, 0.0, 0.4]])
    for other in (rebuilt, pickled):
        np.testing.assert_allclose(other.project(pts), cam.project(pts), atol=1e-9)
        np.testing.assert_allclose(other.T_device_camera, cam.T_device_camera, atol=1e-12)
        assert other.model == cam.model and other.image_size == cam.image_size


# ---------------------------------------------------------------- recording


def test_images_match_calibration(rec):
    for imgs, cam in ((rec.slam_left, rec.calib_left), (rec.slam_right, rec.calib_right)):
        assert imgs.dtype == np.uint8
        assert imgs.shape == (len(rec), cam.height, cam.width)
        assert all(im.std() > 5 for im in imgs)  # real image content, not blank frames
    assert rec.left_label == LEFT and rec.right_label == RIGHT
    assert not np.array_equal(rec.slam_left[0], rec.slam_right[0])


def test_timestamps_resampled_at_rate(rec, provider):
    from projectaria_tools.core.sensor_data import TimeDomain

    ts = rec.timestamps_ns
    assert ts.dtype == np.int64 and ts.ndim == 1
    # 9 frames at 30 Hz span 0.267 s -> targets at 0, 0.1, 0.2 s
    assert len(ts) == 3
    assert np.all(np.diff(ts) > 0)
    np.testing.assert_allclose(np.diff(ts), 1e8, atol=1)
    for label, native in rec.native_rate_hz.items():
        assert native == pytest.approx(30.0, rel=1e-3), label
    for idx, cap, off, label in (
        (rec.left_frame_indices, rec.left_timestamps_ns, rec.left_offsets_ns, LEFT),
        (rec.right_frame_indices, rec.right_timestamps_ns, rec.right_offsets_ns, RIGHT),
    ):
        stream = np.array(provider.get_timestamps_ns(provider.get_stream_id_from_label(label),
                                                     TimeDomain.DEVICE_TIME))
        np.testing.assert_array_equal(cap, stream[idx])
        np.testing.assert_array_equal(off, cap - ts)
        assert np.abs(off).max() < 2_000_000  # nearest of a 30 Hz stream, cameras hardware-synced
    np.testing.assert_array_equal(rec.left_frame_indices, [0, 3, 6])


def test_native_rate_keeps_every_frame(rec_all, rec):
    assert len(rec_all) == 9
    np.testing.assert_array_equal(rec_all.left_offsets_ns, 0)
    np.testing.assert_array_equal(rec_all.left_frame_indices, np.arange(9))
    assert np.abs(rec_all.right_offsets_ns).max() < 2_000_000
    np.testing.assert_array_equal(rec_all.slam_left[[0, 3, 6]], rec.slam_left)


def test_max_frames_and_no_images(rec):
    short = aria.read_aria_recording(GEN2_VRS, rate_hz=10.0, max_frames=2, load_images=False)
    assert len(short) == 2 and short.slam_left is None
    np.testing.assert_array_equal(short.timestamps_ns, rec.timestamps_ns[:2])
    frames = list(aria.iter_aria_stereo_frames(GEN2_VRS, short.left_frame_indices, short.right_frame_indices))
    assert [k for k, _, _ in frames] == [0, 1]
    np.testing.assert_array_equal(frames[1][1], rec.slam_left[1])
    np.testing.assert_array_equal(frames[1][2], rec.slam_right[1])


def test_rate_above_camera_rate_is_rejected():
    with pytest.raises(ValueError, match="exceeds the camera rate"):
        aria.read_aria_recording(GEN2_VRS, rate_hz=60.0, load_images=False)
    with pytest.raises(ValueError):
        aria.read_aria_recording(GEN2_VRS, rate_hz=0.0, load_images=False)


def test_trajectory_from_on_device_vio(rec, rec_all, provider):
    assert rec.trajectory_source == "vrs:vio_high_frequency"
    assert rec.trajectory_missing_reason is None
    assert rec.T_world_device.shape == (len(rec), 4, 4) and rec.T_world_device.dtype == np.float64
    assert rec.pose_valid.all()
    for T in rec.T_world_device:
        _assert_rigid(T)
    # Cross-check the interpolated 800 Hz poses against the independent 10 Hz VIO stream
    # (T_odometry_bodyimu @ T_bodyimu_device), whose samples fall on left frames 2, 5, 8.
    sid = provider.get_stream_id_from_label("vio")
    for i in range(provider.get_num_data(sid)):
        v = provider.get_vio_data_by_index(sid, i)
        k = int(np.flatnonzero(rec_all.timestamps_ns == v.capture_timestamp_ns)[0])
        T_ref = (np.asarray(v.transform_odometry_bodyimu.to_matrix(), dtype=np.float64)
                 @ np.asarray(v.transform_bodyimu_device.to_matrix(), dtype=np.float64))
        T = rec_all.T_world_device[k]
        assert np.linalg.norm(T[:3, 3] - T_ref[:3, 3]) < 2e-3
        assert _angle_deg(T[:3, :3], T_ref[:3, :3]) < 0.2
    # the head moves: poses differ between frames
    assert np.linalg.norm(rec.T_world_device[-1, :3, 3] - rec.T_world_device[0, :3, 3]) > 0.01


def test_right_hand_landmarks_from_on_device_tracking(rec, provider):
    lm = rec.right_hand_landmarks_device
    # same numbers as the raw on-device sample nearest to each target time, right hand (not left)
    sid = provider.get_stream_id_from_label("handtracking")
    raw = [provider.get_hand_pose_data_by_index(sid, i) for i in range(provider.get_num_data(sid))]
    raw_ts = np.array([r.tracking_timestamp.total_seconds() for r in raw])
    for k, t in enumerate(rec.timestamps_ns):
        nearest = raw[int(np.argmin(np.abs(raw_ts - t / 1e9)))]
        np.testing.assert_allclose(lm[k], np.asarray(nearest.right_hand.landmark_positions_device))
        left = np.asarray(nearest.left_hand.landmark_positions_device)
        assert lm[k, :, 0].mean() > left[:, 0].mean() + 0.2  # device x points to the wearer's right
    assert rec.hand_source == "vrs:handtracking" and rec.hand_missing_reason is None
    assert lm.shape == (len(rec), 21, 3) and lm.dtype == np.float64
    assert rec.right_hand_valid.all() and np.all(rec.right_hand_confidence > 0.9)
    assert np.abs(rec.right_hand_offsets_ns).max() < 5_000_000
    wrist = lm[:, aria.WRIST_INDEX]
    for tip, distal in zip(aria.FINGERTIP_INDICES, (7, 10, 13, 16, 19)):
        # Aria order: fingertips 0-4 are further from the wrist than their distal joints
        d_tip = np.linalg.norm(lm[:, tip] - wrist, axis=1)
        d_distal = np.linalg.norm(lm[:, distal] - wrist, axis=1)
        assert np.all(d_tip > d_distal)
        assert np.all((d_tip > 0.05) & (d_tip < 0.25))
    palm = lm[:, aria.PALM_CENTER_INDEX]
    assert np.all(np.linalg.norm(palm - wrist, axis=1) < 0.1)
    assert rec.right_fingertips_device.shape == (len(rec), 5, 3)
    # device frame: the right hand projects into the right front SLAM image
    cam = rec.calib_right
    T_cam_device = np.linalg.inv(cam.T_device_camera)
    for frame in lm:
        pc = frame @ T_cam_device[:3, :3].T + T_cam_device[:3, 3]
        px = cam.project(pc)
        assert np.all(np.isfinite(px)) and np.all((px >= 0) & (px < 512))


def test_attrs_are_json(rec):
    attrs = json.loads(json.dumps(rec.attrs()))
    assert attrs["num_frames"] == len(rec) and attrs["cameras"] == [LEFT, RIGHT]
    assert attrs["baseline_m"] == pytest.approx(rec.device_calibration.baseline_m)
    assert attrs["hand_landmark_order"][0] == "thumb_fingertip" and attrs["hand_landmark_order"][20] == "palm_center"


# ---------------------------------------------------------------- MPS


def test_read_mps_trajectory():
    traj = aria.read_mps_trajectory(MPS_TRAJ)
    with open(MPS_TRAJ, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(traj) == len(rows) == 199
    assert traj.timestamps_ns.dtype == np.int64 and np.all(np.diff(traj.timestamps_ns) > 0)
    assert traj.T_world_device.shape == (199, 4, 4)
    for k in (0, 100, 198):
        row = rows[k]
        assert traj.timestamps_ns[k] == int(row["tracking_timestamp_us"]) * 1000
        # projectaria_tools hands timestamps to Python as datetime.timedelta: microsecond resolution
        assert traj.utc_timestamps_ns[k] == int(row["utc_timestamp_ns"]) // 1000 * 1000
        t = [float(row[f"t{a}_world_device"]) for a in "xyz"]
        np.testing.assert_allclose(traj.T_world_device[k, :3, 3], t, atol=1e-9)
        _assert_rigid(traj.T_world_device[k])
        x, y, z, w = (float(row[f"q{a}_world_device"]) for a in "xyzw")
        n = math.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / n, y / n, z / n, w / n
        R = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        np.testing.assert_allclose(traj.T_world_device[k, :3, :3], R, atol=1e-6)
    assert traj.graph_uids[0] == rows[0]["graph_uid"]


@pytest.mark.parametrize("version", ["v1", "v2"])
def test_read_mps_hand_tracking(version):
    ht = aria.read_mps_hand_tracking(MPS_HANDS[version])
    with open(MPS_HANDS[version], newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(ht) == len(rows) == 8
    assert ht.right_landmarks_device.shape == (8, 21, 3)
    assert ht.left_landmarks_device.shape == (8, 21, 3)
    np.testing.assert_array_equal(ht.timestamps_ns, [int(r["tracking_timestamp_us"]) * 1000 for r in rows])
    np.testing.assert_array_equal(ht.right_valid, [float(r["right_tracking_confidence"]) > 0 for r in rows])
    np.testing.assert_array_equal(ht.left_valid, [float(r["left_tracking_confidence"]) > 0 for r in rows])
    assert ht.right_valid.sum() == 3 and ht.left_valid.sum() == 3
    assert np.all(np.isnan(ht.right_landmarks_device[~ht.right_valid]))
    for k in np.flatnonzero(ht.right_valid):
        expected = [[float(rows[k][f"t{a}_right_landmark_{i}_device"]) for a in "xyz"] for i in range(21)]
        np.testing.assert_allclose(ht.right_landmarks_device[k], expected, atol=1e-9)
        _assert_rigid(ht.right_T_device_wrist[k])
        # wrist transform origin = wrist landmark (index 5)
        np.testing.assert_allclose(ht.right_T_device_wrist[k, :3, 3], ht.right_landmarks_device[k, 5], atol=1e-4)


def test_mps_v1_and_v2_agree():
    a, b = (aria.read_mps_hand_tracking(MPS_HANDS[v]) for v in ("v1", "v2"))
    np.testing.assert_array_equal(a.timestamps_ns, b.timestamps_ns)
    np.testing.assert_allclose(a.right_landmarks_device, b.right_landmarks_device, equal_nan=True)


_TRAJ_HEADER = (
    "graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,"
    "qx_world_device,qy_world_device,qz_world_device,qw_world_device,device_linear_velocity_x_device,"
    "device_linear_velocity_y_device,device_linear_velocity_z_device,angular_velocity_x_device,"
    "angular_velocity_y_device,angular_velocity_z_device,gravity_x_world,gravity_y_world,gravity_z_world,"
    "quality_score"
)


def test_mps_trajectory_is_interpolated_at_frame_times(tmp_path, rec_all):
    """A synthetic closed-loop trajectory on the Gen 2 recording's clock, sampled every 50 ms:
    constant yaw rate (0.5 rad per sample) and constant velocity, so the pose at every frame
    time is known exactly and must come out of the slerp/linear interpolation."""
    t0_us = int(rec_all.timestamps_ns[0] // 1000) - 40_000
    step_us, yaw_per_step, v = 50_000, 0.5, np.array([0.1, -0.02, 0.03])  # v in m per step
    rows = [_TRAJ_HEADER]
    for k in range(10):
        a = yaw_per_step * k
        x, y, z = v * k
        rows.append(f"g1,{t0_us + k * step_us},0,{x},{y},{z},0,0,{math.sin(a / 2)},{math.cos(a / 2)},"
                    "0,0,0,0,0,0,0,0,-9.81,1")
    (tmp_path / "slam").mkdir()
    (tmp_path / "slam/closed_loop_trajectory.csv").write_text("\n".join(rows) + "\n")
    r = aria.read_aria_recording(GEN2_VRS, rate_hz=None, mps_dir=tmp_path, load_images=False)
    assert r.trajectory_source == f"mps:{tmp_path / 'slam/closed_loop_trajectory.csv'}"
    assert r.pose_valid.all()
    s = (r.timestamps_ns / 1000 - t0_us) / step_us  # fractional sample index per frame
    assert np.any(np.abs(s - np.round(s)) > 0.2)  # frames fall between samples
    for T, sk in zip(r.T_world_device, s):
        a = yaw_per_step * sk
        R = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        np.testing.assert_allclose(T[:3, :3], R, atol=1e-6)
        np.testing.assert_allclose(T[:3, 3], v * sk, atol=1e-6)
    # the on-device hand tracking is still used (no MPS hand file in that folder)
    assert r.hand_source == "vrs:handtracking"


def test_mps_from_another_recording_is_rejected(tmp_path):
    # the gen1 MPS sample belongs to a different recording: no time overlap with the Gen 2 VRS
    with pytest.raises(RecordingError, match="no overlap") as e:
        aria.read_aria_recording(GEN2_VRS, mps_dir=MPS_DIR, load_images=False)
    assert "closed_loop_trajectory" in str(e.value)
    only_hands = tmp_path / "mps" / "hand_tracking"
    only_hands.mkdir(parents=True)
    (only_hands / "hand_tracking_results.csv").symlink_to(MPS_HANDS["v2"])
    with pytest.raises(RecordingError, match="no overlap") as e:
        aria.read_aria_recording(GEN2_VRS, mps_dir=tmp_path / "mps", load_images=False)
    assert "hand_tracking_results.csv" in str(e.value)
    # prefer_mps=False ignores the folder and uses the on-device results
    r = aria.read_aria_recording(GEN2_VRS, mps_dir=MPS_DIR, load_images=False, prefer_mps=False)
    assert r.trajectory_source == "vrs:vio_high_frequency" and r.hand_source == "vrs:handtracking"


def test_mps_missing_or_empty_csv(tmp_path):
    with pytest.raises(RecordingError, match="not found") as e:
        aria.read_mps_trajectory(tmp_path / "nope.csv")
    assert "nope.csv" in str(e.value)
    header_only = tmp_path / "closed_loop_trajectory.csv"
    header_only.write_text(MPS_TRAJ.read_text().splitlines()[0] + "\n")
    with pytest.raises(RecordingError, match="no pose"):
        aria.read_mps_trajectory(header_only)
    garbage = tmp_path / "hand_tracking_results.csv"
    garbage.write_text("a,b\n1,2\n")
    with pytest.raises(RecordingError, match="no row"):
        aria.read_mps_hand_tracking(garbage)
    with pytest.raises(RecordingError, match="MPS folder not found"):
        aria.read_aria_recording(GEN2_VRS, mps_dir=tmp_path / "no_such_dir", load_images=False)


# ---------------------------------------------------------------- broken recordings


@pytest.mark.parametrize("fraction", [0.01, 0.5, 0.999])
def test_truncated_vrs_raises(tmp_path, fraction):
    data = GEN2_VRS.read_bytes()
    bad = tmp_path / f"cut_{fraction}.vrs"
    bad.write_bytes(data[: int(len(data) * fraction)])
    for call in (aria.read_aria_recording, aria.read_aria_device_calibration, aria.check_vrs_file):
        with pytest.raises(RecordingError, match="truncated") as e:
            call(bad)
        assert str(bad) in str(e.value) and e.value.path == str(bad)


def test_vrs_alone_hides_truncation(tmp_path):
    """Why the record-chain check exists: VRS opens a cut file and just returns fewer frames."""
    data = GEN2_VRS.read_bytes()
    bad = tmp_path / "half.vrs"
    bad.write_bytes(data[: len(data) // 2])
    r = aria.read_aria_recording(bad, rate_hz=None, check_integrity=False, load_images=False)
    assert 0 < len(r) < 9
    assert aria.check_vrs_file(GEN2_VRS) == 999  # the complete sample: 999 records


def test_corrupt_record_chain_raises(tmp_path):
    data = bytearray(GEN2_VRS.read_bytes())
    # record #2 starts right after the index (80 + 95562) and description (6324) records;
    # overwrite its previous-record-size field
    off = 80 + 95562 + 6324
    data[off + 4: off + 8] = (12345).to_bytes(4, "little")
    bad = tmp_path / "corrupt.vrs"
    bad.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="corrupt") as e:
        aria.read_aria_recording(bad)
    assert str(bad) in str(e.value)


def test_missing_empty_and_non_vrs_files(tmp_path):
    missing = tmp_path / "missing.vrs"
    with pytest.raises(RecordingError, match="not found") as e:
        aria.read_aria_recording(missing)
    assert isinstance(e.value, ValueError) and str(missing) in str(e.value)
    empty = tmp_path / "empty.vrs"
    empty.write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        aria.read_aria_recording(empty)
    text = tmp_path / "notes.vrs"
    text.write_bytes(b"this is not a recording\n" * 10)
    with pytest.raises(RecordingError, match="not a VRS file") as e:
        aria.read_aria_device_calibration(text)
    assert str(text) in str(e.value)


def test_missing_camera_stream_raises():
    with pytest.raises(RecordingError, match="no 'slam-rear-centre' stream") as e:
        aria.read_aria_recording(GEN2_VRS, camera_labels=(LEFT, "slam-rear-centre"), load_images=False)
    assert str(GEN2_VRS) in str(e.value) and "slam-front-right" in str(e.value)  # lists what exists
    assert aria.find_front_slam_labels(["camera-rgb", "slam-side-left"]) is None
    assert aria.find_front_slam_labels(["camera-slam-left", "camera-slam-right"]) == (
        "camera-slam-left", "camera-slam-right")


def test_recording_error_pickles():
    err = pickle.loads(pickle.dumps(RecordingError("/x/y.vrs", "file not found")))
    assert isinstance(err, ValueError)
    assert (err.path, err.problem, str(err)) == ("/x/y.vrs", "file not found", "/x/y.vrs: file not found")
