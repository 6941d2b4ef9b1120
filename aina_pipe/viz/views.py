"""Pieces the stages' Rerun views share: the frame a view opens on, where its 3D eye stands,
and a demo's first-frame cloud with its fingertip paths.

Both 3D frames the views show (``world``, gravity-aligned, and ``robot_base``) have z up.
"""
from __future__ import annotations

import numpy as np

UP = (0.0, 0.0, 1.0)
FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def busiest_frame(visible) -> int:
    """The frame with most points seen: a view opens there, not on the last (often emptiest) one."""
    counts = np.asarray(visible).reshape(len(visible), -1).sum(axis=1)
    return int(np.argmax(counts)) if counts.size else 0


def finite_rows(points) -> np.ndarray:
    """The rows of an (N, 3) array with no NaN."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return points[np.isfinite(points).all(axis=1)]


def eye_position(points, toward=None, *, target=None, elevation_deg: float = 35.0, distance: float = 3.0,
                 min_distance_m: float = 0.3) -> tuple:
    """(eye, target): ``target`` (default: the points' centre) and an eye ``distance`` times the
    points' radius about it (the 90th percentile of their distances) away, raised by
    ``elevation_deg`` on the side of ``toward`` (the camera that saw them; default: -x, -y)."""
    p = finite_rows(points)
    if target is None:
        target = p.mean(axis=0) if len(p) else np.zeros(3)
    target = np.asarray(target, dtype=np.float64)
    radius = float(np.percentile(np.linalg.norm(p - target, axis=1), 90)) if len(p) else 0.0  # strays aside
    side = (np.asarray(toward, float) - target) if toward is not None else np.array([-1.0, -0.6, 0.0])
    side[2] = 0.0
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([-1.0, 0.0, 0.0])
    el = np.radians(elevation_deg)
    direction = side * np.cos(el) + np.asarray(UP) * np.sin(el)
    return target + max(min_distance_m, distance * radius) * direction, target


def eye_on(points, toward=None, **kw):
    """The blueprint's 3D eye looking at ``points`` (see :func:`eye_position`), z up."""
    import rerun.blueprint as rrb

    eye, target = eye_position(points, toward, **kw)
    return rrb.EyeControls3D(position=eye, look_target=target, eye_up=UP)


def at_frame(frame: int, timeline: str = "frame"):
    """A view's visible time range held at one frame, whatever the time cursor says."""
    import rerun.blueprint as rrb

    at = rrb.TimeRangeBoundary.absolute(seq=int(frame))
    return rrb.VisibleTimeRange(timeline, start=at, end=at)


def log_demo(rec, path: str, points, visible, fingertips, colour, *, radius_m: float = 0.003) -> None:
    """A demo's object cloud at its first frame with points seen, and each fingertip's path."""
    import rerun as rr

    points, visible = np.asarray(points), np.asarray(visible)
    t0 = int(np.argmax(visible.any(axis=1)))
    seen = points[t0][visible[t0] & np.isfinite(points[t0]).all(axis=1)]
    rec.log(f"{path}/objects_first_frame", rr.Points3D(seen, colors=colour, radii=radius_m), static=True)
    tips = np.asarray(fingertips)
    for k, name in enumerate(FINGERS):
        trail = finite_rows(tips[:, k])
        if len(trail) > 1:
            rec.log(f"{path}/fingertips/{name}", rr.LineStrips3D([trail], colors=colour, radii=radius_m / 2),
                    static=True)


def log_hull(rec, path: str, footprint, heights, colour) -> None:
    """An object's hull as lines: its footprint's outline at the bottom and top heights, and the edges between."""
    import rerun as rr

    fp, (z0, z1) = np.asarray(footprint, float), heights
    ring = lambda z: np.c_[np.r_[fp, fp[:1]], np.full(len(fp) + 1, z)]  # noqa: E731
    edges = [np.array([[x, y, z0], [x, y, z1]]) for x, y in fp]
    rec.log(path, rr.LineStrips3D([ring(z0), ring(z1), *edges], colors=colour, radii=0.0012), static=True)
