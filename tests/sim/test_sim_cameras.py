"""Simulated cameras (aina_pipe.sim.cameras, aria_rig, rgbd_camera, sensor_noise): real MuJoCo
rendering checked against geometry and the real Aria Gen 2 calibration (projectaria_tools)."""
from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
mujoco = pytest.importorskip("mujoco")
cv2 = pytest.importorskip("cv2")
pytest.importorskip("projectaria_tools")

from aina_pipe.sim import aria_rig as A  # noqa: E402
from aina_pipe.sim import cameras as C  # noqa: E402
from aina_pipe.sim import rgbd_camera as D  # noqa: E402
from aina_pipe.sim import sensor_noise as N  # noqa: E402

SCENE = """
<mujoco>
  <visual><headlight active="1" ambient=".3 .3 .3" diffuse=".5 .5 .5"/></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="4 4 .1" rgba=".5 .5 .5 1"/>
    <body name="red_body" pos="0.6 0.1 0.30">
      <geom name="red" type="sphere" size="0.05" rgba="1 0 0 1"/>
    </body>
    <body name="green_body" pos="0.5 -0.25 0.05">
      <geom name="green" type="box" size="0.05 0.05 0.05" rgba="0 1 0 1"/>
    </body>
    <body name="blue_body" pos="0.9 0.4 0.04">
      <geom name="blue" type="sphere" size="0.04" rgba="0 0 1 1"/>
    </body>
    <site name="marker" pos="0.6 0.1 0.3" size="0.2" rgba="1 1 0 1"/>
  </worldbody>
</mujoco>
"""
SPHERE_R = 0.05


@pytest.fixture(scope="module")
def scene():
    model = mujoco.MjModel.from_xml_string(SCENE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    try:
        C.render_pinhole(model, data, np.eye(4), 32, 24, fov_deg=60)
    except RuntimeError as exc:
        if os.environ.get("CI"):  # CI installs the libraries (make system-libs): not rendering is a failure there
            raise
        pytest.skip(f"no OpenGL for MuJoCo offscreen rendering: {exc}")
    ids = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "red", "green", "blue")}
    yield model, data, ids
    C.close_renderers()


@pytest.fixture(scope="module")
def rig():
    return A.load_aria_gen2_rig()


def to_camera(T_world_camera, p_world):
    T = np.linalg.inv(T_world_camera)
    return T[:3, :3] @ np.asarray(p_world) + T[:3, 3]


def sphere_surface_z(p_cam, radius):
    """z (camera frame) of the first surface point on the ray through the sphere centre."""
    return p_cam[2] * (1.0 - radius / np.linalg.norm(p_cam))


# ---------------------------------------------------------------- rig / calibration


def test_rig_gen2_geometry(rig):
    for cal in (rig.slam_left, rig.slam_right):
        assert cal.model == "FISHEYE624" and (cal.width, cal.height) == (512, 512) and len(cal.params) == 15
    assert rig.baseline_m == pytest.approx(0.136, abs=0.002)
    assert rig.stereo_axis_angle_deg == pytest.approx(36.5, abs=0.5)
    np.testing.assert_allclose(rig.T_device_camera("slam_left"), np.eye(4), atol=1e-12)  # device origin
    assert (rig.rgb.width, rig.rgb.height) == A.DEFAULT_RGB_SIZE


def test_snapshot_rig_equals_vrs_rig(rig, tmp_path):
    snap = A.load_aria_gen2_rig(snapshot_only=True)
    assert snap.source.endswith("aria_gen2_calibration.json")
    assert snap.baseline_m == pytest.approx(0.136, abs=0.002)
    if not A.DEFAULT_GEN2_VRS.is_file():
        pytest.skip(f"{A.DEFAULT_GEN2_VRS} absent: cannot compare the snapshot with the VRS")
    for name in ("slam_left", "slam_right", "rgb"):
        a, b = snap.cameras[name], rig.cameras[name]
        np.testing.assert_array_equal(a.params, b.params)
        np.testing.assert_allclose(a.T_device_camera, b.T_device_camera, atol=1e-12)
        assert a.valid_radius_px == b.valid_radius_px
    # the embedded file is what the regenerating function writes today
    out = A.write_calibration_snapshot(A.DEFAULT_GEN2_VRS, tmp_path / "snap.json")
    assert out.read_text() == A.SNAPSHOT_PATH.read_text()


def test_rgb_rescale_is_consistent(rig):
    full = A.read_calibration_snapshot()["camera-rgb"]
    s = rig.rgb.width / full.width
    pts = np.array([[0.1, 0.05, 1.0], [-0.4, 0.3, 0.8], [0.0, 0.0, 2.0]])
    np.testing.assert_allclose(rig.rgb.project(pts), (full.project(pts) + 0.5) * s - 0.5, atol=1e-6)
    assert rig.rgb.valid_radius_px == pytest.approx(full.valid_radius_px * s, abs=1)


# ---------------------------------------------------------------- pinhole


def test_pinhole_projection_convention(scene):
    """A sphere's blob lands where OpenCV's K (off-centre principal point) and the pose put it,
    for a rolled camera; a point above the camera centre appears above the image centre."""
    model, data, ids = scene
    K = np.array([[500.0, 0, 300.0], [0, 500.0, 200.0], [0, 0, 1]])
    centre = data.geom_xpos[ids["red"]]
    T = C.look_at([0.0, 0.0, 0.5], centre + [0.05, -0.03, 0.02])
    roll = np.eye(4)
    c, s = math.cos(0.4), math.sin(0.4)
    roll[:2, :2] = [[c, -s], [s, c]]
    T = T @ roll
    rgb, depth, seg = C.render_pinhole(model, data, T, 640, 480, K=K)
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    ys, xs = np.nonzero(seg == ids["red"])
    p = to_camera(T, centre)
    uv = K[:2, :2] @ (p[:2] / p[2]) + K[:2, 2]
    assert abs(xs.mean() - uv[0]) < 0.25 and abs(ys.mean() - uv[1]) < 0.25  # catches a half-pixel slip
    # red is red (OpenCV's y-down / MuJoCo's y-up flip handled, and channel order RGB)
    blob = rgb[seg == ids["red"]].astype(float)
    assert blob[:, 0].mean() > 2 * blob[:, 1].mean()
    # level camera: world up is image up
    T_level = C.look_at([0.0, 0.1, 0.3], [1.0, 0.1, 0.3])
    _, _, seg2 = C.render_pinhole(model, data, T_level, 320, 240, fov_deg=70)
    ys2, _ = np.nonzero(seg2 == ids["floor"])
    assert ys2.min() > 120  # the floor is only in the lower half


def test_pinhole_depth_matches_plane(scene):
    model, data, ids = scene
    w, h = 320, 240
    K = C.intrinsics_from_fov(w, h, 80)
    T = C.look_at([0.0, -1.0, 1.2], [0.4, 0.6, 0.0])
    _, depth, seg = C.render_pinhole(model, data, T, w, h, K=K)
    floor = seg == ids["floor"]
    assert floor.mean() > 0.5
    v, u = np.nonzero(floor)
    rays = np.linalg.inv(K) @ np.stack([u, v, np.ones_like(u)]).astype(float)  # z = 1 in the camera
    dirs = T[:3, :3] @ rays
    z_true = -T[2, 3] / dirs[2]  # ray-plane (world z = 0) intersection; parameter == camera z
    err = np.abs(depth[v, u] - z_true)
    assert np.median(err) < 1e-3 and err.max() < 5e-3
    # background pixels (none here: the floor fills the view) are NaN; looking up gives sky
    _, d_up, s_up = C.render_pinhole(model, data, C.look_at([0, 0, 1], [0, 0.01, 3]), 64, 48, fov_deg=40)
    assert np.all(s_up == -1) and np.all(np.isnan(d_up))


def test_segmentation_ids(scene):
    model, data, ids = scene
    T = C.look_at([0.0, 0.0, 0.9], [0.65, 0.05, 0.1])
    rgb, _, seg = C.render_pinhole(model, data, T, 480, 360, fov_deg=90)
    present = set(np.unique(seg).tolist())
    assert present <= {-1, *ids.values()}  # never a blended / site id
    assert {ids["red"], ids["green"], ids["blue"], ids["floor"]} <= present
    for name, ch in (("red", 0), ("green", 1), ("blue", 2)):
        px = rgb[seg == ids[name]].astype(float)
        assert px[:, ch].mean() > px[:, [c for c in range(3) if c != ch]].mean() + 40, name
    _, _, body = C.render_pinhole(model, data, T, 480, 360, fov_deg=90, seg="body")
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "red_body")
    np.testing.assert_array_equal(body == bid, seg == ids["red"])
    assert np.all(body[seg == ids["floor"]] == 0)  # the floor belongs to the world body


def test_model_camera_pose_equivalent(scene):
    """mujoco_camera_pose gives a model camera that renders the same view as render_pinhole."""
    xml = SCENE.replace('<light pos="0 0 3"', '<camera name="cam" fovy="60"/><light pos="0 0 3"')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    T = C.look_at([0.1, -0.4, 0.7], [0.6, 0.1, 0.2])
    pos, quat = C.mujoco_camera_pose(T)
    model.cam_pos[0], model.cam_quat[0] = pos, quat
    mujoco.mj_forward(model, data)
    w, h = 320, 240
    f = 0.5 * h / math.tan(math.radians(30))
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    _, _, seg_ours = C.render_pinhole(model, data, T, w, h, K=K)
    r = mujoco.Renderer(model, h, w)
    r.enable_segmentation_rendering()
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0  # render_pinhole hides sites (not physical)
    r.update_scene(data, camera="cam", scene_option=opt)
    ids = r.render()
    r.close()
    seg_mj = np.where(ids[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), ids[..., 0], -1)
    red = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "red")
    assert (seg_ours == red).sum() > 200
    assert np.mean(seg_ours == seg_mj) > 0.999


# ---------------------------------------------------------------- fisheye


@pytest.mark.parametrize("max_half_fov_deg,face", [(75.0, 0), (50.0, None)])
def test_fisheye_blob_and_depth(scene, rig, max_half_fov_deg, face):
    """Sphere centre projected by projectaria_tools == rendered blob centroid (< 1 px), and the
    fisheye depth there == z of the sphere surface (few mm); single pinhole and cube faces."""
    model, data, ids = scene
    calib = rig.slam_left
    centre = data.geom_xpos[ids["red"]]
    # look 52 deg to the side of the sphere: it lands far off-centre where distortion is strong
    # (and, with 90 deg cube faces, on a side face)
    T = C.look_at([0.0, 0.0, 0.45], [0.6, 0.1, 0.3])
    yaw = np.eye(4)
    c, s = math.cos(math.radians(52)), math.sin(math.radians(52))
    yaw[[0, 0, 2, 2], [0, 2, 0, 2]] = [c, s, -s, c]
    T = T @ yaw
    img, depth, seg = C.render_fisheye(model, data, T, calib, max_half_fov_deg=max_half_fov_deg)
    assert img.shape == (512, 512) and img.dtype == np.uint8  # grey for SLAM
    p = to_camera(T, centre)
    uv = calib.project(p)
    assert np.all(np.isfinite(uv)) and np.hypot(*(uv - [calib.params[1], calib.params[2]])) > 150
    ys, xs = np.nonzero(seg == ids["red"])
    assert len(xs) > 100
    assert np.hypot(xs.mean() - uv[0], ys.mean() - uv[1]) < 1.0
    u, v = np.rint(uv).astype(int)
    assert depth[v, u] == pytest.approx(sphere_surface_z(p, SPHERE_R), abs=3e-3)
    table = C.fisheye_remap(calib, max_half_fov_deg=max_half_fov_deg)
    if face is None:
        assert len(table.faces) > 1 and table.face_index[v, u] != 0  # really sampled a side face
    else:
        assert len(table.faces) == 1
    # outside the valid radius: no image, NaN depth, no segment
    yy, xx = np.mgrid[0:512, 0:512]
    outside = np.hypot(xx - calib.params[1], yy - calib.params[2]) > calib.valid_radius_px + 1
    assert outside.any() and np.all(img[outside] == 0) and np.all(np.isnan(depth[outside]))
    assert np.all(seg[outside] == -1)
    # floor depth agrees with the plane geometry (z along the fisheye axis)
    fl = (seg == ids["floor"]) & ~outside
    rays = table.rays[fl].astype(float)
    dirs = rays @ T[:3, :3].T
    t = -T[2, 3] / dirs[:, 2]
    z_true = t * rays[:, 2]
    assert np.median(np.abs(depth[fl] - z_true)) < 2e-3


def test_fisheye_rgb_and_right_camera(scene, rig):
    model, data, ids = scene
    T_world_device = C.look_at([0.0, 0.05, 0.5], [0.6, 0.1, 0.3])
    centre = data.geom_xpos[ids["red"]]
    for name in ("rgb", "slam_right"):
        calib = rig.cameras[name]
        T = T_world_device @ rig.T_device_camera(name)
        img, depth, seg = C.render_fisheye(model, data, T, calib)
        assert img.shape == ((calib.height, calib.width, 3) if name == "rgb" else (calib.height, calib.width))
        uv = calib.project(to_camera(T, centre))
        ys, xs = np.nonzero(seg == ids["red"])
        assert np.hypot(xs.mean() - uv[0], ys.mean() - uv[1]) < 1.0, name


def test_fisheye_render_region_renders_only_those_pixels(scene, rig):
    """With a region, the pinhole shrinks to a window of the same pixel grid; inside, the pixels are
    the whole render's; outside, no image, NaN depth, no segment."""
    model, data, ids = scene
    calib = rig.slam_left
    T = C.look_at([0.0, 0.05, 0.5], [0.6, 0.1, 0.3])
    full = C.fisheye_remap(calib)
    region = np.zeros((calib.height, calib.width), bool)
    region[100:400, 150:350] = True
    part = C.fisheye_remap(calib, region=region)
    assert part.faces[0].width * part.faces[0].height < 0.25 * full.faces[0].width * full.faces[0].height
    assert np.array_equal(part.valid, full.valid & region)
    img_f, depth_f, seg_f = C.render_fisheye(model, data, T, calib)
    img_r, depth_r, seg_r = C.render_fisheye(model, data, T, calib, region=region)
    assert np.all(img_r[~region] == 0) and np.all(np.isnan(depth_r[~region])) and np.all(seg_r[~region] == -1)
    inside = region & full.valid
    assert np.array_equal(seg_r[inside], seg_f[inside])
    assert np.array_equal(np.isfinite(depth_r[inside]), np.isfinite(depth_f[inside]))
    both = inside & np.isfinite(depth_f)
    assert both.sum() > 1000 and (np.abs(depth_r[both] - depth_f[both]) < 1e-4).mean() > 0.999
    assert np.abs(img_r[inside].astype(int) - img_f[inside].astype(int)).max() <= 2
    with pytest.raises(ValueError, match="render region"):
        C.fisheye_remap(calib, region=region[:10])


def test_remap_tables_cached(rig):
    cal = A.load_aria_gen2_rig(snapshot_only=True).slam_right  # a fresh calibration object
    t0 = time.perf_counter()
    a = C.fisheye_remap(cal, oversample=1.1)
    t1 = time.perf_counter()
    b = C.fisheye_remap(cal, oversample=1.1)
    t2 = time.perf_counter()
    assert a is b and (t2 - t1) < 0.1 * (t1 - t0)
    assert C.fisheye_remap(rig.slam_right, oversample=1.1) is a  # keyed on calibration content
    assert C.fisheye_remap(cal, oversample=1.0) is not a


# ---------------------------------------------------------------- sensor models


def test_realsense_noise_grows_with_depth_squared():
    rng = np.random.default_rng(0)
    kw = dict(baseline_m=0.05, focal_px=383.0, subpixel=0.08, dropout=0.0)
    near = N.realsense_depth_noise(np.full((300, 300), 0.5, np.float32), rng, **kw)
    far = N.realsense_depth_noise(np.full((300, 300), 1.0, np.float32), rng, **kw)
    s_near, s_far = near[near > 0].std(), far[far > 0].std()
    assert s_far / s_near == pytest.approx(4.0, rel=0.12)
    assert s_far == pytest.approx(1.0**2 * 0.08 / (383.0 * 0.05), rel=0.1)
    assert abs(far[far > 0].mean() - 1.0) < 1e-3
    np.testing.assert_allclose(far[far > 0] * 1000, np.rint(far[far > 0] * 1000), atol=1e-3)  # 1 mm steps


def test_realsense_holes_at_edges_and_dropouts():
    rng = np.random.default_rng(1)
    z = np.full((100, 200), 1.0, np.float32)
    z[:, 100:] = 0.6  # a 40 cm step at column 100
    z[:5, :5] = np.nan  # no surface
    out = N.realsense_depth_noise(z, rng, dropout=0.01)
    assert np.all(out[:, 98:102] == 0)  # hole along the depth edge
    assert np.all(out[:4, :4] == 0)
    interior = np.r_[10:90]
    valid_far = (out[interior][:, 10:90] > 0).mean()
    assert 0.97 < valid_far < 1.0  # dropouts, but few
    assert out.dtype == np.float32 and np.all(out >= 0)


def test_add_sensor_noise():
    rng = np.random.default_rng(2)
    img = np.full((200, 300), 100, np.uint8)
    out = N.add_sensor_noise(img, rng, vignetting=0.3)
    assert out.shape == img.shape and out.dtype == np.uint8
    centre, corner = out[90:110, 140:160].astype(float), out[:10, :10].astype(float)
    assert centre.mean() == pytest.approx(100, abs=1.5) and corner.mean() < 0.8 * centre.mean()
    assert 0.5 < centre.std() < 5
    bright = N.add_sensor_noise(img, rng, exposure=2.0, vignetting=0.0)
    assert bright.astype(float).mean() == pytest.approx(200, abs=2)
    rgb = N.add_sensor_noise(np.full((20, 30, 3), 50, np.uint8), rng, gain=2.0, vignetting=0.0)
    assert rgb.shape == (20, 30, 3) and rgb.astype(float).mean() == pytest.approx(100, abs=2)
    # shot + read noise: variance signal * 255 / full_well + read_noise^2 (DN), times gain^2
    for level, gain in ((20, 1.0), (200, 1.0), (120, 2.0)):
        flat = N.add_sensor_noise(np.full((400, 400), level, np.uint8), rng, vignetting=0.0, gain=gain)
        want = gain * math.sqrt(level * 255 / 4000 + 1.5 ** 2)
        assert flat.astype(float).std() == pytest.approx(want, rel=0.06)
    dark = N.add_sensor_noise(np.zeros((100, 100), np.uint8), rng, vignetting=0.0)
    assert dark.min() == 0 and dark.astype(float).mean() < 1.0  # read noise only, clipped at 0


def test_highlight_limited_exposure_keeps_a_bright_surface_out_of_saturation():
    rng = np.random.default_rng(3)
    img = np.clip(rng.normal(200, 20, (300, 300)), 0, 255).astype(np.uint8)  # a lit white surface with texture
    clipped = N.add_sensor_noise(img, rng, exposure=1.5, gain=1.2)
    assert (clipped == 255).mean() > 0.5                                     # the drawn exposure blows it out
    e = N.highlight_limited_exposure(img, 1.5, 1.2)
    assert 0.7 < e < 1.5
    kept = N.add_sensor_noise(img, rng, exposure=e, gain=1.2)
    assert (kept == 255).mean() < 0.02 and kept.std() > 10                   # texture survives
    dark = np.full((100, 100), 80, np.uint8)
    assert N.highlight_limited_exposure(dark, 1.3, 1.2) == 1.3               # never raised, untouched when dim
    masked = dark.copy()
    masked[:, :50] = 255                                                     # bright, but outside the valid area
    valid = np.zeros_like(masked, bool)
    valid[:, 50:] = True
    assert N.highlight_limited_exposure(masked, 1.3, 1.2, valid_mask=valid) == 1.3
    assert N.highlight_limited_exposure(masked, 1.3, 1.2) < 1.0
    rgb = np.zeros((50, 50, 3), np.uint8)
    rgb[..., 0] = 240                                                        # RGB: the brightest channel decides
    assert N.highlight_limited_exposure(rgb, 1.3, 1.0, vignetting=0.0) == pytest.approx(250 / 240)


# ---------------------------------------------------------------- in-scene RGB-D rig


def test_rgbd_pair_sees_the_table(scene):
    model, data, ids = scene
    centre = np.array([0.6, 0.0, 0.0])
    left, right = D.make_table_rgbd_pair(centre, distance_m=0.8, down_deg=50.0)
    for cam in (left, right):
        T = cam.T_base_camera
        off = centre - T[:3, 3]
        assert np.linalg.norm(off) == pytest.approx(0.8)
        np.testing.assert_allclose(T[:3, 2], off / 0.8, atol=1e-12)  # optical axis through the centre
        assert math.degrees(math.asin(-T[2, 2])) == pytest.approx(50.0)
    assert left.T_base_camera[1, 3] > 0 > right.T_base_camera[1, 3]
    frame = left.render(model, data, np.random.default_rng(3))
    assert frame.rgb.shape == (480, 640, 3) and frame.depth.shape == (480, 640)
    # centre pixel looks at the table centre (floor here) at 0.8 m
    assert frame.depth_true[240, 320] == pytest.approx(0.8, abs=2e-3)
    ok = frame.depth > 0
    assert 0.8 < ok.mean() < 0.999
    sigma = frame.depth_true**2 * 0.08 / (383.0 * 0.05)
    assert np.all(np.abs(frame.depth[ok] - frame.depth_true[ok]) < 6 * sigma[ok] + 1e-3)
    # holes along the red sphere's silhouette
    red = frame.seg == ids["red"]
    assert red.sum() > 200
    border = red & ~cv2.erode(red.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert (frame.depth[border] == 0).mean() > 0.9
