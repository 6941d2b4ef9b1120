"""Hands without MPS: the fisheye stereo triangulation (exact on the Gen 2 calibration), the
ingest.hands setting and its messages without MediaPipe, and — where MediaPipe is installed —
MediaPipe on the real Aria Gen 2 sample against its on-device hand tracking."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from aina_pipe.sources.shared import GEN2_SAMPLE_VRS, aria_sample
from stereo_fixtures import gen2_front_calibrations, run_stage

pytest.importorskip("projectaria_tools.core", reason="projectaria-tools is not installed")
REPO = Path(__file__).resolve().parents[2]
VRS = aria_sample(*GEN2_SAMPLE_VRS)
needs_sample = pytest.mark.skipif(not VRS.is_file(), reason=f"Aria sample not found at {VRS}")


def _project(calib, X_device):
    from aina_pipe.sources.aria import project_points

    T = np.linalg.inv(calib.T_device_camera)
    return project_points(calib, X_device @ T[:3, :3].T + T[:3, 3], checks=False)


def test_fisheye_pair_triangulation_recovers_device_points():
    from aina_pipe.perception.stereo_hands import triangulate_fisheye_pair

    left, right = gen2_front_calibrations()
    rng = np.random.default_rng(3)
    ahead = left.T_device_camera[:3, :3] @ np.array([0.0, 0.0, 1.0])   # the left camera's axis, device frame
    X = left.T_device_camera[:3, 3] + np.outer(rng.uniform(0.2, 0.6, 21), ahead) + rng.normal(0, 0.05, (21, 3))
    kl, kr = _project(left, X), _project(right, X)
    got, err = triangulate_fisheye_pair(kl, kr, left, right)
    np.testing.assert_allclose(got, X, atol=1e-6)
    assert np.nanmax(err) < 1e-3
    kr[4] += [0.0, 25.0]                                  # off its epipolar line (~15 px): dropped
    kl[7] = np.nan                                                       # unseen in one view: NaN
    got, _ = triangulate_fisheye_pair(kl, kr, left, right, max_reprojection_px=8.0, max_depth_m=1.5)
    assert np.isnan(got[[4, 7]]).all() and np.isfinite(np.delete(got, [4, 7], axis=0)).all()


def _aria_ingest(tmp, **params):
    from stages.ingest import ingest

    return run_stage(ingest, tmp, recording={"id": "gen2", "kind": "aria_vrs", "path": str(VRS)}, simulate=None,
                     **{"rate_hz": 10.0, "rgb_scale": 0.0, **params})


def test_ingest_hands_names_a_bad_setting_and_a_missing_mediapipe(tmp_path, monkeypatch):
    from aina_pipe.perception.backends import BackendUnavailable

    with pytest.raises(ValueError, match=r"ingest.hands='openpose': must be one of 'auto', 'mps', 'stereo_mediapipe'"):
        _aria_ingest(tmp_path / "a", hands="openpose")
    if not VRS.is_file():
        pytest.skip(f"Aria sample not found at {VRS}")
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    with pytest.raises(BackendUnavailable, match="ingest.hands=stereo_mediapipe needs MediaPipe.*make setup"):
        _aria_ingest(tmp_path / "b", hands="stereo_mediapipe")
    entry, attrs = _aria_ingest(tmp_path / "c", hands="auto")           # on-device tracking: MediaPipe not needed
    assert attrs["hand_source"].startswith("vrs:") and "hand_landmarks" in entry


@needs_sample
def test_stereo_mediapipe_hands_on_the_gen2_sample(tmp_path):
    """The left hand is in both front SLAM images: MediaPipe's landmarks, triangulated, lie within
    3 cm (median) of the on-device hand tracking; its 2D landmarks within 12 px of it projected."""
    pytest.importorskip("mediapipe", reason="MediaPipe is not installed (make setup installs it)")
    from aina_pipe.perception.stereo_hands import stereo_mediapipe_hands
    from aina_pipe.sources.aria import read_aria_recording, vrs_hand_tracking
    from aina_pipe.sources.sampling import nearest
    from aina_pipe.sources.vrs import open_vrs

    rec = read_aria_recording(VRS, rate_hz=None)
    hands, _ = vrs_hand_tracking(open_vrs(VRS, check_integrity=False), rec.timestamps_ns)
    idx, _ = nearest(hands.timestamps_ns, rec.timestamps_ns)
    st = stereo_mediapipe_hands(zip(rec.slam_left, rec.slam_right), rec.calib_left, rec.calib_right, side="left")
    ref = hands.left_landmarks_device[idx]
    assert st["valid"].sum() >= 2
    err = np.linalg.norm(st["landmarks"] - ref, axis=-1)
    assert np.nanmedian(err) < 0.03
    seen = st["score"][:, 0] > 0
    px = np.linalg.norm(st["keypoints"][seen, 0] - np.stack([_project(rec.calib_left, x) for x in ref[seen]]), axis=-1)
    assert np.nanmedian(px) < 12.0
    # the right hand is outside the left camera's view in this sample: never triangulated, no error
    right = stereo_mediapipe_hands(zip(rec.slam_left, rec.slam_right), rec.calib_left, rec.calib_right)
    assert not right["valid"].any() and np.isnan(right["landmarks"]).all()

    entry, attrs = _aria_ingest(tmp_path / "i", hands="stereo_mediapipe")
    assert attrs["hand_source"] == "stereo_mediapipe" and attrs["mediapipe_version"] == "0.10.21"
    assert entry["hand_landmarks"].shape == (3, 21, 3) and entry.array_attrs("hand_landmarks")["frame"] == "device"
    assert entry["hand_keypoints_slam"].shape == (3, 2, 21, 2)


@needs_sample
def test_mediapipe_hands2d_backend_on_real_rgb_frames(tmp_path):
    """hands2d.backend=mediapipe on an RGB view made of the Gen 2 sample's RGB frames finds the
    person's right hand near the on-device tracking's projection."""
    pytest.importorskip("mediapipe", reason="MediaPipe is not installed (make setup installs it)")
    from stereo_fixtures import FakeEntry

    from aina_pipe.sources.aria import read_aria_recording, read_aria_rgb, vrs_hand_tracking
    from aina_pipe.sources.sampling import nearest
    from aina_pipe.sources.vrs import open_vrs
    from stages.hands2d import hands2d

    rec = read_aria_recording(VRS, rate_hz=10.0, load_images=False)
    calib, _, frames = read_aria_rgb(VRS, rec.timestamps_ns, scale=0.5)
    rgb = np.stack([img for _, img in frames])
    ingest = FakeEntry({"rgb_aria": rgb, "timestamps_ns": rec.timestamps_ns}, {"cameras": ["aria"]})
    entry, attrs = run_stage(hands2d, tmp_path / "h", recording={"id": "gen2"}, ingest=ingest, backend="auto")
    assert attrs["backend"] == "mediapipe" and attrs["mediapipe_version"] == "0.10.21"
    hands, _ = vrs_hand_tracking(open_vrs(VRS, check_integrity=False), rec.timestamps_ns)
    ref = hands.right_landmarks_device[nearest(hands.timestamps_ns, rec.timestamps_ns)[0]]
    kp = entry["keypoints"][:, 0]
    seen = entry["score"][:, 0] > 0
    assert seen.sum() >= 2
    px = np.linalg.norm(kp[seen] - np.stack([_project(calib, x) for x in ref[seen]]), axis=-1)
    assert np.nanmedian(px) < 30.0                     # 1008 x 756 px; ~19 px measured (make bench)
