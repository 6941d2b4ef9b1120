"""Rectification geometry, stereo matching and depth, and the rectify/disparity/depth stages'
handling of bad input. Uses the real Gen 2 front SLAM calibrations and projectaria_tools."""
import numpy as np
import pytest

from conftest import stage_params
from stereo_fixtures import FakeEntry, gen2_front_calibrations, render_plane_pair, run_stage

pytest.importorskip("projectaria_tools.core", reason="projectaria-tools is not installed")

from aina_pipe.geometry.rectify import build_stereo_rectification, seen_by_both  # noqa: E402
from aina_pipe.perception.stereo import (SGBMMatcher, SGBMParams, depth_from_disparity, fill_disparity_holes,  # noqa: E402
                                         disparity_range, lr_consistent)


@pytest.fixture(scope="module")
def calibs():
    return gen2_front_calibrations()


@pytest.fixture(scope="module")
def rect(calibs):
    return build_stereo_rectification(*calibs, focal_scale=1.25, width=512, height=512)


def _sgbm(**values) -> "SGBMParams":
    """The SGBM settings the disparity stage runs (composed as `aina run` does), ``values`` over them."""
    return SGBMParams.of_stage(stage_params("disparity"), **values)


def _bilinear(m, uv):
    import cv2

    return np.stack([cv2.remap(m[..., k], uv[:, 0:1].astype(np.float32), uv[:, 1:2].astype(np.float32),
                               cv2.INTER_LINEAR)[:, 0] for k in range(2)], axis=1)


def test_rectified_frame_follows_aina_construction(rect, calibs):
    cl, cr = calibs
    R = rect.R_left_rect
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    t = (np.linalg.inv(cl.T_device_camera) @ cr.T_device_camera)[:3, 3]
    np.testing.assert_allclose(R[:, 0], t / np.linalg.norm(t), atol=1e-12)       # x = baseline
    assert rect.baseline_m == pytest.approx(np.linalg.norm(t)) and 0.13 < rect.baseline_m < 0.14
    assert rect.f_px == pytest.approx(1.25 * cl.focal_lengths[0])
    # forward lies between the two optical axes (each ≈ 18° off it for Gen 2's ≈ 36.5° split)
    z_right_in_left = (np.linalg.inv(cl.T_device_camera) @ cr.T_device_camera)[:3, 2]
    a = np.degrees(np.arccos(R[:, 2] @ np.array([0, 0, 1.0])))
    b = np.degrees(np.arccos(R[:, 2] @ z_right_in_left))
    assert abs(a - b) < 1.0 and 15 < a < 22


def test_a_point_lands_on_the_same_row_with_disparity_fB_over_Z(rect, calibs):
    """Project 3D points with projectaria_tools into each fisheye; the rectification tables send
    the rectified pixels K·P (left) and K·(P − B·x) (right) to exactly those fisheye pixels."""
    cl, cr = calibs
    rng = np.random.default_rng(0)
    Z = rng.uniform(0.3, 1.5, 40)
    P = np.stack([rng.uniform(-0.4, 0.4, 40) * Z, rng.uniform(-0.4, 0.4, 40) * Z, Z], 1)  # rect frame
    uv_l = (P @ rect.K.T)[:, :2] / Z[:, None]
    Pr = P - np.array([rect.baseline_m, 0, 0])
    uv_r = (Pr @ rect.K.T)[:, :2] / Z[:, None]
    np.testing.assert_allclose(uv_l[:, 1], uv_r[:, 1], atol=1e-9)                         # same row
    np.testing.assert_allclose(uv_l[:, 0] - uv_r[:, 0], rect.f_px * rect.baseline_m / Z, rtol=1e-9)
    fish_l = cl.project(P @ rect.R_left_rect.T)
    fish_r = cr.project(Pr @ rect.R_right_rect.T)
    np.testing.assert_allclose(_bilinear(rect.map_left, uv_l), fish_l, atol=0.02)
    np.testing.assert_allclose(_bilinear(rect.map_right, uv_r), fish_r, atol=0.02)


def test_remap_round_trip_through_projectaria_unproject(rect, calibs):
    cl, _ = calibs
    rng = np.random.default_rng(1)
    uv = rng.uniform(20, 490, (200, 2))
    fish = _bilinear(rect.map_left, uv)
    rays = cl.unproject(fish) @ rect.R_left_rect            # back into the rect frame
    expected = np.c_[(uv - rect.K[:2, 2]) / rect.f_px, np.ones(len(uv))]
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.sum(rays * expected, 1), -1, 1)))
    assert ang.max() < 0.01


def test_remap_tables_are_built_once_per_calibration(calibs):
    a = build_stereo_rectification(*calibs, focal_scale=1.1, width=256, height=256)
    assert build_stereo_rectification(*calibs, focal_scale=1.1, width=256, height=256) is a
    assert build_stereo_rectification(*calibs, focal_scale=1.2, width=256, height=256) is not a


def test_a_calibration_equal_only_to_rounding_gets_its_own_rectification(calibs):
    """The cache keys on exact values: a calibration read back through sophus (1e-16 off) must not
    get the rectification another one built first, or the poses depend on the process's history."""
    import dataclasses

    import aina_pipe.geometry.rectify as R

    left, right = calibs
    T = right.T_device_camera.copy()
    T[0, 0] = np.nextafter(T[0, 0], 2.0)
    near = dataclasses.replace(right, T_device_camera=T)
    first = build_stereo_rectification(left, right, focal_scale=1.1, width=64, height=64)
    second = build_stereo_rectification(left, near, focal_scale=1.1, width=64, height=64)
    assert second is not first
    R._CACHE.clear()
    fresh = build_stereo_rectification(left, near, focal_scale=1.1, width=64, height=64)
    np.testing.assert_array_equal(second.T_device_rect, fresh.T_device_rect)


@pytest.fixture(scope="module")
def rect_margin(calibs):
    return build_stereo_rectification(*calibs, focal_scale=1.25, width=512, height=512, right_margin_px=176)


def test_right_margin_extends_the_right_image_to_the_left(rect, rect_margin):
    m = rect_margin.right_margin_px
    assert rect_margin.map_right.shape == (512, 512 + m, 2)
    np.testing.assert_allclose(rect_margin.map_right[:, m:], rect.map_right, atol=1e-3)
    np.testing.assert_array_equal(rect_margin.overlap(), rect.overlap())
    assert rect_margin.valid_right[:, m // 2:m].mean() > 0.4     # real image content left of the old edge


def _right_fisheye_depth_of_plane(rect, calib_right, depth_m):
    """m along the right camera's z of the plane z = depth_m in the rect frame, per right fisheye pixel."""
    from aina_pipe.sources.aria import unproject_pixels

    vv, uu = np.mgrid[0:calib_right.height, 0:calib_right.width]
    rays = unproject_pixels(calib_right, np.stack([uu.ravel(), vv.ravel()], 1).astype(float))
    d_rect = rays @ rect.R_right_rect          # right camera → rect (its centre at x = B)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(d_rect[:, 2] > 1e-6, depth_m / d_rect[:, 2], np.nan)
    return (s * rays[:, 2]).reshape(calib_right.height, calib_right.width).astype(np.float32)


def test_seen_by_both_is_where_the_right_camera_sees_the_point_unoccluded(rect_margin, calibs):
    rect, Z = rect_margin, 0.45
    z_right = _right_fisheye_depth_of_plane(rect, calibs[1], Z)
    depth = np.full((512, 512), Z, np.float32)
    seen = seen_by_both(rect, depth, z_right)
    # geometry alone: the match column x − f·B/Z + margin must lie in the right image's view
    cols = np.rint(np.arange(512)[None, :] - rect.f_px * rect.baseline_m / Z).astype(int) + rect.right_margin_px
    inside = (cols >= 0) & (cols < 512 + rect.right_margin_px)
    expect = inside & np.take_along_axis(rect.valid_right, np.broadcast_to(np.clip(cols, 0, None), (512, 512)), 1)
    assert (seen == expect).mean() > 0.99
    assert 0.5 < seen.mean() < 0.95                 # part of the left band at 45 cm is out of the right camera's view
    assert seen[:, :100].mean() < 0.6 and seen[:, 200:].all()
    # something nearer in front of the right camera hides the plane there: those pixels are not seen
    blocked = z_right.copy()
    uv = np.rint(rect.map_right[200:300, 300:400].reshape(-1, 2)).astype(int)   # a block of the rectified right image
    blocked[uv[:, 1], uv[:, 0]] *= 0.6
    hidden = seen & ~seen_by_both(rect, depth, blocked)
    assert hidden.sum() > 5000 and hidden[200:300].mean() > 0.1 and not hidden[:190].any()
    assert (seen_by_both(rect, depth, blocked) <= seen).all()
    # no depth, no point: NaN pixels are never seen
    assert not seen_by_both(rect, np.full((512, 512), np.nan, np.float32), z_right).any()


@pytest.mark.parametrize("depth_m", [0.45, 0.9])
def test_plane_depth_is_recovered_through_rectify_disparity_depth(rect_margin, calibs, depth_m):
    rect = rect_margin
    left, right = render_plane_pair(*calibs, depth_m, R_rect_left=rect.R_left_rect.T)
    rl, rr = rect.rectify_pair(left, right)
    lo, num = disparity_range(rect.f_px, rect.baseline_m, 0.3, 2.0)
    d = SGBMMatcher(_sgbm(min_disparity=lo, num_disparities=num)).compute(rl, rr)
    z = depth_from_disparity(d, rect.f_px, rect.baseline_m)
    # the plane z = depth in the rect frame has constant depth on every rectified pixel; with the
    # right margin even the left band (x < f·B/Z) is matched
    region = rect.overlap()
    region[:, :4] = False
    ok = np.isfinite(z) & region
    assert ok.sum() / region.sum() > 0.85
    d_true = rect.f_px * rect.baseline_m / depth_m
    band = region.copy()
    band[:, int(d_true):] = False
    cols = np.arange(512)[None, :] - int(round(d_true)) + rect.right_margin_px
    band &= np.take_along_axis(rect.valid_right, np.broadcast_to(np.clip(cols, 0, None), (512, 512)), 1)
    assert band.sum() > 5000 and (np.isfinite(z) & band).sum() / band.sum() > 0.8
    assert np.median(np.abs(z[ok] - depth_m) / depth_m) < 0.01
    assert np.percentile(np.abs(z[ok] - depth_m) / depth_m, 95) < 0.03


def test_depth_from_disparity_is_analytic_and_marks_invalid_as_nan():
    d = np.array([[np.nan, 0.2, 10.0], [50.0, 100.0, 0.0]], np.float32)
    z = depth_from_disparity(d, 300.0, 0.136, min_disparity_px=0.5, max_depth_m=3.0)
    assert np.isnan(z[0, 0]) and np.isnan(z[0, 1]) and np.isnan(z[1, 2])
    assert np.isnan(z[0, 2])                                    # 4.08 m > max range
    np.testing.assert_allclose(z[1, :2], [300 * 0.136 / 50, 300 * 0.136 / 100], rtol=1e-6)
    zm = depth_from_disparity(np.array([7.0]), 994.978, 0.193001, doffs_px=31.086)  # Middlebury's Z
    assert zm[0] == pytest.approx(994.978 * 0.193001 / 38.086, rel=1e-6)


def test_disparity_range_covers_the_depth_range():
    lo, num = disparity_range(306.0, 0.136, 0.25, 2.5)
    assert num % 16 == 0
    assert lo <= 306 * 0.136 / 2.5 and lo + num - 1 >= 306 * 0.136 / 0.25
    with pytest.raises(ValueError):
        disparity_range(306.0, 0.136, 1.0, 0.5)


def test_lr_check_rejects_disparities_the_right_view_contradicts():
    dl = np.full((1, 10), 2.0, np.float32)
    dr = np.full((1, 10), 2.0, np.float32)
    dr[0, 5] = 6.0                                  # right pixel 5 disagrees with left pixel 7
    ok = lr_consistent(dl, dr, 1.0)
    assert not ok[0, 7] and ok[0, 6] and ok[0, 8]
    assert not ok[0, 0] and not ok[0, 1]            # match falls outside the right image


def test_hole_filling_interpolates_one_surface_and_gives_occlusions_the_background():
    n = np.nan
    d = np.array([[n, 20, 20, n, n, n, 10, 10, n],      # occlusion: 20 | 10 -> the farther, 10
                  [10, n, n, n, 10.8, n, n, n, n],      # one surface: 10 -> 10.8 linearly; right end: its neighbour
                  [n, n, n, n, n, n, n, n, n]], np.float32)
    f = fill_disparity_holes(d, same_surface_px=1.0)
    assert f[0].tolist() == [20, 20, 20, 10, 10, 10, 10, 10, 10]
    np.testing.assert_allclose(f[1], [10, 10.2, 10.4, 10.6, 10.8, 10.8, 10.8, 10.8, 10.8], atol=1e-5)
    assert np.isnan(f[2]).all()                         # nothing to fill a row from
    assert np.array_equal(f[np.isfinite(d)], d[np.isfinite(d)])   # measured pixels untouched
    with pytest.raises(ValueError, match="choose one"):
        _sgbm(fill_holes=True, wls=True)


def test_motorcycle_sgbm_quality_floor():
    """Real Middlebury ground truth (skimage), the disparity stage's settings: well under the 15%
    bad-2.0 target (missing counted as error) with WLS or hole filling, and under 18% with its
    plain (half-resolution) left-right check."""
    import cv2
    from skimage import data

    from aina_pipe.metrics import stereo_bad_rate

    l, r, gt = data.stereo_motorcycle()
    L, R = cv2.cvtColor(l, cv2.COLOR_RGB2GRAY), cv2.cvtColor(r, cv2.COLOR_RGB2GRAY)
    wls = stereo_bad_rate(SGBMMatcher(_sgbm(num_disparities=64, wls=True)).compute(L, R), gt)
    lr = stereo_bad_rate(SGBMMatcher(_sgbm(num_disparities=64)).compute(L, R), gt)
    assert wls["bad"] < 0.12 and wls["density"] > 0.99
    assert lr["bad"] < 0.18 and lr["bad_on_estimated"] < 0.07 and lr["density"] > 0.85
    filled = stereo_bad_rate(SGBMMatcher(_sgbm(num_disparities=64, fill_holes=True)).compute(L, R), gt)
    assert filled["density"] == 1.0 and filled["bad"] < lr["bad"] - 0.03


def test_half_resolution_lr_check_sees_the_right_view_as_the_full_one():
    """The check's right-view disparity matched at half resolution, scaled back to full-resolution
    px, agrees with the full-resolution one; on real ground truth it still removes wrong matches
    the unchecked output keeps, and an unsupported scale is refused."""
    import cv2
    from skimage import data

    from aina_pipe.metrics import stereo_bad_rate

    l, r, gt = data.stereo_motorcycle()
    L, R = cv2.cvtColor(l, cv2.COLOR_RGB2GRAY), cv2.cvtColor(r, cv2.COLOR_RGB2GRAY)
    full, half = (SGBMMatcher(_sgbm(num_disparities=64, lr_check_scale=s, lr_max_diff_px=2.0)) for s in (1.0, 0.5))
    pad = full._pad
    lp, rp = (cv2.copyMakeBorder(x, 0, 0, pad, 0, cv2.BORDER_REPLICATE) for x in (L, R))
    d_full, d_half = full._right_view_disparity(lp, rp), half._right_view_disparity(lp, rp)
    assert d_half.shape == d_full.shape
    both = np.isfinite(d_full) & np.isfinite(d_half)
    assert both.mean() > 0.6
    assert np.median(np.abs(d_full[both] - d_half[both])) < 0.5 and (np.abs(d_full[both] - d_half[both]) < 2).mean() > 0.85
    unchecked = stereo_bad_rate(SGBMMatcher(_sgbm(num_disparities=64, lr_check=False)).compute(L, R), gt)
    checked = stereo_bad_rate(half.compute(L, R), gt)
    assert checked["bad_on_estimated"] < unchecked["bad_on_estimated"] - 0.005
    assert checked["density"] > 0.85 and checked["bad"] < 0.18
    with pytest.raises(ValueError, match="lr_check_scale"):
        _sgbm(lr_check_scale=0.3)


# ---------------------------------------------------------------- the stages and bad input

def _ingest_entry(calibs, left, right, T=3):
    cl, cr = calibs
    return FakeEntry(
        {"slam_left": np.stack([left] * T), "slam_right": np.stack([right] * T),
         "T_world_device": np.stack([np.eye(4)] * T)},
        {"calib_left": cl.to_dict(), "calib_right": cr.to_dict(), "baseline_m": 0.136},
        {"slam_left": {"frame": cl.label}, "slam_right": {"frame": cr.label}})


@pytest.fixture(scope="module")
def plane_images(calibs, rect):
    return render_plane_pair(*calibs, 0.6, R_rect_left=rect.R_left_rect.T)


def test_stages_chain_and_flag_black_frames(tmp_path, calibs, plane_images):
    from stages.depth import depth
    from stages.disparity import disparity
    from stages.rectify import rectify

    ing = _ingest_entry(calibs, *plane_images)
    ing._arrays["slam_left"][1] = 0                                    # an all-black frame
    rec = {"id": "wild-x"}
    r, rattrs = run_stage(rectify, tmp_path / "r", recording=rec, ingest=ing)
    assert r["frame_ok"].tolist() == [True, False, True] and rattrs["bad_frames"] == 1
    margin = rattrs["right_margin_px"]
    assert margin == 16 * int(np.ceil(rattrs["f_px"] * rattrs["baseline_m"] / 0.25 / 16))
    assert r["rect_left"].shape == (3, 512, 512) and r["rect_right"].shape == (3, 512, 512 + margin)
    assert r.array_attrs("T_world_rect")["frame"] == "world<-rect_left"
    d, _ = run_stage(disparity, tmp_path / "d", recording=rec, rectify=r)
    assert np.isnan(d["disparity"][1]).all() and d["density"][1] == 0 and d["density"][0] > 0.7
    z, _ = run_stage(depth, tmp_path / "z", recording=rec, rectify=r, disparity=d)
    assert np.isnan(z["depth"][1]).all() and (z["invalid"][1] == 5).all()
    ok = np.isfinite(z["depth"][0])
    assert np.median(np.abs(z["depth"][0][ok] - 0.6)) < 0.006
    assert (z["invalid"][0][ok] == 0).all() and not (z["invalid"][0][~ok] == 0).any()


@pytest.mark.parametrize("fill", [0, 255, 128])
def test_unusable_frames_everywhere_is_a_clear_error(tmp_path, calibs, fill):
    from stages.rectify import rectify

    img = np.full((512, 512), fill, np.uint8)
    with pytest.raises(ValueError, match=r"wild-bad: no usable stereo frame .*(black|saturated|texture)"):
        run_stage(rectify, tmp_path, recording={"id": "wild-bad"}, ingest=_ingest_entry(calibs, img, img))


def test_wrong_camera_calibration_is_refused(tmp_path, calibs, plane_images):
    from aina_pipe.sim.aria_rig import read_calibration_snapshot
    from stages.rectify import rectify

    ing = _ingest_entry(calibs, *plane_images)
    ing.attrs["calib_right"] = read_calibration_snapshot()["camera-rgb"].to_dict()
    with pytest.raises(ValueError, match="wild-c: the calibrations are for cameras"):
        run_stage(rectify, tmp_path, recording={"id": "wild-c"}, ingest=ing)


def test_a_pair_without_overlap_is_refused(tmp_path, calibs, plane_images):
    from stages.rectify import rectify

    cl, cr = calibs
    d = cr.to_dict()
    turn = np.eye(4)
    turn[:3, :3] = [[-1, 0, 0], [0, 1, 0], [0, 0, -1]]                 # the right camera looks backwards
    d["T_device_camera"] = (np.asarray(d["T_device_camera"]) @ turn).tolist()
    ing = _ingest_entry(calibs, *plane_images)
    ing.attrs["calib_right"] = d
    with pytest.raises(ValueError, match="wild-o: the rectified views .* overlap on"):
        run_stage(rectify, tmp_path, recording={"id": "wild-o"}, ingest=ing)


def test_nan_disparity_everywhere_is_refused(tmp_path, calibs, plane_images):
    from stages.disparity import disparity
    from stages.rectify import rectify

    r, _ = run_stage(rectify, tmp_path / "r", recording={"id": "w"}, ingest=_ingest_entry(calibs, *plane_images))
    r._arrays["overlap"][:] = False                                   # nothing can match
    with pytest.raises(ValueError, match="w: stereo matching found no valid disparity"):
        run_stage(disparity, tmp_path / "d", recording={"id": "w"}, rectify=r)


def test_missing_foundation_stereo_weights_say_what_is_needed(tmp_path, calibs, plane_images):
    from aina_pipe.perception.backends import BackendUnavailable
    from stages.disparity import disparity
    from stages.rectify import rectify

    r, _ = run_stage(rectify, tmp_path / "r", recording={"id": "w"}, ingest=_ingest_entry(calibs, *plane_images))
    with pytest.raises(BackendUnavailable, match="disparity.weights_path"):
        run_stage(disparity, tmp_path / "d", recording={"id": "w"}, rectify=r, backend="foundation_stereo")
    with pytest.raises(BackendUnavailable, match="does not exist"):
        run_stage(disparity, tmp_path / "e", recording={"id": "w"}, rectify=r, backend="foundation_stereo",
                  weights_path=str(tmp_path / "nope.pth"))


def test_each_perception_stage_logs_its_view_to_rerun(tmp_path, calibs, plane_images):
    """rectify → … → unproject on the plane pair; every stage's visualize writes its entities,
    read back from the .rrd with rerun's own reader."""
    pytest.importorskip("rerun")
    from aina_pipe.viz import session
    from stages import depth as depth_stage
    from stages import disparity as disparity_stage
    from stages import rectify as rectify_stage
    from stages import track as track_stage
    from stages import unproject as unproject_stage

    ing = _ingest_entry(calibs, *plane_images)
    ing._arrays["hand_landmarks"] = np.full((3, 21, 3), 0.1)
    ing._arrays["hand_valid"] = np.ones(3, bool)
    rec = {"id": "w"}
    r, _ = run_stage(rectify_stage.rectify, tmp_path / "r", recording=rec, ingest=ing)
    d, _ = run_stage(disparity_stage.disparity, tmp_path / "d", recording=rec, rectify=r)
    z, _ = run_stage(depth_stage.depth, tmp_path / "z", recording=rec, rectify=r, disparity=d)
    masks = np.zeros((1, 1, 512, 512), bool)
    masks[0, 0, 200:300, 200:300] = True
    seg = FakeEntry({"masks": masks}, {"frame": 0, "prompts": ["plane"], "views": ["rect_left"]})
    t, _ = run_stage(track_stage.track, tmp_path / "t", recording=rec, ingest=ing, rectify=r, segment=seg,
                     num_points=40)
    u, _ = run_stage(unproject_stage.unproject, tmp_path / "u", recording=rec, ingest=ing, track=t, rectify=r, depth=z)
    rrd = tmp_path / "v.rrd"
    viz = session.open_recording("aina_test", mode="save", rrd_path=rrd)
    written = set()
    written |= set(rectify_stage.visualize(viz, r, ingest=ing))
    written |= set(disparity_stage.visualize(viz, d, rectify=r))
    written |= set(depth_stage.visualize(viz, z, rectify=r, disparity=d))
    written |= set(track_stage.visualize(viz, t, ingest=ing, segment=seg, rectify=r))
    written |= set(unproject_stage.visualize(viz, u, ingest=ing, track=t, rectify=r, depth=z))
    session.close_recording(viz)
    entities = set(session.read_rrd(rrd))
    for e in ("rectify/pair", "disparity/disparity", "world/rect_left/depth", "track/rect_left/points",
              "world/object_points", "world/fingertips"):
        assert e in written and "/" + e in {x if x.startswith("/") else "/" + x for x in entities}, e
    O = u["object_points"][0]
    T_rw = np.linalg.inv(r["T_world_rect"][0])
    z_rect = (O @ T_rw[:3, :3].T + T_rw[:3, 3])[:, 2]               # the plane is at z = 0.6 in rect_left
    assert np.isfinite(O).all() and np.median(np.abs(z_rect - 0.6)) < 0.006


def test_the_fisheye_pixels_rectify_reads_are_all_it_needs(rect, calibs):
    """Blacking out every fisheye pixel outside sampled_fisheye_pixels leaves the rectified pair
    exactly as it was; blacking out one pixel inside changes it."""
    from aina_pipe.geometry.rectify import sampled_fisheye_pixels

    rng = np.random.default_rng(0)
    left, right = (rng.integers(1, 255, (c.height, c.width), dtype=np.uint8) for c in calibs)
    read_l, read_r = sampled_fisheye_pixels(rect, *calibs, grow_px=0)
    assert 0.2 < read_l.mean() < 0.6 and 0.2 < read_r.mean() < 0.6  # a real part of each image
    full = rect.rectify_pair(left, right)
    cut = rect.rectify_pair(np.where(read_l, left, 0), np.where(read_r, right, 0))
    assert all(np.array_equal(a, b) for a, b in zip(full, cut))
    ys, xs = np.nonzero(read_l)
    holed = left.copy()
    holed[ys[len(ys) // 2], xs[len(xs) // 2]] = 0
    assert not np.array_equal(rect.rectify_pair(holed, right)[0], full[0])
    grown = sampled_fisheye_pixels(rect, *calibs)  # the default margin of 2 px only adds pixels
    assert (grown[0] >= read_l).all() and grown[0].sum() > read_l.sum()


def test_rectify_refuses_a_simulation_rendered_for_a_narrower_rectification(tmp_path, calibs, plane_images):
    from stages.rectify import rectify

    rendered = {"focal_scale": 1.25, "width": 512, "height": 512, "min_depth_m": 0.25}
    ing = _ingest_entry(calibs, *plane_images)
    ing.attrs["recording"] = {"slam_rendered_for_rectification": rendered}
    run_stage(rectify, tmp_path / "same", recording={"id": "wild-s"}, ingest=ing, **rendered)
    with pytest.raises(ValueError, match=r"wild-w: its SLAM images were rendered only for a rectification .* reads "
                                         r".* pixels outside them"):
        run_stage(rectify, tmp_path / "wide", recording={"id": "wild-w"}, ingest=ing, **{**rendered, "focal_scale": 1.0})
