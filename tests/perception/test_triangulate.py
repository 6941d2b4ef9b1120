"""DLT triangulation against known 3D points, and the triangulate stage's gap handling."""
import numpy as np
import pytest

from aina_pipe.geometry.triangulate import projection_matrix, reprojection_errors, triangulate_dlt
from aina_pipe.sim.rgbd_camera import make_table_rgbd_pair
from stereo_fixtures import FakeEntry, run_stage


@pytest.fixture(scope="module")
def cams():
    return make_table_rgbd_pair((0.55, 0.0, 0.75))


def _project(cam, X):
    Xc = np.c_[X, np.ones(len(X))] @ np.linalg.inv(cam.T_base_camera).T
    uv = Xc[:, :3] @ cam.K.T
    return uv[:, :2] / uv[:, 2:]


def test_dlt_recovers_known_points_under_pixel_noise(cams):
    rng = np.random.default_rng(0)
    X = np.array([0.55, 0.0, 0.85]) + rng.uniform(-0.15, 0.15, (200, 3))
    P = np.stack([projection_matrix(c.K, c.T_base_camera) for c in cams])
    exact = np.stack([_project(c, X) for c in cams])
    np.testing.assert_allclose(triangulate_dlt(P, exact), X, atol=1e-6)
    noisy = exact + rng.normal(0, 1.0, exact.shape)                    # 1 px detector noise
    err = np.linalg.norm(triangulate_dlt(P, noisy) - X, axis=1)
    assert np.median(err) < 0.004 and np.percentile(err, 95) < 0.01
    assert np.median(reprojection_errors(P, noisy, triangulate_dlt(P, noisy))) < 1.5
    one_view = noisy.copy()
    one_view[1, :10] = np.nan
    assert np.isnan(triangulate_dlt(P, one_view)[:10]).all() and np.isfinite(triangulate_dlt(P, one_view)[10:]).all()


def _scene_entries(cams, T=12, hidden=(), never=False):
    rng = np.random.default_rng(1)
    L = np.array([0.5, 0.05, 0.9]) + rng.normal(0, 0.04, (21, 3))
    traj = L[None] + np.linspace(0, 0.1, T)[:, None, None] * np.array([1.0, 0.0, 0.0])
    kp = np.stack([np.stack([_project(c, traj[t]) for c in cams]) for t in range(T)])   # (T, V, 21, 2)
    score = np.ones((T, 2))
    for t in hidden:
        kp[t, 0] = np.nan
        score[t, 0] = 0.0
    if never:
        kp[:, 0] = np.nan
        score[:, 0] = 0.0
    names = [c.name for c in cams]
    ingest = FakeEntry({**{f"K_{c.name}": c.K for c in cams}, **{f"T_base_{c.name}": c.T_base_camera for c in cams},
                        "hands2d": kp, "hands2d_score": score}, {"cameras": names},
                       {"hands2d": {"cameras": names}})
    return ingest, traj


def test_triangulate_stage_interpolates_short_gaps_and_drops_long_ones(tmp_path, cams):
    from stages.hands2d import hands2d
    from stages.triangulate import triangulate

    ingest, traj = _scene_entries(cams, hidden=(3, 7, 8, 9, 10))
    h, _ = run_stage(hands2d, tmp_path / "h", recording={"id": "scene-x"}, ingest=ingest)
    tri, attrs = run_stage(triangulate, tmp_path / "t", recording={"id": "scene-x"}, ingest=ingest, hands2d=h,
                           max_gap_frames=2)
    assert tri["valid"].tolist() == [True] * 7 + [False] * 4 + [True]
    assert tri["interpolated"][3] and attrs["interpolated_frames"] == 1 and attrs["dropped_frames"] == 4
    np.testing.assert_allclose(tri["landmarks"][[0, 3, 11]], traj[[0, 3, 11]], atol=1e-4)  # a linear path
    np.testing.assert_allclose(tri["fingertips"], tri["landmarks"][:, :5])
    assert tri.array_attrs("landmarks")["frame"] == "robot_base"


def test_a_hand_never_seen_by_two_views_is_a_clear_error(tmp_path, cams):
    from stages.hands2d import hands2d
    from stages.triangulate import triangulate

    ingest, _ = _scene_entries(cams, never=True)
    h, _ = run_stage(hands2d, tmp_path / "h", recording={"id": "scene-y"}, ingest=ingest)
    with pytest.raises(ValueError, match="scene-y: the hand is never seen by two views"):
        run_stage(triangulate, tmp_path / "t", recording={"id": "scene-y"}, ingest=ingest, hands2d=h)
