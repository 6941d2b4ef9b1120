"""Bad simulated recording folders: each gives a clear error naming the recording folder
(missing calibration, missing hand tracking, a CSV without a needed column, a gap in the frame
timestamps), and through the engine the other recordings of the task still complete."""
import csv
import shutil

import numpy as np
import pytest

from aina_pipe.sources.errors import RecordingError
from aina_pipe.sources.simulated import read_sim_wild

pytest.importorskip("projectaria_tools.core", reason="projectaria-tools is not installed")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from aina_pipe.sim.recording import simulate_wild_recording

    out = tmp_path_factory.mktemp("bad") / "good"
    simulate_wild_recording("toaster", 5, out, max_frames=5, render_rgb=False)
    return out


def _copy(folder, tmp_path, name):
    dst = tmp_path / name
    shutil.copytree(folder, dst)
    return dst


def test_the_good_folder_reads(folder):
    assert len(read_sim_wild(folder)["timestamps_ns"]) == 5


def test_missing_calibration(folder, tmp_path):
    bad = _copy(folder, tmp_path, "no-calib")
    (bad / "calibration.json").unlink()
    with pytest.raises(RecordingError, match=r"no-calib.*calibration.json is missing"):
        read_sim_wild(bad)


def test_missing_hand_tracking(folder, tmp_path):
    bad = _copy(folder, tmp_path, "no-hands")
    (bad / "mps/hand_tracking/hand_tracking_results.csv").unlink()
    with pytest.raises(RecordingError, match=r"no-hands.*hand_tracking_results.csv"):
        read_sim_wild(bad)


def test_csv_with_a_missing_column(folder, tmp_path):
    bad = _copy(folder, tmp_path, "no-column")
    path = bad / "mps/slam/closed_loop_trajectory.csv"
    rows = list(csv.DictReader(path.open()))
    cols = [c for c in rows[0] if c != "qw_world_device"]
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(RecordingError, match=r"no-column.*closed_loop_trajectory.csv"):
        read_sim_wild(bad)


def test_gap_in_frame_timestamps(folder, tmp_path):
    bad = _copy(folder, tmp_path, "gap")
    lines = (bad / "frames.csv").read_text().splitlines()
    (bad / "frames.csv").write_text("\n".join(lines[:3] + lines[4:]) + "\n")   # frame 2 is gone
    with pytest.raises(RecordingError, match=r"gap.*frames.csv.*gap of 200 ms after frame 1"):
        read_sim_wild(bad)


def test_ingest_reads_the_simulated_rgb_stream(tmp_path):
    from aina_pipe.sim.recording import simulate_wild_recording
    from stages.ingest import ingest
    from stereo_fixtures import run_stage

    folder = tmp_path / "rgb"
    simulate_wild_recording("toaster", 6, folder, max_frames=2, render_rgb=True)

    class Simulated:
        def files(self, name):
            return folder

    out, attrs = run_stage(ingest, tmp_path / "entry", recording={"id": "w", "kind": "sim_wild"}, simulate=Simulated())
    assert out["rgb"].shape == (2, 252, 336, 3) and out["rgb"].std() > 5
    assert out.array_attrs("rgb")["frame"] == "camera-rgb" and attrs["calib_rgb"]["width"] == 336


def test_trajectory_without_gravity_or_with_a_varying_one(folder, tmp_path):
    from trajectory_fixtures import drop_gravity_columns, rotate_trajectory_csv

    bare = _copy(folder, tmp_path, "no-gravity")
    path = bare / "mps/slam/closed_loop_trajectory.csv"
    drop_gravity_columns(folder / "mps/slam/closed_loop_trajectory.csv", path)
    rec = read_sim_wild(bare)
    assert rec["warnings"] == [f"{path}: the trajectory stores no gravity (gravity_x/y/z_world): its world is "
                               "assumed z up"]
    np.testing.assert_allclose(rec["T_world_device"], read_sim_wild(folder)["T_world_device"], atol=1e-8)
    tilted = _copy(folder, tmp_path, "tilted")
    g = np.tile([0.0, 0.0, -9.81], (5, 1))
    g[-1] = [0.0, 9.81 * np.sin(0.1), -9.81 * np.cos(0.1)]                    # one sample 5.7° off
    rotate_trajectory_csv(folder / "mps/slam/closed_loop_trajectory.csv",
                          tilted / "mps/slam/closed_loop_trajectory.csv", np.eye(3), gravity=g)
    with pytest.raises(RecordingError, match=r"tilted/mps/slam/closed_loop_trajectory.csv: .*gravity direction strays"):
        read_sim_wild(tilted)
