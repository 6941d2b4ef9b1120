"""``obs=perception``: the closed loop observes the object the way the dataset's in-scene chain
does — through the in-scene RGB-D pair, rendered every control step.

First step (after the settle): both cameras' depth (mm-quantised, 0 = invalid, as the recording
stores it) is lifted to the base frame with the robot's own pixels removed (self-filtering: the
robot renders its model at its measured joints, as a real system masks itself from its
URDF), the support plane is fitted, the objects standing on it are clustered
(``aina_pipe.perception.segment``: the segment stage's functions and parameters), each prompt is
given the cluster whose size is nearest the one the in-scene demo's segmentation measured for
it (``reference``: prompt → extent in m; without one, a single-prompt task takes the largest
cluster), and masks are grown by GrabCut. Query points are sampled on the masks and split over
the views as the track stage does. Every step: LK tracking in each view
(:class:`~aina_pipe.perception.track.LKTrack`) and the depth lift
(:class:`~aina_pipe.geometry.unproject.TrackLifter`), with the track and unproject stages'
parameters (:class:`PerceptionParams`); points the robot occludes keep their last position, as the dataset's do. Points
with no 3D position yet are masked out of the policy's input.

Frames: base frame (m); pixels of each camera's 640 x 480 image.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aina_pipe.params.segment import SegmentParams
from aina_pipe.params.track import TrackParams
from aina_pipe.params.unproject import UnprojectParams
from aina_pipe.perception.segment import SegmentationError


@dataclass(frozen=True)
class PerceptionParams:
    """The closed loop's perception: the segment / track / unproject stages' parameters (the
    evaluate stage's ``perception``, which pipeline.yaml links to theirs) and the stride of the
    plane fit and clustering (``stride_px``: every 2nd pixel is 4x faster than the stage's every pixel)."""

    segment: SegmentParams
    track: TrackParams
    unproject: UnprojectParams
    stride_px: int

    @classmethod
    def from_config(cls, perception: dict | None, stride_px: int) -> "PerceptionParams":
        """From ``{segment, track, unproject: params}`` (None: those stages' defaults)."""
        p = perception or {}
        return cls(SegmentParams.from_config(p.get("segment")), TrackParams.from_config(p.get("track")),
                   UnprojectParams.from_config(p.get("unproject")), int(stride_px))


class CameraObserver:
    """Object points of one episode from the in-scene RGB-D pair (see the module docstring).
    ``observe()`` renders, tracks and lifts one step; ``prompt_of_point`` (N,) names each point's
    prompt (index into ``prompts``)."""

    def __init__(self, sim, n_points: int, rng: np.random.Generator, *, reference: dict | None = None,
                 params: PerceptionParams):
        from aina_pipe.perception.track import LKTracker, lk_params
        from aina_pipe.sim.rgbd_camera import make_table_rgbd_pair

        cfg = sim.config
        self.sim, self.rng, self.p = sim, rng, params
        self.cameras = make_table_rgbd_pair(cfg.layout.table_center_base)
        self.is_robot = np.zeros(sim.model.nbody + 1, bool)  # indexed by body id + 1 (-1: no body)
        self.is_robot[_robot_bodies(sim.model) + 1] = True
        frames = [self._render(c) for c in self.cameras]
        masks = self._segment(frames, list(sim.prompts), reference)
        self._start_tracks(frames, masks, n_points, LKTracker(lk_params(params.track.to_dict())))
        self._first = frames

    def _render(self, cam):
        """(grey (H, W) uint8, depth (H, W) float32 m with NaN invalid and the robot removed, RGB)."""
        import cv2

        sim = self.sim
        fr = cam.render(sim.model, sim.data, self.rng, T_world_base=sim.T_world_base, seg="body")
        depth = np.round(np.asarray(fr.depth, np.float64) * 1000.0) * 1e-3  # the recording's uint16 mm
        depth = depth.astype(np.float32)
        depth[depth <= 0] = np.nan
        depth[self.is_robot[fr.seg + 1]] = np.nan
        return cv2.cvtColor(fr.rgb, cv2.COLOR_RGB2GRAY), depth, fr.rgb

    def _segment(self, frames, prompts: list[str], reference: dict | None) -> np.ndarray:
        """Masks (V, K, H, W) bool of the prompts in the first frame of each view."""
        from aina_pipe.perception import segment as S

        p = self.p.segment
        cameras = [(cam.K, cam.T_base_camera) for cam in self.cameras]
        points, pixels = S.lift_views([depth for _, depth, _ in frames], cameras, stride=self.p.stride_px)
        n, d, inliers = S.fit_support_plane(points, distance_m=p.plane_distance_m)
        clusters = S.objects_on_plane(points, pixels, n, d, inliers, min_height_m=p.min_height_m,
                                      max_height_m=p.max_height_m, eps_m=p.cluster_eps_m,
                                      min_points=p.min_cluster_points)
        chosen = name_clusters_by_size(clusters, prompts, reference, min_points=p.min_object_points,
                                       min_extent_m=p.min_object_extent_m)
        _, masks = S.object_masks([rgb for _, _, rgb in frames], points, pixels, clusters, [chosen[pr] for pr in prompts],
                                  plane=(n, d), cameras=cameras, merge_gap_m=p.merge_gap_m, close_px=p.close_px,
                                  grow_px=p.grow_px, grabcut_iters=p.grabcut_iters, min_height_m=p.min_height_m,
                                  inner_floor_margin_m=p.inner_floor_margin_m, extent_margin_m=p.extent_margin_m)
        return masks

    def _start_tracks(self, frames, masks, n_points: int, tracker) -> None:
        from aina_pipe.geometry.unproject import TrackLifter
        from aina_pipe.perception.track import queries_per_view

        p, lift = self.p.track, self.p.unproject
        self.views, owners = [], []
        for vi, q, owner in queries_per_view(masks, n_points, seed=p.seed, grid_px=p.grid_px):
            owners.append(owner)
            lifter = TrackLifter(len(q), fill_radius_px=lift.fill_radius_px, max_gap=lift.max_gap_frames,
                                 occlusion_margin_m=lift.occlusion_margin_m)
            self.views.append((vi, tracker.start(frames[vi][0], q, owner), lifter))
        self.prompt_of_point = np.concatenate(owners).astype(np.int64)

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """One control step: points (N, 3) base frame m (NaN where never lifted) and visible (N,)."""
        frames = self._first if self._first is not None else [self._render(c) for c in self.cameras]
        first, self._first = self._first is not None, None
        pts, vis = [], []
        for vi, track, lifter in self.views:
            grey, depth = frames[vi][0], frames[vi][1]
            uv, seen = (track.tracks[0], track.visible[0]) if first else track.step(grey)
            P, v3, _ = lifter.step(uv, seen, depth, self.cameras[vi].K, self.cameras[vi].T_base_camera)
            pts.append(P)
            vis.append(v3)
        return np.concatenate(pts), np.concatenate(vis)


def name_clusters_by_size(clusters, prompts: list[str], reference: dict | None, *,
                          min_points: int = SegmentParams.min_object_points,
                          min_extent_m: float = SegmentParams.min_object_extent_m) -> dict[str, int]:
    """prompt → cluster index: the assignment (each cluster once) whose extents are nearest, in
    log ratio, to ``reference`` {prompt: extent m} (the in-scene demo's segmentation); without a
    reference a single prompt takes the cluster with the most points. Clusters below
    ``min_points`` or ``min_extent_m`` are specks, never chosen."""
    from itertools import permutations

    ok = [i for i, c in enumerate(clusters) if len(c.points) >= min_points and c.extent_m >= min_extent_m]
    if len(ok) < len(prompts):
        raise SegmentationError(f"{len(ok)} object(s) on the support surface for {len(prompts)} prompt(s) {prompts}")
    if reference is None:
        if len(prompts) > 1:
            raise SegmentationError(f"prompts {prompts}: naming several objects needs the in-scene demo's "
                                    f"segmentation (their sizes) as the reference")
        return {prompts[0]: max(ok, key=lambda i: len(clusters[i].points))}
    missing = [p for p in prompts if p not in reference]
    if missing:
        raise SegmentationError(f"the reference names no size for prompt(s) {missing}")
    best = min(permutations(ok, len(prompts)),
               key=lambda pick: sum(abs(np.log(clusters[i].extent_m / float(reference[p]))) for p, i in zip(prompts, pick)))
    return dict(zip(prompts, best))


def _robot_bodies(model) -> np.ndarray:
    """Body ids of the robot (every body under the arm's root body)."""
    from aina_pipe.robot.model import ACTUATED_JOINTS

    root = model.body_rootid[model.jnt_bodyid[model.joint(ACTUATED_JOINTS[0]).id]]
    return np.flatnonzero(model.body_rootid == root)
