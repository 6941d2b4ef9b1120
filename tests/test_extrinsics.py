"""Stereo calibration on real recordings: a rectified frame that small calibration changes move
little (Gen 1 and Gen 2), the right camera's rotation refined from matched features, and MPS
online calibration. Uses projectaria_tools and the real samples in ../shared/data/aria."""
import os
from pathlib import Path

import numpy as np
import pytest

from stereo_fixtures import gen2_front_calibrations

pytest.importorskip("projectaria_tools.core", reason="projectaria-tools is not installed")

# beside the repository; AINA_SHARED_DIR points elsewhere (a clone outside the project's folder)
ARIA = Path(os.environ.get("AINA_SHARED_DIR", Path(__file__).resolve().parents[2] / "shared")) / "data/aria"
ONLINE = ARIA / "gen1_mps/trajectory/online_calibration.jsonl"


def _rotvec(w):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(w).as_matrix()


def _angle_deg(R):
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def _gen1_extrinsics():
    if not ONLINE.is_file():
        pytest.skip(f"{ONLINE} not found (the real Aria samples live in ../shared/data/aria)")
    from projectaria_tools.core import mps

    oc = mps.read_online_calibration(str(ONLINE))[0]
    return [oc.get_camera_calib(lab).get_transform_device_camera().to_matrix()
            for lab in ("camera-slam-left", "camera-slam-right")]


@pytest.mark.parametrize("gen", ["gen1", "gen2"])
def test_a_small_turn_of_the_right_camera_turns_the_rectified_frame_little(gen):
    from aina_pipe.geometry.rectify import rectified_frame

    T_dl, T_dr = _gen1_extrinsics() if gen == "gen1" else [c.T_device_camera for c in gen2_front_calibrations()]
    R0 = T_dl[:3, :3] @ rectified_frame(T_dl, T_dr)
    rng = np.random.default_rng(7)
    for _ in range(50):
        w = rng.normal(size=3)
        T = T_dr.copy()
        T[:3, :3] = T_dr[:3, :3] @ _rotvec(np.radians(0.8) * w / np.linalg.norm(w))
        assert _angle_deg(R0.T @ T_dl[:3, :3] @ rectified_frame(T_dl, T)) < 0.8   # was up to 51° on Gen 1
    R = rectified_frame(T_dl, T_dr)
    T_lr = np.linalg.inv(T_dl) @ T_dr
    a, b = (np.degrees(np.arccos(R[:, 2] @ z)) for z in (np.array([0, 0, 1.0]), T_lr[:3, 2]))
    assert abs(a - b) < 1.5   # forward about halfway between the two optical axes (Gen 1: 38.3° / 39.5°)
