"""The stages' Rerun views: colours readable on both themes, the unproject view held at its
busiest frame, the segment view's background transparent (read back from the .rrd)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("rerun")

from aina_pipe.viz import palette, session  # noqa: E402
from aina_pipe.viz.views import busiest_frame, eye_position  # noqa: E402
from stereo_fixtures import FakeEntry  # noqa: E402


def _luma(rgb) -> float:
    r, g, b = rgb[:3]
    return 0.299 * r + 0.587 * g + 0.114 * b


def test_view_colours_are_distinct_and_readable_on_light_and_dark():
    colours = [*palette.DEMOS, palette.IN_SCENE, palette.HULL]
    for a, b in itertools.combinations(colours, 2):
        assert np.linalg.norm(np.subtract(a, b)) > 60, (a, b)
    for c in [*colours, palette.OBJECT, palette.HELD, palette.FINGERTIPS]:
        assert 40 < _luma(c) < 200, c  # neither white nor black: both themes' backgrounds show it


def test_busiest_frame_and_the_eye_that_sees_the_points():
    visible = np.zeros((5, 10), bool)
    visible[1, :3], visible[3, :8], visible[4, :2] = True, True, True
    assert busiest_frame(visible) == 3
    pts = np.random.default_rng(0).normal([1.0, 2.0, 0.5], 0.05, (200, 3))
    eye, target = eye_position(np.r_[pts, [[np.nan] * 3]], toward=[0.0, 2.0, 3.0])
    np.testing.assert_allclose(target, pts.mean(0))
    assert eye[0] < target[0] and eye[2] > target[2]  # on the camera's side, above


def _unproject_entry(T=6, N=20):
    rng = np.random.default_rng(1)
    O = rng.normal([0.5, 0.0, 0.1], 0.03, (T, N, 3)).astype(np.float32)
    V = np.zeros((T, N), bool)
    V[np.arange(T)[:, None], np.arange(N)[None]] = np.arange(N)[None] < [[4], [9], [20], [12], [6], [2]]
    F = np.repeat(O[:, :5], 1, axis=0)
    return FakeEntry({"object_points": O, "object_visible": V, "fingertips": F})


def test_unproject_view_opens_held_at_the_frame_with_most_points_seen(tmp_path):
    from stages.unproject import visualize

    rrd = tmp_path / "u.rrd"
    rec = session.open_recording("aina-test-unproject", mode="save", rrd_path=rrd)
    visualize(rec, _unproject_entry())
    session.close_recording(rec)
    views = session.read_rrd(rrd, blueprint=True)
    (held,) = [e for e, c in views.items() if "VisibleTimeRanges:ranges" in c]
    (ranges,) = session.read_rrd_column(rrd, held, "VisibleTimeRanges:ranges", blueprint=True)
    assert ranges[0] == {"timeline": "frame", "range": {"start": 2, "end": 2}}
    assert any("EyeControls3D:position" in c for c in views.values())


def test_segment_view_leaves_the_background_transparent(tmp_path):
    from stages.segment import visualize

    masks = np.zeros((2, 2, 8, 10), bool)
    masks[:, 0, 2:5, 2:6], masks[:, 1, 5:7, 6:9] = True, True
    entry = FakeEntry({"masks": masks}, {"frame": 3, "prompts": ["cup", "bowl"], "views": ["left", "right"]})
    rrd = tmp_path / "s.rrd"
    rec = session.open_recording("aina-test-segment", mode="save", rrd_path=rrd)
    visualize(rec, entry)
    session.close_recording(rec)
    (context,) = session.read_rrd_column(rrd, "/segment", "AnnotationContext:context")
    by_id = {c["class_id"]: c["class_description"]["info"] for c in context[0]}
    assert sorted(by_id) == [0, 1, 2]
    assert by_id[0]["color"] & 0xFF == 0  # class 0: alpha 0
    assert len({by_id[k]["color"] for k in (1, 2)}) == 2 and all(by_id[k]["color"] & 0xFF for k in (1, 2))
    views = session.read_rrd(rrd, blueprint=True)
    origins = [e for e, c in views.items() if "ViewBlueprint:space_origin" in c]
    assert len(origins) == 2
