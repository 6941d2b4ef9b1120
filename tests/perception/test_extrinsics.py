"""Stereo calibration on real recordings: a rectified frame that small calibration changes move
little (Gen 1 and Gen 2), the right camera's rotation refined from matched features, and MPS
online calibration. Uses projectaria_tools and the real samples in ../shared/data/aria."""
from pathlib import Path

import numpy as np
import pytest

from aina_pipe.sources.shared import aria_sample
from stereo_fixtures import gen2_front_calibrations

pytest.importorskip("projectaria_tools.core", reason="projectaria-tools is not installed")

ARIA = aria_sample()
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


# ---------------------------------------------------------------- refinement on an exactly known scene

def _turned(calib, P):
    from aina_pipe.sources.aria import camera_calibration_from_dict

    d = calib.to_dict()
    T = np.asarray(d["T_device_camera"])
    T[:3, :3] = T[:3, :3] @ P
    d["T_device_camera"] = T.tolist()
    return camera_calibration_from_dict(d)


@pytest.fixture(scope="module")
def plane_pairs():
    """Textured planes at 0.5 and 0.9 m rendered with the true Gen 2 calibration."""
    from aina_pipe.geometry.rectify import rectified_frame
    from stereo_fixtures import render_plane_pair

    cl, cr = gen2_front_calibrations()
    R = rectified_frame(cl.T_device_camera, cr.T_device_camera)
    return [render_plane_pair(cl, cr, d, R_rect_left=R.T) for d in (0.5, 0.9)]


def _ingest(cl, cr, pairs):
    from stereo_fixtures import FakeEntry

    return FakeEntry({"slam_left": np.stack([p[0] for p in pairs]), "slam_right": np.stack([p[1] for p in pairs]),
                      "T_world_device": np.stack([np.eye(4)] * len(pairs)),
                      "timestamps_ns": np.arange(len(pairs), dtype=np.int64) * 100_000_000},
                     {"calib_left": cl.to_dict(), "calib_right": cr.to_dict()},
                     {"slam_left": {"frame": cl.label}, "slam_right": {"frame": cr.label}})


def _perturbations(n, seed=26):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        a = rng.normal(size=3)
        yield _rotvec(np.radians(rng.uniform(0.3, 1.0)) * a / np.linalg.norm(a))


def test_refinement_recovers_the_right_cameras_turn(plane_pairs):
    from aina_pipe.geometry.extrinsics import RectifiedView, refine_right_camera
    from aina_pipe.geometry.rectify import right_margin_for

    cl, cr = gen2_front_calibrations()
    view = RectifiedView(1.25 * cl.focal_lengths[0], 512, 512,
                         right_margin_for(cl, cr, focal_scale=1.25, min_depth_m=0.25))
    errors = []
    for P in _perturbations(3):
        fit = refine_right_camera(plane_pairs, cl, _turned(cr, P), view)
        errors.append(_angle_deg(P @ fit.R))
        g = fit.diagnostics()
        assert g["matches_used"] > 500
        assert g["vertical_residual_px_before"]["median"] > 1.0 > 0.1 > g["vertical_residual_px_after"]["median"]
    assert np.median(errors) <= 0.05, errors


def test_the_rectify_stage_refines_and_depth_comes_back(tmp_path, plane_pairs):
    from stereo_fixtures import run_stage

    from stages.depth import depth
    from stages.disparity import disparity
    from stages.rectify import rectify

    cl, cr = gen2_front_calibrations()
    P = next(_perturbations(1))
    rec = {"id": "wild-turned", "kind": "aria_vrs"}   # a real recording: refinement on by default
    z_median = {}
    for name, ing, params in (("factory", _ingest(cl, _turned(cr, P), plane_pairs), {"refine_extrinsics": False}),
                              ("refined", _ingest(cl, _turned(cr, P), plane_pairs), {})):
        r, attrs = run_stage(rectify, tmp_path / f"r-{name}", recording=rec, ingest=ing, **params)
        d, _ = run_stage(disparity, tmp_path / f"d-{name}", recording=rec, rectify=r)
        z, _ = run_stage(depth, tmp_path / f"z-{name}", recording=rec, rectify=r, disparity=d)
        zz = z["depth"][0]
        z_median[name] = (float(np.nanmedian(np.abs(zz - 0.5))), float(np.isfinite(zz).mean()))
        ext = attrs["extrinsics"]
        assert ext["calibration"] == "factory"
        assert ext["refinement"]["status"] == ("off" if name == "factory" else "applied")
    assert attrs["extrinsics"]["refinement"]["rotation_deg"] == pytest.approx(_angle_deg(P), abs=0.05)
    assert z_median["refined"][0] < 0.5 * z_median["factory"][0] and z_median["refined"][0] < 0.005
    assert z_median["refined"][1] > z_median["factory"][1]


def test_simulated_recordings_are_not_refined_unless_asked(tmp_path, plane_pairs):
    from stereo_fixtures import run_stage

    from stages.rectify import rectify

    cl, cr = gen2_front_calibrations()
    _, attrs = run_stage(rectify, tmp_path, recording={"id": "wild-000", "kind": "sim_wild"},
                         ingest=_ingest(cl, cr, plane_pairs[:1]))
    assert attrs["extrinsics"]["refinement"] == {"status": "off"}


@pytest.mark.parametrize("params, why", [({"refine_min_matches": 10 ** 6}, "fewer than rectify.refine_min_matches"),
                                         ({"refine_max_deg": 0.1}, "implausible")])
def test_a_refusal_warns_naming_the_recording_and_keeps_the_calibration(tmp_path, plane_pairs, capfd, params, why):
    from stereo_fixtures import run_stage

    from aina_pipe.geometry.rectify import rectified_frame
    from stages.rectify import rectify

    cl, cr = gen2_front_calibrations()
    bad = _turned(cr, next(_perturbations(1)))
    r, attrs = run_stage(rectify, tmp_path, recording={"id": "wild-shaky", "kind": "aria_vrs"},
                         ingest=_ingest(cl, bad, plane_pairs), **params)
    ref = attrs["extrinsics"]["refinement"]
    assert ref["status"] == "refused" and why in ref["reason"]
    err = capfd.readouterr().err
    assert "warning: recording wild-shaky: stereo extrinsic refinement refused" in err and why in err
    np.testing.assert_allclose(r["T_left_rect"][:3, :3], rectified_frame(cl.T_device_camera, bad.T_device_camera))


# ---------------------------------------------------------------- MPS online calibration

def _online_lines():
    if not ONLINE.is_file():
        pytest.skip(f"{ONLINE} not found (the real Aria samples live in ../shared/data/aria)")
    return ONLINE.read_text().splitlines()


def _gen1_recording(tmp_path, lines, frames=3):
    """A Gen 1 recording (textured-noise images) whose factory calibration is the online one's first
    sample with the right camera turned by 0.5°, and an MPS folder holding ``lines``."""
    from stereo_fixtures import FakeEntry

    from aina_pipe.sources.online_calibration import read_online_calibration

    mps = tmp_path / "mps"
    (mps / "slam").mkdir(parents=True)
    (mps / "slam" / "online_calibration.jsonl").write_text("\n".join(lines) + "\n")
    from projectaria_tools.core import mps as pmps

    first = pmps.read_online_calibration(str(ONLINE))[0]
    from aina_pipe.sources.aria import AriaCameraCalibration

    cl, cr = (AriaCameraCalibration.from_projectaria(first.get_camera_calib(lab))
              for lab in ("camera-slam-left", "camera-slam-right"))
    cr = _turned(cr, _rotvec(np.radians([0.5, 0.0, 0.0])))
    oc = read_online_calibration(ONLINE, ("camera-slam-left",))
    ts = np.linspace(oc.timestamps_ns[0], oc.timestamps_ns[-1], frames).astype(np.int64)
    rng = np.random.default_rng(0)
    import cv2

    imgs = [cv2.GaussianBlur(rng.integers(0, 255, (480, 640), dtype=np.uint8), (0, 0), 1.5) for _ in range(2)]
    ing = FakeEntry({"slam_left": np.stack([imgs[0]] * frames), "slam_right": np.stack([imgs[1]] * frames),
                     "T_world_device": np.stack([np.eye(4)] * frames), "timestamps_ns": ts},
                    {"calib_left": cl.to_dict(), "calib_right": cr.to_dict()},
                    {"slam_left": {"frame": cl.label}, "slam_right": {"frame": cr.label}})
    return {"id": "gen1-x", "kind": "aria_vrs", "mps_dir": str(mps)}, ing, cr


def test_online_calibration_is_read_with_projectaria_tools():
    from aina_pipe.sources.online_calibration import read_online_calibration

    _online_lines()
    oc = read_online_calibration(ONLINE, ("camera-slam-left", "camera-slam-right"))
    assert len(oc) == 122 and np.all(np.diff(oc.timestamps_ns) > 0)
    assert oc.params["camera-slam-right"].shape == (122, 15)
    B = np.linalg.norm(np.einsum("nji,nj->ni", oc.T_device_camera["camera-slam-left"][:, :3, :3],
                                 oc.T_device_camera["camera-slam-right"][:, :3, 3]
                                 - oc.T_device_camera["camera-slam-left"][:, :3, 3]), axis=1)
    assert 0.137 < B.min() <= B.max() < 0.138


@pytest.mark.parametrize("spread, mode", [(0.1, "per_recording"), (0.005, "per_frame")])
def test_rectify_uses_the_online_calibration(tmp_path, spread, mode):
    from stereo_fixtures import run_stage

    from aina_pipe.geometry.rectify import rectified_frame
    from stages.rectify import rectify

    rec, ing, factory_right = _gen1_recording(tmp_path, _online_lines())
    r, attrs = run_stage(rectify, tmp_path / "r", recording=rec, ingest=ing, online_max_spread_deg=spread)
    ext = attrs["extrinsics"]
    assert ext["calibration"] == "mps_online_calibration" and ext["online_calibration"]["mode"] == mode
    assert ext["refinement"] == {"status": "off"}   # auto: online calibration is there
    assert ("T_device_rect_frames" in r) == (mode == "per_frame")
    # the factory's 0.5° turn is not what rectified the pair
    factory = rectified_frame(np.asarray(ing.attrs["calib_left"]["T_device_camera"]), factory_right.T_device_camera)
    assert _angle_deg(factory.T @ r["T_left_rect"][:3, :3]) > 0.1


@pytest.mark.parametrize("damage", ["truncated", "no_right_camera"])
def test_a_malformed_online_calibration_names_the_recording_and_the_file(tmp_path, damage):
    import json

    from stereo_fixtures import run_stage

    from stages.rectify import rectify

    lines = _online_lines()[:5]
    if damage == "truncated":
        lines[2] = lines[2][:300]
    else:
        d = json.loads(lines[1])
        d["CameraCalibrations"] = [c for c in d["CameraCalibrations"] if c["Label"] != "camera-slam-right"]
        lines[1] = json.dumps(d)
    rec, ing, _ = _gen1_recording(tmp_path, lines)
    with pytest.raises(ValueError, match=r"recording gen1-x: .*online_calibration.jsonl: MPS online calibration") as e:
        run_stage(rectify, tmp_path / "r", recording=rec, ingest=ing)
    assert ("parse error" in str(e.value)) if damage == "truncated" else ("no camera 'camera-slam-right'" in str(e.value))
    assert "rectify.online_calibration=false" in str(e.value)


def test_the_rectify_key_covers_the_mps_folder(tmp_path):
    import yaml

    from aina_pipe.engine.plan import SourceHasher

    spec = yaml.safe_load((Path(__file__).resolve().parents[2] / "pipeline.yaml").read_text())["stages"]["rectify"]
    assert spec["source"] == "mps_dir"
    (tmp_path / "slam").mkdir()
    f = tmp_path / "slam" / "online_calibration.jsonl"
    f.write_text("{}\n")
    before = SourceHasher(tmp_path / "memo.json").content_hash(tmp_path / "slam")
    f.write_text("{ }\n")
    assert SourceHasher(tmp_path / "memo2.json").content_hash(tmp_path / "slam") != before
