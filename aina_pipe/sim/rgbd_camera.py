"""The in-scene RGB-D cameras: a RealSense-like camera with known extrinsics in the robot base
frame (:class:`RGBDCamera`, rendered with :func:`~aina_pipe.sim.cameras.render_pinhole` and the
:mod:`~aina_pipe.sim.sensor_noise` models) and the in-scene pair (:func:`make_table_rgbd_pair`).
Camera frames are OpenCV's (x right, y down, z forward); metres."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Sequence

import numpy as np

from aina_pipe.sim.cameras import _check_pose, look_at, render_pinhole
from aina_pipe.sim.sensor_noise import add_sensor_noise, realsense_depth_noise
from aina_pipe.world.layout import SceneLayout

#: RealSense D435 colour camera at 640x480 (depth aligned to colour), typical factory intrinsics.
D435_COLOR_K = np.array([[615.0, 0.0, 319.5], [0.0, 615.0, 239.5], [0.0, 0.0, 1.0]])


class RGBDFrame(NamedTuple):
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, measured (noisy), 0 = invalid
    depth_true: np.ndarray  # (H, W) float32 metres along z, NaN = no surface
    seg: np.ndarray  # (H, W) int32 geom (or body) ids, -1 = none


@dataclass(eq=False)
class RGBDCamera:
    """A RealSense-like RGB-D camera with known extrinsics in the robot base frame.

    ``T_base_camera`` maps camera (OpenCV) -> robot base. Rendering assumes the
    MuJoCo world is the robot base frame unless ``T_world_base`` is given.
    Depth is registered to the colour camera (same K); its noise uses the depth
    imager's ``depth_focal_px`` and ``baseline_m``.
    """

    width: int = 640
    height: int = 480
    K: np.ndarray = field(default_factory=lambda: D435_COLOR_K.copy())
    T_base_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = "rgbd"
    depth_focal_px: float = 383.0
    baseline_m: float = 0.05
    subpixel: float = 0.08
    edge_threshold_m: float = 0.03
    dropout: float = 0.003
    rgb_noise: bool = True

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, dtype=np.float64)
        self.T_base_camera = _check_pose(self.T_base_camera)

    def render(
        self, model, data, rng: np.random.Generator | None = None, *, T_world_base: Any = None, seg: str = "geom"
    ) -> RGBDFrame:
        rng = np.random.default_rng() if rng is None else rng
        T = self.T_base_camera if T_world_base is None else np.asarray(T_world_base, float) @ self.T_base_camera
        rgb, depth_true, segm = render_pinhole(model, data, T, self.width, self.height, K=self.K, seg=seg)
        depth = realsense_depth_noise(
            depth_true, rng, baseline_m=self.baseline_m, focal_px=self.depth_focal_px, subpixel=self.subpixel,
            edge_threshold_m=self.edge_threshold_m, dropout=self.dropout,
        )
        if self.rgb_noise:
            rgb = add_sensor_noise(rgb, rng, vignetting=0.1)
        return RGBDFrame(rgb, depth, depth_true, segm)


def make_table_rgbd_pair(
    table_center_base: Sequence[float] = SceneLayout().table_center_base,
    *,
    distance_m: float = 1.1,
    down_deg: float = 40.0,
    azimuths_deg: tuple[float, float] = (50.0, -50.0),
    **camera_kwargs: Any,
) -> tuple[RGBDCamera, RGBDCamera]:
    """Two RGB-D cameras looking at a table region, extrinsics known in the robot base frame
    (``table_center_base`` by default the pipeline's layout's table centre).

    The base frame has z up and the table in front of the robot along +x. Each
    camera sits ``distance_m`` from ``table_center_base`` along its line of
    sight, ``down_deg`` below horizontal, at azimuth ``azimuths_deg`` about the
    table centre (0 deg = on the far side of the table along +x, positive
    towards +y = the robot's left), and looks at the table centre: the default
    is a front-left and a front-right camera, 100 deg apart, far and high enough that both see
    the demonstrator's hand over the table in most frames (85% on the toaster demo; at 0.75 m
    and 50 deg down the left camera saw it in 15%).
    """
    if not 0.0 < down_deg < 90.0:
        raise ValueError(f"down_deg must be in (0, 90), got {down_deg}")
    c = np.asarray(table_center_base, dtype=np.float64)
    cams = []
    for az, name in zip(azimuths_deg, ("front_left", "front_right")):
        a, e = math.radians(az), math.radians(down_deg)
        eye = c + distance_m * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        cams.append(RGBDCamera(T_base_camera=look_at(eye, c), name=name, **camera_kwargs))
    return cams[0], cams[1]
