"""Tabletop segmentation without neural weights: which pixels of the first frame are the objects
the task's prompts name.

1. Lift the first frame's depth to world points (gravity-aligned world, z up).
2. Fit the support plane (seeded RANSAC, refined by least squares): the largest near-horizontal
   plane once a floor below another plane is set aside (neither the floor nor an object's flat top).
3. Cluster the points standing on it (open3d DBSCAN), within the table's footprint.
4. Name the clusters: prompt 1 is the object the fingertips first stay in contact with; every
   later prompt is the place the hand lingers over most afterwards (e.g. the bowl the toy is
   dropped into). Clusters the hand never dwells at (distractors) are never chosen. Optional
   registry hints (``size_m``: the object's extent range, checked on the cluster joined with its
   pieces, as its mask will be) are preferred: a cluster outside the range is chosen only when
   none inside it qualifies, and the choice says so.
5. Each chosen object's pixels (its pieces merged), closed and hole-filled and grown by GrabCut
   over the image, are its mask.

Units: metres, pixels; frames as noted per function.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from aina_pipe.params.segment import SegmentParams as _SEG  # the segment stage's parameters: the defaults here


class SegmentationError(ValueError):
    """A prompt could not be matched to any object (per recording)."""


@dataclass
class Cluster:
    label: int
    points: np.ndarray          # (n, 3) world
    pixels: np.ndarray          # (n, 2) int (u, v) in the depth image
    centroid: np.ndarray = field(init=False)
    extent_m: float = field(init=False)

    def __post_init__(self):
        self.centroid = self.points.mean(axis=0)
        lo, hi = np.percentile(self.points, [2, 98], axis=0)
        self.extent_m = float(np.max(hi - lo))


def depth_to_world(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, stride: int = 1):
    """Valid pixels of a depth image (m along the camera z, NaN invalid) as world points.
    Returns points (n, 3) and their pixels (n, 2) int (u, v)."""
    from aina_pipe.geometry.unproject import lift_pixels

    vv, uu = np.mgrid[0:depth.shape[0]:stride, 0:depth.shape[1]:stride]
    z = depth[vv, uu]
    ok = np.isfinite(z)
    uv = np.stack([uu[ok], vv[ok]], axis=1)
    return lift_pixels(uv, z[ok], K, T_world_cam), uv


def fit_support_plane(points: np.ndarray, *, distance_m: float = _SEG.plane_distance_m, max_tilt_deg: float = 15.0,
                      tries: int = 10, min_inliers: int = 500, floor_gap_m: float = 0.3, floor_ratio: float = 0.25,
                      seed: int = 0):
    """The support surface: the largest near-horizontal plane (:func:`ransac_plane`) among the
    ``tries`` largest planes, after setting aside a floor — a plane with another horizontal plane at
    least ``floor_gap_m`` above it that has at least ``floor_ratio`` of its inliers (a table seen at
    a grazing angle gives fewer inliers than the floor beyond it; a speck of a plane above the
    table does not make the table a floor). An object's flat top is smaller than the table around
    it. Returns (normal (3,) pointing up, offset d with n·p + d = 0, inlier mask)."""
    rng = np.random.default_rng(seed)
    remaining = np.arange(len(points))
    candidates = []
    for _ in range(tries):
        if len(remaining) < min_inliers:
            break
        n, d, idx = ransac_plane(points[remaining], distance_m, rng)
        if n[2] < 0:
            n, d = -n, -d
        idx = remaining[idx]
        if len(idx) >= min_inliers and np.degrees(np.arccos(min(1.0, n[2]))) <= max_tilt_deg:
            candidates.append((n, d, idx, float(np.median(points[idx, 2]))))
        remaining = np.setdiff1d(remaining, idx)
    if not candidates:
        raise SegmentationError("no horizontal support surface found in the first frame's depth")
    above_floor = [c for c in candidates
                   if not any(o[3] >= c[3] + floor_gap_m and len(o[2]) >= floor_ratio * len(c[2]) for o in candidates)]
    n, d, idx, _ = max(above_floor, key=lambda c: len(c[2]))
    mask = np.zeros(len(points), dtype=bool)
    mask[idx] = True
    return n, d, mask


def ransac_plane(points: np.ndarray, distance_m: float, rng: np.random.Generator, *, hypotheses: int = 500,
                 scored_points: int = 8192, refinements: int = 2) -> tuple[np.ndarray, float, np.ndarray]:
    """The plane through the most ``points`` (N, 3) within ``distance_m``: ``hypotheses`` planes
    through 3 random points each, scored on one random subset of ``scored_points``, the best refit
    by least squares to all its inliers ``refinements`` times. Returns (unit normal, d with
    n·p + d = 0, inlier indices); no plane (fewer than 3 points, all collinear): empty indices.

    Deterministic for a given ``rng`` state. open3d's ``segment_plane`` is not (0.20, more than
    one thread, seeded or not: Open3D issue #7270): it gave the same recording's table two
    different planes on alternate calls, so the same cache key held different masks."""
    P = np.asarray(points, dtype=np.float64)
    none = (np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(0, int))
    if len(P) < 3:
        return none
    tri = P[rng.integers(0, len(P), (hypotheses, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1)
    ok = length > 1e-12
    if not ok.any():
        return none
    normals = normals[ok] / length[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    sub = P[rng.choice(len(P), scored_points, replace=False)] if len(P) > scored_points else P
    score = (np.abs(sub @ normals.T + offsets) <= distance_m).sum(axis=0)
    best = int(np.argmax(score))
    n, d = normals[best], float(offsets[best])
    for _ in range(refinements):
        inl = P[np.abs(P @ n + d) <= distance_m]
        if len(inl) < 3:
            break
        c = inl.mean(axis=0)
        n = np.linalg.eigh(np.cov((inl - c).T))[1][:, 0]  # the direction of least spread
        d = -float(n @ c)
    return n, d, np.flatnonzero(np.abs(P @ n + d) <= distance_m)


def objects_on_plane(points: np.ndarray, pixels: np.ndarray, normal: np.ndarray, d: float, inliers: np.ndarray, *,
                     min_height_m: float = _SEG.min_height_m, max_height_m: float = _SEG.max_height_m,
                     footprint_margin_m: float = 0.03, eps_m: float = _SEG.cluster_eps_m,
                     min_points: int = _SEG.min_cluster_points, exclude: np.ndarray | None = None,
                     exclude_radius_m: float = _SEG.hand_exclusion_m) -> list[Cluster]:
    """Clusters (DBSCAN) of the points between min and max height above the plane, inside the
    plane inliers' footprint (their xy bounding box + margin), away from ``exclude`` points
    (e.g. the hand's landmarks)."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    h = points @ normal + d
    lo, hi = points[inliers, :2].min(axis=0) - footprint_margin_m, points[inliers, :2].max(axis=0) + footprint_margin_m
    keep = (h > min_height_m) & (h < max_height_m) & np.all((points[:, :2] >= lo) & (points[:, :2] <= hi), axis=1)
    if exclude is not None and len(exclude):
        near, _ = cKDTree(exclude).query(points[keep], distance_upper_bound=exclude_radius_m)
        idx = np.flatnonzero(keep)
        keep[idx[np.isfinite(near)]] = False
    idx = np.flatnonzero(keep)
    if len(idx) < min_points:
        return []
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[idx]))
    labels = np.asarray(pc.cluster_dbscan(eps_m, min_points))
    out = []
    for lab in np.unique(labels[labels >= 0]):
        sel = idx[labels == lab]
        out.append(Cluster(int(lab), points[sel], pixels[sel]))
    return out


def contact_frames(cluster: Cluster, fingertips: np.ndarray, radius_m: float) -> tuple[np.ndarray, float]:
    """(T,) bool: frames at which any fingertip (T, 5, 3, NaN missing) is within ``radius_m`` of
    the cluster's points, and the closest approach over the recording (m)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(cluster.points)
    T = fingertips.shape[0]
    flat = fingertips.reshape(-1, 3)
    ok = np.isfinite(flat).all(axis=1)
    dist = np.full(len(flat), np.inf)
    dist[ok] = tree.query(flat[ok])[0]
    per_frame = dist.reshape(T, -1).min(axis=1)
    return per_frame <= radius_m, float(per_frame.min())


def first_sustained(mask: np.ndarray, frames: int) -> int | None:
    """First index starting a run of at least ``frames`` True values, or None."""
    run = 0
    for t, m in enumerate(mask):
        run = run + 1 if m else 0
        if run >= frames:
            return t - frames + 1
    return None


def name_clusters(clusters: list[Cluster], prompts: list[str], fingertips: np.ndarray, *,
                  contact_radius_m: float = _SEG.contact_radius_m, place_radius_m: float = _SEG.place_radius_m,
                  hints: dict | None = None, merge_gap_m: float | None = None,
                  min_extent_m: float = _SEG.min_object_extent_m, min_object_points: int = _SEG.min_object_points,
                  dwell_frames: int = _SEG.dwell_frames) -> dict[str, dict]:
    """Which cluster each prompt names (see the module docstring). The first prompt: the object
    the fingertips first stay in contact with for ``dwell_frames`` frames (a hand passing over a
    distractor does not count); each later prompt: among the rest, the place the hand lingers
    over longest after that (the fingertips' centre horizontally within ``place_radius_m`` + half
    its size, and nearer to it than to the first object).
    A ``hints[prompt]["size_m"]`` range is preferred (a piece split off the object by stereo holes
    is smaller): clusters outside it are considered only when none inside it qualifies, and the
    info then carries ``size_hint_missed``. With ``merge_gap_m`` each cluster is judged joined with
    its pieces (``merge_fragments``): the size range, the speck thresholds (``min_extent_m``,
    ``min_object_points``: a toy that stereo split into three 90–260-point pieces is not three
    specks) and the contact or place test; once an object is named, all its pieces are taken.
    Returns prompt → info; raises SegmentationError naming the prompt that matches nothing."""
    hints = hints or {}
    if merge_gap_m is None:
        groups = [{i} for i in range(len(clusters))]
        judged = list(clusters)
    else:
        groups = [fragment_members(clusters, i, merge_gap_m) for i in range(len(clusters))]
        judged = [_joined(clusters, i, g) for i, g in enumerate(groups)]
    sizes = [c.extent_m for c in judged] if any("size_m" in h for h in hints.values()) else None
    chosen: dict[str, dict] = {}
    taken: set[int] = set()
    after = 0
    first_centroid = np.zeros(3)
    for k, prompt in enumerate(prompts):
        size = hints.get(prompt, {}).get("size_m")
        best = _best_cluster(judged, taken, k, fingertips, after, first_centroid, size, sizes, contact_radius_m,
                             place_radius_m, min_extent_m, min_object_points, dwell_frames)
        missed = best is None and size is not None
        if missed:
            best = _best_cluster(judged, taken, k, fingertips, after, first_centroid, None, sizes,
                                 contact_radius_m, place_radius_m, min_extent_m, min_object_points, dwell_frames)
        if best is None:
            raise SegmentationError(
                f"prompt {prompt!r} matches no object: none of the {len(clusters)} objects on the support surface "
                + ("is touched by the fingertips" if k == 0 else "is approached by the hand after the first contact"))
        i, t, _, closest = best
        taken |= groups[i]
        after = t + 5
        if k == 0:
            first_centroid = judged[i].centroid
        chosen[prompt] = {"cluster": i, "frame": t, "closest_m": closest, "extent_m": clusters[i].extent_m,
                          "centroid_world": clusters[i].centroid.tolist(), "points": int(len(clusters[i].points))}
        if sizes is not None:
            chosen[prompt]["extent_merged_m"] = sizes[i]
        if missed:
            chosen[prompt]["size_hint_missed"] = list(size)
    return chosen


def _best_cluster(clusters, taken, k, fingertips, after, first_centroid, size, sizes, contact_radius_m,
                  place_radius_m, min_extent_m, min_object_points, dwell_frames):
    """(cluster index, frame, score, closest m) of prompt number ``k``'s best candidate among the
    clusters not ``taken`` (with ``sizes[i]``, the extent a hint is checked on, within ``size``
    when given), or None."""
    best = None
    for i, c in enumerate(clusters):
        if i in taken or c.extent_m < min_extent_m or len(c.points) < min_object_points:
            continue  # specks: depth noise, pieces of the hand
        if size is not None and not (size[0] <= sizes[i] <= size[1]):
            continue
        if k == 0:
            touch, closest = contact_frames(c, fingertips, contact_radius_m)
            t = first_sustained(touch, dwell_frames)
            score = None if t is None else (t, closest)
        else:  # the place the hand goes after the first contact: it lingers above it, nearer
            # to it than to the first object (so a place beside that object does not win)
            tips = fingertips[after:]
            ok = np.isfinite(tips).all(axis=(1, 2))
            centre = np.full((len(tips), 2), np.nan)
            centre[ok] = tips[ok].mean(axis=1)[:, :2]
            d_c = np.linalg.norm(centre - c.centroid[:2], axis=1)
            d_o = np.linalg.norm(centre - first_centroid[:2], axis=1)
            with np.errstate(invalid="ignore"):
                near = (d_c <= place_radius_m + c.extent_m / 2) & (d_c < d_o)
            closest = float(np.nanmin(d_c)) if np.isfinite(d_c).any() else float("inf")
            t = first_sustained(near, dwell_frames)
            t = None if t is None else t + after
            score = None if t is None else (-int(near.sum()), closest)
        if score is not None and (best is None or score < best[2]):
            best = (i, t, score, closest)
    return best


def hand_points(landmarks: np.ndarray, spacing_m: float = 0.01) -> np.ndarray:
    """Points along the bones of a 21-landmark hand (Aria order), ~``spacing_m`` apart (for
    excluding the hand from the first frame's objects). NaN landmarks are skipped."""
    from aina_pipe.world.hand_topology import BONES

    pts = [landmarks[np.isfinite(landmarks).all(axis=1)]]
    for a, b in BONES:
        pa, pb = landmarks[a], landmarks[b]
        if np.isfinite(pa).all() and np.isfinite(pb).all():
            n = max(2, int(np.ceil(np.linalg.norm(pb - pa) / spacing_m)) + 1)
            pts.append(pa + np.linspace(0, 1, n)[:, None] * (pb - pa))
    return np.concatenate(pts)


def hand_pixel_mask(keypoints: np.ndarray, shape: tuple[int, int], thickness_px: int = 25) -> np.ndarray:
    """(H, W) bool: the image region of a 21-landmark hand from its 2D keypoints ((21, 2) px, NaN
    missing): the bones drawn ``thickness_px`` wide and a disc on the palm. For removing the
    hand from the first frame's depth when it is seen in a view but not (or badly) in 3D."""
    import cv2

    from aina_pipe.world.hand_topology import BONES

    m = np.zeros(shape, np.uint8)
    ok = np.isfinite(keypoints).all(axis=1)
    for a, b in BONES:
        if ok[a] and ok[b]:
            cv2.line(m, tuple(int(round(x)) for x in keypoints[a]), tuple(int(round(x)) for x in keypoints[b]), 1,
                     thickness_px)
    for i in np.flatnonzero(ok):
        cv2.circle(m, tuple(int(round(x)) for x in keypoints[i]), thickness_px // 2, 1, -1)
    if ok[20]:
        cv2.circle(m, tuple(int(round(x)) for x in keypoints[20]), int(1.5 * thickness_px), 1, -1)
    return m.astype(bool)


def _fill(mask: np.ndarray, close_px: int) -> np.ndarray:
    import cv2

    m = mask.astype(np.uint8)
    if close_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(m)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def fragment_members(clusters: list[Cluster], index: int, gap_m: float) -> set[int]:
    """The indices of the cluster ``index`` and of every cluster within ``gap_m`` of it
    (transitively): the pieces of one object that stereo holes split."""
    from scipy.spatial import cKDTree

    members = {index}
    grown = True
    while grown:
        grown = False
        pts = np.concatenate([clusters[i].points for i in members])
        tree = cKDTree(pts)
        for j, c in enumerate(clusters):
            if j not in members and np.isfinite(tree.query(c.points, distance_upper_bound=gap_m)[0]).any():
                members.add(j)
                grown = True
    return members


def lift_views(depths: list[np.ndarray], cameras: list[tuple[np.ndarray, np.ndarray]], *, stride: int = 1):
    """One frame's depth pixels of every view (depth m along the camera z, NaN invalid; cameras
    (K, T_world_cam)) as points (N, 3) in their common world frame, m, and pixels (N, 3) int
    (u, v, view): what the plane fit, the clusters and the masks read."""
    pts, pix = [], []
    for vi, (depth, (K, T)) in enumerate(zip(depths, cameras)):
        P, uv = depth_to_world(depth, K, T, stride=stride)
        pts.append(P)
        pix.append(np.c_[uv, np.full(len(uv), vi)])
    return np.concatenate(pts), np.concatenate(pix)


def object_masks(images: list[np.ndarray], points: np.ndarray, pixels: np.ndarray, clusters: list[Cluster],
                 picks: list[int], *, plane: tuple[np.ndarray, float], cameras: list[tuple[np.ndarray, np.ndarray]],
                 merge_gap_m: float, close_px: int, grow_px: int, grabcut_iters: int, min_height_m: float,
                 inner_floor_margin_m: float, extent_margin_m: float) -> tuple[list[Cluster], np.ndarray]:
    """The picked cluster of each prompt joined with its fragments, and their masks (V, K, H, W)
    bool in every view (:func:`prompt_masks` with the support plane and the cameras, so the
    inner-floor and extent rules run): the segment stage and the closed loop both end here."""
    objects = [merge_fragments(clusters, k, merge_gap_m) for k in picks]
    masks = prompt_masks(images, points, pixels, objects, background_gap_m=merge_gap_m, close_px=close_px,
                         grow_px=grow_px, grabcut_iters=grabcut_iters, plane=plane, min_height_m=min_height_m,
                         inner_floor_margin_m=inner_floor_margin_m, cameras=cameras, extent_margin_m=extent_margin_m)
    return objects, masks


def merge_fragments(clusters: list[Cluster], index: int, gap_m: float) -> Cluster:
    """The cluster ``index`` joined with its pieces (:func:`fragment_members`): one object that
    stereo holes split (e.g. a white box)."""
    return _joined(clusters, index, fragment_members(clusters, index, gap_m))


def _joined(clusters: list[Cluster], index: int, members: set[int]) -> Cluster:
    """The cluster ``index`` with the points of its ``members`` (its label kept)."""
    base = clusters[index]
    if len(members) == 1:
        return base
    ms = sorted(members)
    return Cluster(base.label, np.concatenate([clusters[i].points for i in ms]),
                   np.concatenate([clusters[i].pixels for i in ms]))


def prompt_masks(images: list[np.ndarray], points: np.ndarray, pixels: np.ndarray, objects: list[Cluster], *,
                 background_gap_m: float = _SEG.merge_gap_m, close_px: int = _SEG.close_px,
                 grow_px: int = _SEG.grow_px, grabcut_iters: int = _SEG.grabcut_iters, min_pixels: int = 10,
                 plane: tuple[np.ndarray, float] | None = None, min_height_m: float = _SEG.min_height_m,
                 inner_floor_margin_m: float = _SEG.inner_floor_margin_m,
                 cameras: list[tuple[np.ndarray, np.ndarray]] | None = None,
                 extent_margin_m: float = _SEG.extent_margin_m) -> np.ndarray:
    """Masks (V, K, H, W) bool of ``objects`` (K clusters, pixels (n, 3) u, v, view) in each
    view's ``images``. ``points`` (M, 3) / ``pixels`` (M, 3) are every pixel with depth: those
    farther than ``background_gap_m`` from an object's points — other objects, the floor beyond
    the table — and, given the support ``plane`` (normal, d: n·p + d = height), those less than
    ``min_height_m`` above it (the table around the object's base, its shadow) are its
    background, so GrabCut cannot grow the mask onto them (a mask pixel there would lift to a
    point off the object), except those more than ``inner_floor_margin_m`` inside the object's
    footprint (the convex hull of its points' x, y): the table there is hidden by the object, so
    what is seen at table height is the object's own floor. Given each view's camera (K,
    T_frame_cam), a pixel whose ray misses the object's extent (:func:`object_extent_mask`) is
    background too, depth or not: GrabCut cannot spread the mask over depthless pixels beyond the
    object. An object seen by fewer than ``min_pixels`` pixels in a view has an empty mask there."""
    from scipy.spatial import cKDTree

    H, W = images[0].shape[:2]
    masks = np.zeros((len(images), len(objects), H, W), bool)
    on_plane = (points @ np.asarray(plane[0]) + float(plane[1]) < min_height_m) if plane is not None \
        else np.zeros(len(points), bool)
    for k, obj in enumerate(objects):
        not_object = ~np.isfinite(cKDTree(obj.points).query(points, distance_upper_bound=background_gap_m)[0]) | on_plane
        # at table height yet within the object's footprint: its inner floor (a bowl's), not the table
        low = np.flatnonzero(on_plane)
        not_object[low[inside_footprint(points[low, :2], obj.points[:, :2], inner_floor_margin_m)]] = False
        for vi, image in enumerate(images):
            mine = obj.pixels[:, 2] == vi
            if mine.sum() < min_pixels:
                continue
            background = np.zeros((H, W), bool)
            if cameras is not None and plane is not None:
                background = ~object_extent_mask(obj.points, plane, *cameras[vi], (H, W), extent_margin_m)
            sel = not_object & (pixels[:, 2] == vi)
            background[pixels[sel, 1], pixels[sel, 0]] = True
            own = np.zeros((H, W), bool)
            own[obj.pixels[mine, 1], obj.pixels[mine, 0]] = True
            part = Cluster(obj.label, obj.points[mine], obj.pixels[mine, :2])
            masks[vi, k] = cluster_mask(part, image, background & ~own, close_px=close_px, grow_px=grow_px,
                                        grabcut_iters=grabcut_iters)
    return masks


def object_extent_mask(points: np.ndarray, plane: tuple[np.ndarray, float], K: np.ndarray, T_frame_cam: np.ndarray,
                       shape: tuple[int, int], margin_m: float) -> np.ndarray:
    """(H, W) bool: the pixels whose rays can meet an object standing on the support plane: the
    image of the prism over its footprint (the convex hull of its ``points``' x, y, grown by
    ``margin_m``) from ``margin_m`` below the plane to ``margin_m`` above its highest point.
    ``points`` (n, 3) and ``T_frame_cam`` (camera -> frame, OpenCV axes) in the same frame (m);
    every pixel when the prism reaches behind the camera or its footprint is degenerate."""
    import cv2
    from scipy.spatial import ConvexHull, QhullError

    n, d = np.asarray(plane[0], float), float(plane[1])
    try:
        ring = points[ConvexHull(points[:, :2]).vertices]
    except (QhullError, ValueError):
        return np.ones(shape, bool)
    out = ring[:, :2] - ring[:, :2].mean(axis=0)
    xy = ring[:, :2] + margin_m * out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-9)
    base = np.c_[xy, -(d + xy @ n[:2]) / n[2]]                   # on the plane below each hull vertex
    top = float((points @ n + d).max()) + margin_m
    prism = np.concatenate([base - margin_m * n, base + top * n])
    R, t = T_frame_cam[:3, :3], T_frame_cam[:3, 3]
    cam = (prism - t) @ R                                        # frame -> camera
    if not np.all(cam[:, 2] > 0.02):
        return np.ones(shape, bool)
    uv = (cam @ K.T)[:, :2] / cam[:, 2:3]
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, cv2.convexHull(np.round(uv).astype(np.int32)), 1)
    return mask.astype(bool)


def inside_footprint(xy: np.ndarray, footprint_xy: np.ndarray, margin_m: float) -> np.ndarray:
    """(n,) bool: ``xy`` (n, 2) lies at least ``margin_m`` inside the convex hull of
    ``footprint_xy`` (m, 2) (metres, world x, y; none when the hull is degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    if len(xy) == 0 or len(footprint_xy) < 3:
        return np.zeros(len(xy), bool)
    try:
        eq = ConvexHull(footprint_xy).equations  # unit outward normals n, offsets c: n·x + c <= 0 inside
    except QhullError:
        return np.zeros(len(xy), bool)
    return (xy @ eq[:, :2].T + eq[:, 2]).max(axis=1) <= -margin_m


def cluster_mask(cluster: Cluster, image: np.ndarray, background: np.ndarray, *,
                 close_px: int = _SEG.close_px, grow_px: int = _SEG.grow_px,
                 grabcut_iters: int = _SEG.grabcut_iters) -> np.ndarray:
    """(H, W) bool mask of a cluster: its pixels (closed, holes filled) grown by GrabCut over the
    image to the parts stereo left without depth (e.g. a face only one camera sees well), and
    trimmed by it at their rim (depth spread onto the background by block matching).
    ``background``: (H, W) bool pixels known not to be the object (the support plane, other
    objects). GrabCut may only add pixels within ``grow_px`` of the cluster's pixels."""
    import cv2

    H, W = image.shape[:2]
    seed = np.zeros((H, W), bool)
    seed[cluster.pixels[:, 1], cluster.pixels[:, 0]] = True
    core = _fill(seed, close_px)
    if grabcut_iters <= 0:
        return core
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow_px + 1, 2 * grow_px + 1))
    near = cv2.dilate(core.astype(np.uint8), k).astype(bool)
    ys, xs = np.nonzero(near)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    gc = np.full((y1 - y0, x1 - x0), cv2.GC_BGD, np.uint8)
    roi_near, roi_core = near[y0:y1, x0:x1], core[y0:y1, x0:x1]
    gc[roi_near] = cv2.GC_PR_BGD
    gc[roi_near & ~background[y0:y1, x0:x1]] = cv2.GC_PR_FGD
    gc[cv2.erode(roi_core.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)] = cv2.GC_FGD
    gc[background[y0:y1, x0:x1] & ~roi_core] = cv2.GC_BGD
    if not ((gc == cv2.GC_FGD).any() and ((gc == cv2.GC_BGD) | (gc == cv2.GC_PR_BGD)).any()):
        return core  # nothing certain to grow from, or nothing to tell the object from
    img = image[y0:y1, x0:x1]
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else np.ascontiguousarray(img)
    cv2.setRNGSeed(0)  # GrabCut's k-means draws from OpenCV's global RNG: the same mask on every call
    cv2.grabCut(img, gc, None, np.zeros((1, 65)), np.zeros((1, 65)), grabcut_iters, cv2.GC_INIT_WITH_MASK)
    out = np.zeros((H, W), bool)
    out[y0:y1, x0:x1] = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
    # only the core's interior is certain: its 2 px rim is GrabCut's to decide, since stereo's block
    # matching spreads an object's depth a few pixels onto the background beside it
    return _fill(out, close_px)
