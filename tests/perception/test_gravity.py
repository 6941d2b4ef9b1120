"""Gravity-aligned worlds: trajectories are turned z up by their own gravity (a y-up MPS world
included), a trajectory without gravity is assumed z up with a warning, one whose gravity varies
is refused naming its file; segment works on a y-up recording."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from aina_pipe.sources.errors import RecordingError
from aina_pipe.sources.gravity import level_world
from aina_pipe.sources.shared import GEN2_SAMPLE_VRS, aria_sample
from trajectory_fixtures import R_YUP_ZUP, drop_gravity_columns, rotate_trajectory_csv

REPO = Path(__file__).resolve().parents[2]
GEN1_TRAJ = aria_sample("gen1_mps", "trajectory", "closed_loop_trajectory_geo_available.csv")


def test_a_y_up_world_is_turned_z_up_and_a_z_up_one_is_left_exactly():
    y_up = level_world(np.tile([0.0, -9.81, 0.0], (4, 1)), "rec.csv")
    np.testing.assert_allclose(y_up.R_zup_world, R_YUP_ZUP.T, atol=1e-12)
    assert y_up.rotation_deg == pytest.approx(90.0) and y_up.warnings == []
    assert y_up.attrs()["gravity_world_m_s2"] == pytest.approx([0.0, -9.81, 0.0])
    T = np.tile(np.eye(4), (2, 1, 1))
    z_up = level_world(np.tile([0.0, 0.0, -9.81], (4, 1)), "rec.csv")
    assert z_up.apply(T) is T and z_up.rotation_deg == 0.0                # no arithmetic on z-up poses
    upside_down = level_world([[0.0, 0.0, 9.81]], "rec.csv").R_zup_world
    np.testing.assert_allclose(upside_down @ [0, 0, 1.0], [0, 0, -1.0])
    assert np.linalg.det(upside_down) == pytest.approx(1.0)


def test_missing_varying_and_odd_gravity_each_say_so_naming_the_file():
    for missing in (None, np.zeros((3, 3)), np.full((3, 3), np.nan)):
        lev = level_world(missing, "/data/rec-7/closed_loop_trajectory.csv")
        assert lev.source == "assumed" and np.array_equal(lev.R_zup_world, np.eye(3))
        assert lev.warnings == ["/data/rec-7/closed_loop_trajectory.csv: the trajectory stores no gravity "
                                "(gravity_x/y/z_world): its world is assumed z up"]
    tilt = np.radians(5.0)
    varying = [[0, 0, -9.81], [0, 9.81 * np.sin(tilt), -9.81 * np.cos(tilt)]]
    with pytest.raises(RecordingError, match=r"rec-7/closed_loop_trajectory.csv: .*gravity direction strays up to 2\.5°"):
        level_world(varying, "/data/rec-7/closed_loop_trajectory.csv")
    in_g = level_world(np.tile([0.0, -1.0, 0.0], (3, 1)), "rec-7.csv")            # in g, not m/s²
    assert in_g.rotation_deg == pytest.approx(90.0) and "rec-7.csv: the trajectory's gravity is 1 m/s²" in in_g.warnings[0]


@pytest.mark.skipif(not GEN1_TRAJ.is_file(), reason=f"MPS sample not found at {GEN1_TRAJ}")
def test_the_real_mps_trajectory_turned_y_up_reads_back_as_the_original(tmp_path):
    pytest.importorskip("projectaria_tools.core")
    from aina_pipe.sources.aria import read_mps_trajectory

    ref = read_mps_trajectory(GEN1_TRAJ)
    np.testing.assert_array_equal(ref.gravity_world, np.tile([0.0, 0.0, -9.81], (len(ref), 1)))
    rotate_trajectory_csv(GEN1_TRAJ, tmp_path / "y_up.csv", R_YUP_ZUP)
    y_up = read_mps_trajectory(tmp_path / "y_up.csv")
    assert np.abs(y_up.T_world_device[:, 1, 3] - ref.T_world_device[:, 2, 3]).max() < 1e-9   # its height is y
    back = level_world(y_up.gravity_world, y_up.csv_path).apply(y_up.T_world_device)
    np.testing.assert_allclose(back, ref.T_world_device, atol=1e-8)
    drop_gravity_columns(GEN1_TRAJ, tmp_path / "no_gravity.csv")                # the library needs the columns
    bare = read_mps_trajectory(tmp_path / "no_gravity.csv")
    assert bare.gravity_world is None and bare.graph_uids == ref.graph_uids
    np.testing.assert_array_equal(bare.timestamps_ns, ref.timestamps_ns)
    np.testing.assert_allclose(bare.T_world_device, ref.T_world_device, atol=1e-8)


@pytest.fixture(scope="module")
def sim_folder(tmp_path_factory):
    """A short simulated toaster demo at 2 Hz whose hand presses the toaster (segment can name it)."""
    pytest.importorskip("mujoco")
    pytest.importorskip("projectaria_tools.core")
    from aina_pipe.sim.recording import simulate_wild_recording

    out = tmp_path_factory.mktemp("gravity") / "z_up"
    simulate_wild_recording("toaster", 3, out, rate_hz=2.0, render_rgb=False, oversample=0.5,
                            render_for_rectification=dict(focal_scale=1.25, width=512, height=512, min_depth_m=0.25))
    return out


def test_a_y_up_recording_is_ingested_z_up_and_segmented(sim_folder, tmp_path):
    """The simulated demo with its MPS world turned y up: ingest turns it back (the poses are the
    z-up ones to float precision, the rotation is in the attrs) and segment finds the table, which
    it did not ("no horizontal support surface") while the world was taken as z up."""
    pytest.importorskip("open3d")
    from stages.depth import depth
    from stages.disparity import disparity
    from stages.ingest import ingest
    from stages.rectify import rectify
    from stages.segment import segment
    from stereo_fixtures import run_stage

    from aina_pipe.sources.simulated import read_sim_wild

    folder = tmp_path / "y_up"
    shutil.copytree(sim_folder, folder)
    csv_path = folder / "mps/slam/closed_loop_trajectory.csv"
    rotate_trajectory_csv(sim_folder / "mps/slam/closed_loop_trajectory.csv", csv_path, R_YUP_ZUP)

    class Simulated:
        def files(self, name):
            return folder

    rec = {"id": "wild-y", "kind": "sim_wild"}
    ing, attrs = run_stage(ingest, tmp_path / "i", recording=rec, simulate=Simulated())
    np.testing.assert_allclose(ing["T_world_device"], read_sim_wild(sim_folder)["T_world_device"], atol=1e-9)
    assert attrs["gravity"]["rotation_deg"] == pytest.approx(90.0) and "warnings" not in attrs
    np.testing.assert_allclose(attrs["gravity"]["R_zup_world"], R_YUP_ZUP.T, atol=1e-12)
    r, _ = run_stage(rectify, tmp_path / "r", recording=rec, ingest=ing)
    d, _ = run_stage(disparity, tmp_path / "d", recording=rec, rectify=r)
    z, _ = run_stage(depth, tmp_path / "z", recording=rec, rectify=r, disparity=d)
    task = {"name": "toaster", "prompts": ["toaster"], "hints": {"toaster": {"size_m": [0.2, 0.45]}}}
    s, sattrs = run_stage(segment, tmp_path / "s", recording=rec, task=task, ingest=ing, rectify=r, depth=z)
    assert sattrs["plane"]["normal"][2] > 0.999 and s["masks"].sum() > 1000


def test_the_10_hz_vio_stream_gives_its_gravity_too(monkeypatch):
    """Without the 800 Hz VIO stream the 10 Hz one gives the poses and its ``gravity_in_odometry``
    (z up on the Gen 2 sample: no rotation)."""
    pytest.importorskip("projectaria_tools.core")
    from aina_pipe.sources import aria

    vrs = aria_sample(*GEN2_SAMPLE_VRS)
    if not vrs.is_file():
        pytest.skip(f"Aria sample not found at {vrs}")
    monkeypatch.setattr(aria, "VIO_HIGH_FREQ_LABEL", "no-such-stream")
    rec = aria.read_aria_recording(vrs, rate_hz=None, load_images=False)
    assert rec.trajectory_source == "vrs:vio" and rec.pose_valid.any()
    assert rec.gravity["source"] == "trajectory" and rec.gravity["rotation_deg"] == 0.0 and rec.warnings == []
    assert rec.gravity["gravity_world_m_s2"] == pytest.approx([0.0, 0.0, -9.81], abs=1e-5)
