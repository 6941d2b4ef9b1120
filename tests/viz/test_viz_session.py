"""Round-trip tests for aina_pipe.viz.session against rerun-sdk 0.41.

Headless-safe: anything that could open a window or block runs in a subprocess
with a hard timeout.

Decision for mode="spawn" without a display: ``open_recording`` raises
``ViewerUnavailableError`` (a RuntimeError) *immediately*, before importing rerun
or starting any process.  Rationale: rerun's own ``rr.spawn`` only logs a warning
when the viewer dies ("did not bind to port ... in time") after ~6-10 s, and the
following flush then fails after a further ~6 s gRPC connect timeout - silent,
slow failure that is wrong for a CLI pipeline.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
if str(REPO_ROOT) not in sys.path:  # allow plain `pytest` without installing the package
    sys.path.insert(0, str(REPO_ROOT))

rr = pytest.importorskip("rerun")

from aina_pipe.viz import session  # noqa: E402

SUBPROCESS_TIMEOUT_S = 30


def _subprocess_env(**overrides: str | None) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get("PYTHONPATH")]))
    for key, value in overrides.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def _run_py(code: str, **env: str | None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
        env=_subprocess_env(**env),
        cwd=REPO_ROOT,
    )


@pytest.fixture(autouse=True)
def _strict_rerun():
    """Make rerun raise on bad log calls instead of only warning."""
    prev = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(prev)


# ----------------------------------------------------------------------------------------
# Fixture data
# ----------------------------------------------------------------------------------------

H, W = 6, 8
POINTS = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [-1.5, 0.25, 10.0]], dtype=np.float32)
COLORS = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], dtype=np.uint8)
RGB = np.arange(H * W * 3, dtype=np.uint8).reshape(H, W, 3)
DEPTH = (np.arange(H * W, dtype=np.float32).reshape(H, W) * 0.01 + 0.5).astype(np.float32)
K = np.array([[50.0, 0.0, W / 2], [0.0, 50.0, H / 2], [0.0, 0.0, 1.0]], dtype=np.float32)
CAM_T = np.array([0.1, -0.2, 1.5], dtype=np.float32)
LOSSES = [1.0, 0.5, 0.25, 0.125]


@pytest.fixture(scope="module")
def saved_rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rrd = tmp_path_factory.mktemp("viz") / "nested" / "dir" / "run.rrd"  # parents don't exist yet
    rec = session.open_recording("aina_pipe_test", mode="save", rrd_path=rrd, recording_id="rec-1")
    assert isinstance(rec, rr.RecordingStream)
    # Must not have touched the global recording.
    assert rr.get_global_data_recording() is None

    rec.set_time("frame", sequence=0)
    rec.log("world/points", rr.Points3D(POINTS, colors=COLORS))
    rec.log("world/camera", rr.Transform3D(translation=CAM_T), rr.Pinhole(image_from_camera=K, resolution=[W, H]))
    rec.log("world/camera/rgb", rr.Image(RGB))
    rec.log("world/camera/depth", rr.DepthImage(DEPTH, meter=1.0))
    for frame, loss in enumerate(LOSSES):
        rec.set_time("frame", sequence=frame)
        rec.log("metrics/loss", rr.Scalars(loss))
    session.close_recording(rec)
    return rrd


# ----------------------------------------------------------------------------------------
# save / read-back
# ----------------------------------------------------------------------------------------


def test_rrd_file_complete(saved_rrd: Path) -> None:
    assert saved_rrd.is_file() and saved_rrd.stat().st_size > 0
    # LazyStore needs the RRD footer/manifest -> proves close_recording finalised the file.
    from rerun.chunk import RrdReader

    reader = RrdReader(saved_rrd)
    (entry,) = reader.recordings()
    assert entry.application_id == "aina_pipe_test"
    assert entry.recording_id == "rec-1"
    assert len(reader.store()) > 0

    exe = session.rerun_executable()
    if exe is not None:  # rerun's own CLI agrees the file is valid
        res = subprocess.run([exe, "rrd", "verify", str(saved_rrd)], capture_output=True, text=True, timeout=20)
        assert res.returncode == 0, res.stderr


def test_read_rrd_entities_and_components(saved_rrd: Path) -> None:
    got = session.read_rrd(saved_rrd)
    assert got == {
        "/world/points": {"Points3D:positions", "Points3D:colors"},
        "/world/camera": {"Transform3D:translation", "Pinhole:image_from_camera", "Pinhole:resolution"},
        "/world/camera/rgb": {"Image:buffer", "Image:format"},
        "/world/camera/depth": {"DepthImage:buffer", "DepthImage:format", "DepthImage:meter"},
        "/metrics/loss": {"Scalars:scalars"},
    }
    assert "/__properties" in session.read_rrd(saved_rrd, include_properties=True)


def test_points_roundtrip(saved_rrd: Path) -> None:
    (pos,) = session.read_rrd_column(saved_rrd, "world/points", "Points3D:positions")
    assert pos.dtype == np.float32 and pos.shape == (3, 3)
    np.testing.assert_array_equal(pos, POINTS)
    # short field name and leading slash are accepted too
    (pos2,) = session.read_rrd_column(saved_rrd, "/world/points", "positions")
    np.testing.assert_array_equal(pos2, POINTS)

    (colors,) = session.read_rrd_column(saved_rrd, "world/points", "Points3D:colors")
    # rerun stores colors as packed uint32 0xRRGGBBAA
    rgba = np.stack([(colors >> s) & 0xFF for s in (24, 16, 8, 0)], axis=-1).astype(np.uint8)
    np.testing.assert_array_equal(rgba[:, :3], COLORS)
    assert (rgba[:, 3] == 255).all()


def test_camera_roundtrip(saved_rrd: Path) -> None:
    (t,) = session.read_rrd_column(saved_rrd, "world/camera", "Transform3D:translation")
    np.testing.assert_array_equal(t, CAM_T[None])
    (k,) = session.read_rrd_column(saved_rrd, "world/camera", "Pinhole:image_from_camera")
    # PinholeProjection is stored column-major (flattened Mat3x3 in column order).
    np.testing.assert_allclose(k.reshape(3, 3).T, K)
    (res,) = session.read_rrd_column(saved_rrd, "world/camera", "Pinhole:resolution")
    np.testing.assert_array_equal(res, [[W, H]])


def test_images_roundtrip(saved_rrd: Path) -> None:
    (fmt,) = session.read_rrd_column(saved_rrd, "world/camera/rgb", "Image:format")
    assert (fmt[0]["height"], fmt[0]["width"]) == (H, W)
    (rgb,) = session.read_rrd_image(saved_rrd, "world/camera/rgb")
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, RGB)

    (depth,) = session.read_rrd_image(saved_rrd, "world/camera/depth")
    assert depth.shape == (H, W) and depth.dtype == np.float32
    np.testing.assert_array_equal(depth, DEPTH)
    (meter,) = session.read_rrd_column(saved_rrd, "world/camera/depth", "DepthImage:meter")
    np.testing.assert_array_equal(meter, [1.0])


def test_scalars_on_frame_timeline(saved_rrd: Path) -> None:
    rows = session.read_rrd_rows(saved_rrd, "metrics/loss", "Scalars:scalars", timeline="frame")
    assert [t for t, _ in rows] == list(range(len(LOSSES)))
    assert [float(v[0]) for _, v in rows] == LOSSES
    assert [float(v[0]) for v in session.read_rrd_column(saved_rrd, "metrics/loss", "scalars")] == LOSSES


def test_read_errors(saved_rrd: Path, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        session.read_rrd(tmp_path / "missing.rrd")
    with pytest.raises(KeyError):
        session.read_rrd_column(saved_rrd, "world/nope", "Points3D:positions")
    with pytest.raises(KeyError):
        session.read_rrd_column(saved_rrd, "world/points", "Points3D:radii")


def test_two_recordings_coexist(tmp_path: Path) -> None:
    a = session.open_recording("app_a", mode="save", rrd_path=tmp_path / "a.rrd")
    b = session.open_recording("app_b", mode="save", rrd_path=tmp_path / "b.rrd")
    assert a.get_recording_id() != b.get_recording_id()
    a.log("only_a", rr.Points3D([[1.0, 1.0, 1.0]]))
    b.log("only_b", rr.Points3D([[2.0, 2.0, 2.0]]))
    session.close_recording(a)
    session.close_recording(b)
    assert set(session.read_rrd(tmp_path / "a.rrd")) == {"/only_a"}
    assert set(session.read_rrd(tmp_path / "b.rrd")) == {"/only_b"}
    np.testing.assert_array_equal(session.read_rrd_column(tmp_path / "b.rrd", "only_b", "positions")[0], [[2, 2, 2]])


def test_application_id_is_kept_as_is_without_a_migration_warning(tmp_path: Path, capfd) -> None:
    app = session.application_id("aina", "toaster", "unproject")
    assert app == "aina-toaster-unproject"
    assert session.application_id("aina", "my.task/v2", "seg ment") == "aina-my-task-v2-seg-ment"
    rec = session.open_recording(app, mode="save", rrd_path=tmp_path / "app.rrd")
    rec.log("p", rr.Points3D([[0.0, 0.0, 0.0]]))
    session.close_recording(rec)
    from rerun.chunk import RrdReader

    (entry,) = RrdReader(tmp_path / "app.rrd").recordings()
    assert entry.application_id == app
    assert "requires migration" not in capfd.readouterr().err


def test_open_recording_validation(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="mode"):
        session.open_recording("x", mode="bogus", rrd_path=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="rrd_path"):
        session.open_recording("x", mode="save", rrd_path=None)


def test_how_to_open(saved_rrd: Path) -> None:
    text = session.how_to_open(saved_rrd)
    assert str(saved_rrd.resolve()) in text
    assert "--web-viewer" in text
    # the address that opens the recording, not the viewer's welcome screen
    assert "http://localhost:9090/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9876%2Fproxy" in text
    first_cmd = text.splitlines()[0].split(":", 1)[1].split()[0]
    assert Path(first_cmd).name.startswith("rerun")


# ----------------------------------------------------------------------------------------
# Process-isolated checks (never hang CI)
# ----------------------------------------------------------------------------------------


def test_import_does_not_import_rerun() -> None:
    res = _run_py(
        """
        import sys
        import aina_pipe.viz.session
        assert "rerun" not in sys.modules and "rerun_bindings" not in sys.modules, "rerun imported"
        print("ok")
        """
    )
    assert res.returncode == 0, res.stderr
    assert "ok" in res.stdout


@pytest.mark.skipif(sys.platform != "linux", reason="display detection via env vars is Linux-only")
def test_spawn_without_display_fails_fast() -> None:
    res = _run_py(
        """
        import sys, time
        from aina_pipe.viz.session import open_recording, ViewerUnavailableError
        t0 = time.monotonic()
        try:
            open_recording("spawn_test", mode="spawn", rrd_path=None)
        except ViewerUnavailableError as exc:
            print("RAISED", round(time.monotonic() - t0, 3), exc)
            assert "rerun" not in sys.modules  # failed before even importing rerun
            sys.exit(0)
        print("NO ERROR")
        sys.exit(1)
        """,
        DISPLAY=None,
        WAYLAND_DISPLAY=None,
        WAYLAND_SOCKET=None,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "RAISED" in res.stdout and "no display" in res.stdout
    elapsed = float(res.stdout.split()[1])
    assert elapsed < 1.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serve_mode_hosts_web_viewer() -> None:
    grpc_port, web_port = _free_port(), _free_port()
    res = _run_py(
        f"""
        import urllib.request
        import rerun as rr
        from aina_pipe.viz.session import open_recording, close_recording
        rec = open_recording("serve_test", mode="serve", rrd_path=None,
                             grpc_port={grpc_port}, web_port={web_port})
        rec.log("p", rr.Points3D([[1.0, 2.0, 3.0]]))
        with urllib.request.urlopen("http://127.0.0.1:{web_port}/", timeout=10) as r:
            assert r.status == 200
            assert b"<html" in r.read().lower()
        close_recording(rec)
        print("SERVED")
        """
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "SERVED" in res.stdout
    assert f"http://localhost:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy" in res.stdout
