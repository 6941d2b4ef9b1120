"""Aligning an in-the-wild demo (Aria world frame) to the in-scene demo (robot base frame), as
AINA does: a rotation about gravity from the initial hand poses, a translation from the initial
object centroids.

Both frames are gravity-aligned with z up (Aria's world; the robot base), so only the yaw about
z and a 3D offset separate them.  The rotation is applied about a vertical axis through the
in-the-wild object centroid ``c_w`` and followed by the translation, so the aligned centroid lands
exactly on the in-scene centroid ``c_s``::

    p_base = R_z (p_world - c_w) + c_s

(AINA's code rotates about the world origin and then translates by the un-rotated centroid
difference, which moves the aligned centroid away from ``c_s`` by ``(I - R_z) c_w`` — metres when
the Aria world origin is metres away from the object.)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from aina_pipe.geometry.rotations import rot_z


def kabsch_rotation(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, float]:
    """The rotation R minimising sum ||R (a_i - mean a) - (b_i - mean b)||² over matched points
    A, B (M, 3), and the RMS residual of that fit (m)."""
    from scipy.spatial.transform import Rotation

    a = A - A.mean(axis=0)
    b = B - B.mean(axis=0)
    rot, _ = Rotation.align_vectors(b, a)
    R = rot.as_matrix()
    return R, float(np.sqrt(np.mean(np.sum((a @ R.T - b) ** 2, axis=1))))


def yaw_of(R: np.ndarray) -> float:
    """The angle (rad) of the rotation about z closest to R (Frobenius): atan2(R10 - R01, R00 + R11)."""
    return float(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))


def yaw_about_pivot(yaw: float, pivot: np.ndarray, target: np.ndarray) -> np.ndarray:
    """4x4 T with T p = R_z(yaw) (p - pivot) + target."""
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw)
    T[:3, 3] = np.asarray(target, float) - T[:3, :3] @ np.asarray(pivot, float)
    return T


def apply_transform(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Points (..., 3) mapped by the 4x4 T (NaN stays NaN)."""
    P = np.asarray(P, dtype=np.float64)
    return P @ T[:3, :3].T + T[:3, 3]


def object_centroid(points: np.ndarray, visible: np.ndarray, frames: int) -> tuple[np.ndarray, list[int]]:
    """Mean over the first ``frames`` frames that see any point of the per-frame
    centroids of the visible points (T, N, 3) / (T, N). Returns the centroid and the frames used."""
    used, cents = [], []
    for t in range(points.shape[0]):
        ok = visible[t] & np.isfinite(points[t]).all(axis=1)
        if ok.any():
            cents.append(points[t][ok].mean(axis=0))
            used.append(t)
            if len(used) == frames:
                break
    if not used:
        raise ValueError("no frame sees any object point")
    return np.mean(cents, axis=0), used


def first_hand_frame(keypoints: np.ndarray, required: np.ndarray) -> int:
    """The first frame where every ``required`` keypoint index (of (T, K, 3)) is finite, else -1."""
    ok = np.isfinite(keypoints[:, required]).all(axis=(1, 2))
    idx = np.flatnonzero(ok)
    return int(idx[0]) if idx.size else -1


def refine_yaw_on_objects(wild_points: np.ndarray, scene_points: np.ndarray, yaw0: float, *,
                         search_deg: float = 60.0, step_deg: float = 1.0) -> tuple[float, float]:
    """The yaw within ``yaw0 ± search_deg`` that best overlays the in-the-wild object cloud on the
    in-scene one, both centred on their centroids (M, 3) / (K, 3): the symmetric mean
    nearest-neighbour distance is minimised on a ``step_deg`` grid, then refined to 0.1°.
    Returns (yaw, its mean distance in m)."""
    from scipy.spatial import cKDTree

    a = wild_points - wild_points.mean(axis=0)
    b = scene_points - scene_points.mean(axis=0)
    tree_b = cKDTree(b)

    def cost(yaw):
        r = a @ rot_z(yaw).T
        return 0.5 * (tree_b.query(r)[0].mean() + cKDTree(r).query(b)[0].mean())

    grid = yaw0 + np.radians(np.arange(-search_deg, search_deg + 1e-9, step_deg))
    best = float(grid[int(np.argmin([cost(y) for y in grid]))])
    fine = best + np.radians(np.arange(-step_deg, step_deg + 1e-9, 0.1))
    costs = [cost(y) for y in fine]
    k = int(np.argmin(costs))
    return float(fine[k]), float(costs[k])


def upward_surface(points: np.ndarray, *, min_cos: float = 0.85, neighbours: int = 20,
                   min_points: int = 30) -> np.ndarray:
    """The points of a cloud (M, 3) on upward-facing surfaces (normal within acos(``min_cos``) of
    +z; open3d normals from ``neighbours`` nearest points), or the whole cloud when fewer than
    ``min_points`` qualify. Views from different sides share the top faces of an object on a
    table, not its side faces."""
    import open3d as o3d

    if len(points) < max(min_points, neighbours):
        return points
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(neighbours))
    up = np.abs(np.asarray(pc.normals)[:, 2]) >= min_cos
    return points[up] if up.sum() >= min_points else points


def register_yaw_xy(wild_points: np.ndarray, scene_points: np.ndarray, yaw0: float, *,
                    search_deg: float = 60.0, step_deg: float = 2.0, trim: float = 0.7,
                    iterations: int = 30, fit_yaw: bool = True) -> tuple[float, np.ndarray, float, float]:
    """Yaw and horizontal offset that best overlay a partial object cloud on another view of it.

    ``wild_points`` (M, 3) and ``scene_points`` (K, 3) are first-frame object clouds, each seen
    from its own side, so their centroids are biased towards the seen faces (cm). The wild cloud
    is centred on its centroid, rotated by a yaw on a ``step_deg`` grid within ``yaw0 ±
    search_deg`` and put on the scene centroid; for each yaw a trimmed ICP in x, y (heights stay:
    both clouds stand on a support plane) moves it by δ (only the ``trim`` closest pairs count, so
    the faces one view sees and the other does not are ignored). The best yaw is then refined
    together with δ by trimmed 2D Kabsch steps. The cost is the symmetric trimmed mean
    nearest-neighbour distance. ``fit_yaw=False`` keeps ``yaw0`` and fits δ only (a round object
    says nothing about the yaw). The contrast reported is the grid's in the untrimmed cost,
    (median - min) / min: how sharply the shapes pick a yaw (a box top seen whole ~0.7; partial
    clouds of the drawer or the bowl 0.06–0.19 alike, so it cannot tell round from square).

    Returns (yaw rad, δ (3,) with δz = 0 in m, cost m, contrast): p_scene ≈ R_z(yaw) (p - c_w) +
    c_s + δ.
    """
    from scipy.spatial import cKDTree

    if not 0.0 < trim <= 1.0:
        raise ValueError(f"trim must be in (0, 1], got {trim}")
    a = wild_points - wild_points.mean(axis=0)
    b = scene_points - scene_points.mean(axis=0)
    tree_b = cKDTree(b)

    def kth(d):
        """The trim-quantile distance: pairs at or below it count."""
        k = min(len(d), max(3, int(round(trim * len(d)))))
        return np.partition(d, k - 1)[k - 1]

    def trimmed_mean(d):
        return d[d <= kth(d)].mean()

    def distances(r):
        """Nearest-neighbour distances both ways between ``r`` and the scene cloud."""
        return tree_b.query(r)[0], cKDTree(r).query(b)[0]

    def cost(r):
        d_rb, d_br = distances(r)
        return 0.5 * (trimmed_mean(d_rb) + trimmed_mean(d_br))

    def shift(r):
        """Trimmed ICP in x, y from δ = 0: the offset δ (3,) that moves ``r`` onto the scene cloud."""
        delta = np.zeros(3)
        for _ in range(iterations):
            d, idx = tree_b.query(r + delta)
            keep = d <= kth(d)
            step = (b[idx[keep]] - (r[keep] + delta)).mean(axis=0)
            step[2] = 0.0
            delta += step
            if np.linalg.norm(step) < 1e-4:
                break
        return delta

    if not fit_yaw:
        delta = shift(a @ rot_z(yaw0).T)
        return float(yaw0), delta, float(cost(a @ rot_z(yaw0).T + delta)), float("nan")
    best, full = (np.inf, yaw0, np.zeros(3)), []
    for yaw in yaw0 + np.radians(np.arange(-search_deg, search_deg + 1e-9, step_deg)):
        r = a @ rot_z(yaw).T
        delta = shift(r)
        d_rb, d_br = distances(r + delta)
        c = 0.5 * (trimmed_mean(d_rb) + trimmed_mean(d_br))
        full.append(0.5 * (d_rb.mean() + d_br.mean()))  # untrimmed: a rotated box's corners count
        if c < best[0]:
            best = (c, float(yaw), delta)
    contrast = float((np.median(full) - min(full)) / max(min(full), 1e-9))
    _, yaw, delta = best
    for _ in range(iterations):  # joint refinement: yaw and δ by trimmed 2D Kabsch about the cloud's centre
        r = a @ rot_z(yaw).T + delta
        d, idx = tree_b.query(r)
        keep = d <= kth(d)
        p, q = r[keep, :2], b[idx[keep], :2]
        pc, qc = p.mean(axis=0), q.mean(axis=0)
        u, v = p - pc, q - qc
        dyaw = float(np.arctan2(np.sum(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]), np.sum(u * v)))
        # rotate about pc, then move pc onto qc: new δ follows from R(dyaw)(R(yaw)a + δ - pc) + qc
        R2 = rot_z(dyaw)[:2, :2]
        yaw += dyaw
        delta[:2] = R2 @ (delta[:2] - pc) + qc
        if abs(dyaw) < 1e-5 and np.linalg.norm(qc - pc) < 1e-4:
            break
    return float(yaw), delta, float(cost(a @ rot_z(yaw).T + delta)), contrast


class ObjectHull:
    """The visual hull of an object standing on a support plane: the convex hull of its cloud's
    horizontal footprint, extruded from the plane up to the cloud's top (the ``top_quantile`` of
    its heights above the plane).

    ``points`` (K, 3): x, y in the demo's frame and z = height above its support plane (m). Built
    from the in-scene demo (two fixed RGB-D cameras measure the object's top and the sides they
    face), it is the model a partial in-the-wild cloud is registered onto: each in-the-wild point
    should lie on one of its faces, wherever the glasses happened to see the object. Convex, so a
    concave footprint is filled in, so the cloud is cleaned first: points within ``min_height_m``
    of the plane (a mask's edge on the table) and specks (DBSCAN clusters under ``speck_ratio`` of
    the largest, eps 5 median point spacings, at least 2 cm: a few stray pixels metres away would
    stretch the hull) are left out. Distances come from a 2D signed distance field of the footprint
    on a ``resolution_m`` grid reaching ``margin_m`` beyond it.
    """

    def __init__(self, points: np.ndarray, *, top_quantile: float = 0.95, resolution_m: float = 0.0025,
                 margin_m: float = 0.3, min_height_m: float = 0.01, speck_ratio: float = 0.1):
        import cv2
        from scipy import ndimage
        from scipy.spatial import ConvexHull

        points = np.asarray(points, float)
        points = _without_specks(points[points[:, 2] > min_height_m], speck_ratio)
        if len(points) < 10:
            raise ValueError(f"an object hull needs at least 10 points above its table, got {len(points)}")
        xy = points[:, :2]
        self.top_m = float(np.quantile(points[:, 2], top_quantile))
        self.footprint = xy[ConvexHull(xy).vertices]  # (P, 2), counter-clockwise
        self.origin = xy.min(axis=0) - margin_m
        self.resolution_m = resolution_m
        shape = np.ceil((xy.max(axis=0) + margin_m - self.origin) / resolution_m).astype(int) + 1
        inside = np.zeros((shape[1], shape[0]), np.uint8)
        corners = np.round((self.footprint - self.origin) / resolution_m).astype(np.int32)
        cv2.fillPoly(inside, [corners.reshape(-1, 1, 2)], 1)
        inside = inside.astype(bool)
        # signed distance to the footprint's outline: negative inside (m)
        self.sdf = (ndimage.distance_transform_edt(~inside) - ndimage.distance_transform_edt(inside)) * resolution_m

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance (m) of points (..., 3) (z = height above the plane) to the hull's side
        and top faces."""
        from scipy import ndimage

        points = np.asarray(points, float)
        uv = (points[..., :2] - self.origin) / self.resolution_m
        sd = ndimage.map_coordinates(self.sdf, [uv[..., 1].ravel(), uv[..., 0].ravel()], order=1,
                                     mode="nearest").reshape(points.shape[:-1])
        above = points[..., 2] - self.top_m
        inner = np.where(above > 0, above, np.minimum(-sd, -above))  # inside the footprint: top or a side
        return np.where(sd < 0, inner, np.hypot(sd, np.maximum(above, 0.0)))


def _without_specks(points: np.ndarray, ratio: float) -> np.ndarray:
    """``points`` (M, 3) without the DBSCAN clusters (and noise) smaller than ``ratio`` of the largest."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    if len(points) < 20:
        return points
    spacing = float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(cloud.cluster_dbscan(eps=max(0.02, 5.0 * spacing), min_points=3))
    if not (labels >= 0).any():
        return points
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    return points[np.isin(labels, ids[counts >= ratio * counts.max()])]


def register_on_hull(wild_points: np.ndarray, hull: ObjectHull, wild_pivot: np.ndarray, scene_pivot: np.ndarray,
                     yaw0: float, *, search_deg: float = 60.0, step_deg: float = 3.0,
                     offset_range_m: float | None = None, offset_step_m: float = 0.015, cap_m: float = 0.02,
                     starts: int = 5, grid_points: int = 400, fit_yaw: bool = True,
                     press: tuple[np.ndarray, np.ndarray] | None = None, press_weight: float = 0.0,
                     press_cap_m: float = 0.03) -> tuple[float, np.ndarray, float, float]:
    """Yaw and horizontal offset that put a partial object cloud onto the faces of the in-scene
    object's hull.

    ``wild_points`` (M, 3): x, y in the Aria world and z = height above the demo's support plane
    (m). A candidate maps p -> R_z(yaw) (p - ``wild_pivot``) + ``scene_pivot`` + δ in x, y (heights
    kept). The cost is the mean distance of the points to the hull's faces, each capped at
    ``cap_m`` (handles, noise and what the hull lacks cost at most that; a hard trim instead would
    let a whole face of the cloud be dropped: a box's near face fits its far one once the top strip
    seen with it is trimmed away). It is evaluated on a grid (yaw within
    ``yaw0 ± search_deg`` at ``step_deg``; δ within ±``offset_range_m`` at ``offset_step_m``, by
    default half the footprint's largest extent + 5 cm: two views from opposite sides put the
    centroids up to that far apart; at most ``grid_points`` of the cloud), then refined by
    Nelder–Mead on the whole cloud from the ``starts`` best grid cells. Unlike overlaying two clouds, a
    cloud that saw only part of the object (the glasses' stereo finds no texture on a white top)
    is not pulled towards the middle of the other: its front face must lie on the hull's front
    face. ``fit_yaw=False`` keeps ``yaw0`` and fits δ only (a round object fixes no yaw).

    ``press`` = (the demo's press point, in ``wild_points``' frame and heights; the in-scene demo's,
    in the in-scene frame), both (3,): what the shape leaves free is decided by the press landing
    where the in-scene one does. A partial cloud of a box seen along its long side can slide along
    it at no cost (the toaster seen by the glasses: the fit's cost varies by 0.3 mm over ±3 cm
    there), which moves a 4 cm lever's press off the lever. The objective gains ``press_weight`` ×
    the horizontal distance between the placed press and the in-scene one, capped at
    ``press_cap_m`` (a press elsewhere pulls no further): 0.1 makes a 1 cm press offset cost 1 mm
    of face distance, which decides a flat direction and hardly moves one the shape fixes.

    Returns (yaw rad, δ (3,) with δz = 0 in m, cost m, contrast): the cost is the faces' alone; the
    contrast is (median - min) / min of the best face cost per yaw (nan without a yaw search): how
    sharply the shape picks a yaw.
    """
    from scipy.optimize import minimize

    if cap_m <= 0.0:
        raise ValueError(f"cap_m must be > 0, got {cap_m}")
    if press_weight < 0.0:
        raise ValueError(f"press_weight must be >= 0, got {press_weight}")
    a = np.asarray(wild_points, float).copy()
    a[:, :2] -= np.asarray(wild_pivot, float)[:2]

    def placed(yaw, delta, a=a):
        """The cloud ``a`` at yaw, offset by ``delta`` (..., 2): (..., M, 3)."""
        c, s = np.cos(yaw), np.sin(yaw)
        xy = a[:, :2] @ np.array([[c, s], [-s, c]]) + np.asarray(scene_pivot, float)[:2]
        xy = xy + np.asarray(delta, float)[..., None, :]
        return np.concatenate([xy, np.broadcast_to(a[:, 2:], xy.shape[:-1] + (1,))], axis=-1)

    def capped_cost(d):
        return np.minimum(d, cap_m).mean(axis=-1)

    if offset_range_m is None:
        offset_range_m = 0.5 * float(np.ptp(hull.footprint, axis=0).max()) + 0.05
    steps = np.arange(-offset_range_m, offset_range_m + 1e-9, offset_step_m)
    grid = np.stack(np.meshgrid(steps, steps, indexing="ij"), axis=-1).reshape(-1, 2)
    yaws = yaw0 + np.radians(np.arange(-search_deg, search_deg + 1e-9, step_deg)) if fit_yaw else np.array([yaw0])
    coarse = a[np.linspace(0, len(a) - 1, min(len(a), grid_points)).astype(int)]
    costs = np.stack([capped_cost(hull.distance(placed(y, grid, coarse))) for y in yaws])  # (yaws, offsets)
    best_cells = np.argsort(costs, axis=None)[:starts]

    def objective(x):
        yaw, delta = (x[0], x[1:]) if fit_yaw else (yaw0, x)
        return float(capped_cost(hull.distance(placed(yaw, delta))))

    results = []
    for cell in best_cells:
        i, j = np.unravel_index(cell, costs.shape)
        x0 = np.r_[yaws[i], grid[j]] if fit_yaw else grid[j]
        results.append(minimize(objective, x0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6}))
    best = min(results, key=lambda r: r.fun)
    yaw, delta = (float(best.x[0]), best.x[1:]) if fit_yaw else (float(yaw0), best.x)
    cost = float(best.fun)
    if press is not None and press_weight > 0.0:
        delta = _offset_with_press(lambda d: objective(np.r_[yaw, d] if fit_yaw else d), placed, yaw, delta, press,
                                   press_weight, press_cap_m, wild_pivot)
        cost = objective(np.r_[yaw, delta] if fit_yaw else delta)
    per_yaw = costs.min(axis=1)
    contrast = float((np.median(per_yaw) - per_yaw.min()) / max(per_yaw.min(), 1e-9)) if fit_yaw else float("nan")
    return yaw, np.array([delta[0], delta[1], 0.0]), cost, contrast


def _offset_with_press(face_cost, placed, yaw: float, delta: np.ndarray, press, weight: float, cap_m: float,
                       wild_pivot) -> np.ndarray:
    """The offset (2,) near ``delta`` minimising ``face_cost(offset)`` + ``weight`` × the capped
    horizontal distance of the placed wild press from the in-scene one, at the fitted ``yaw`` (the
    shape picks the yaw; the press only decides the slide the faces leave free). Nelder–Mead from
    ``delta`` and from the offset that puts the press exactly on the in-scene one."""
    from scipy.optimize import minimize

    p = np.asarray(press[0], float).copy()[None]
    p[:, :2] -= np.asarray(wild_pivot, float)[:2]
    target = np.asarray(press[1], float)[:2]

    def total(d):
        miss = float(np.linalg.norm(placed(yaw, d, p)[0, :2] - target))
        return face_cost(d) + weight * min(miss, cap_m)

    snap = target - placed(yaw, np.zeros(2), p)[0, :2]
    runs = [minimize(total, x0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-7})
            for x0 in (np.asarray(delta, float), snap)]
    return min(runs, key=lambda r: r.fun).x


@dataclass
class Alignment:
    """T_base_world (4x4) and how it was found."""
    T_base_world: np.ndarray
    yaw: float                  # rad, rotation about gravity world -> base
    kabsch_rms_m: float         # residual of the full 3D Kabsch fit of the hand keypoints
    yaw_rms_m: float            # residual after keeping only the yaw
    tilt_discarded_rad: float   # angle between the full Kabsch rotation and its yaw part
    wild_centroid: np.ndarray   # c_w, world (the pivot)
    scene_centroid: np.ndarray  # c_s, robot base
    wild_hand_frame: int
    scene_hand_frame: int
    keypoints: list[int]
    hand_yaw: float = 0.0       # rad, the yaw of the hand fit alone (before any object refinement)
    object_fit_m: float = float("nan")  # cloud distance after the object refinement (see object_fit)
    object_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(3))  # δ added to c_s ("yaw_xy")
    yaw_contrast: float = float("nan")  # how sharply the object fit picked its yaw ("yaw_xy", "hull")
    hull: "ObjectHull | None" = None     # the in-scene object's hull the wild cloud was registered onto ("hull")
    press_offset_m: float = float("nan")  # horizontal distance of the aligned press from the in-scene one (press given)


def alignment_doubts(a: Alignment, *, min_yaw_contrast: float, max_object_fit_m: float,
                     max_press_offset_m: float = float("inf")) -> list[str]:
    """Why the object fit of an alignment should not be trusted (empty: no doubt).

    A yaw the shape barely picks (``yaw_contrast`` under ``min_yaw_contrast``: the best yaw's cost
    hardly below the median yaw's) or a cloud that stays far from the in-scene object after the
    fit (``object_fit_m`` over ``max_object_fit_m``, m) is a guess: on the simulated drawer, a
    cloud put 4.7 cm off in height (its table read at the frame's origin) gave contrast 0.025 and
    17.5 mm, the 49 right fits 0.20-3.7 and 2-10 mm (the toaster's 50: at least 0.37, at most 9.7 mm).
    An aligned press more than ``max_press_offset_m`` (m, horizontal) from the in-scene demo's
    presses somewhere else on the object (a misplaced fit, or a demo that pressed elsewhere).
    Checks that did not run (no object fit, no yaw search, no press) raise no doubt.
    """
    doubts = []
    if np.isfinite(a.yaw_contrast) and a.yaw_contrast < min_yaw_contrast:
        doubts.append(f"yaw contrast {a.yaw_contrast:.3f} < {min_yaw_contrast:g}: the object's shape barely picks the yaw")
    if np.isfinite(a.object_fit_m) and a.object_fit_m > max_object_fit_m:
        doubts.append(f"object fit {a.object_fit_m * 1000:.1f} mm > {max_object_fit_m * 1000:.1f} mm: "
                      "the cloud does not lie on the in-scene object")
    if np.isfinite(a.press_offset_m) and a.press_offset_m > max_press_offset_m:
        doubts.append(f"press {a.press_offset_m * 100:.1f} cm > {max_press_offset_m * 100:.1f} cm from the in-scene "
                      "demo's: it presses elsewhere on the object")
    return doubts


def align_wild_to_scene(wild_points, wild_visible, wild_hand, scene_points, scene_visible, scene_hand, *,
                        keypoints=None, required=(0, 1, 2, 3, 4), centroid_frames: int = 3,
                        refine_search_deg: float = 0.0, object_fit: str = "yaw", wild_fit=None, scene_fit=None,
                        fit_yaw: bool = True, wild_plane_height: float | None = None,
                        scene_plane_height: float | None = None, scene_hull_points=None, press=None,
                        press_weight: float = 0.0) -> Alignment:
    """AINA's alignment of one in-the-wild demo to the in-scene demo.

    Object points (T, N, 3) with visibility (T, N) and hand keypoints (T, K, 3) (NaN = not
    tracked; K = 21 Aria landmarks, fingertips first) of both demos.  Each demo's hand frame is
    its first frame where the ``required`` keypoints (default the 5 fingertips) are known; the
    Kabsch fit uses every keypoint of ``keypoints`` (default all K) known in both hand frames.
    ``refine_search_deg`` > 0 (not in AINA): then the yaw is refined within that range around the
    hand's yaw by overlaying the first-frame object clouds: ``object_fit="yaw"`` overlays them
    centred on their centroids (:func:`refine_yaw_on_objects`); ``"yaw_xy"`` also fits the
    horizontal offset, so the centroids' view bias does not enter (:func:`register_yaw_xy`;
    ``fit_yaw=False``: the offset only, the hand's yaw kept — for a round object);
    ``"yaw_then_xy"`` takes the yaw of ``"yaw"`` and then fits the offset at that yaw; ``"hull"``
    registers the wild cloud in yaw and offset onto the faces of the in-scene object's hull
    (:func:`register_on_hull`; needs ``wild_plane_height`` / ``scene_plane_height``, the support
    planes' z in each demo's frame, m; the hull is built from ``scene_hull_points`` (K, 3), e.g. the
    in-scene object's every measured pixel at the first frame, else from its tracked points there).
    ``wild_fit`` / ``scene_fit`` (N,) bool choose the object points the centroids and the object
    fit use (default all): the anchor prompt's, when the demos place several objects differently.
    ``press`` = (the wild demo's press point (3,), world; the in-scene demo's (3,), base) or None:
    the ``"hull"`` fit weighs the press's landing by ``press_weight`` (:func:`register_on_hull`),
    and ``press_offset_m`` reports how far from the in-scene press the aligned one lands.
    """
    if object_fit not in ("yaw", "yaw_xy", "yaw_then_xy", "hull"):
        raise ValueError(f"object_fit must be 'yaw', 'yaw_xy', 'yaw_then_xy' or 'hull', got {object_fit!r}")
    K = wild_hand.shape[1]
    cand = np.arange(K) if keypoints is None else np.asarray(keypoints, int)
    req = np.asarray(required, int)
    hw = first_hand_frame(wild_hand, req)
    hs = first_hand_frame(scene_hand, req)
    if hw < 0:
        raise ValueError(f"the hand is never tracked with keypoints {req.tolist()} known")
    if hs < 0:
        raise ValueError(f"the in-scene demo's hand is never triangulated with keypoints {req.tolist()} known")
    kp = cand[np.isfinite(wild_hand[hw, cand]).all(axis=1) & np.isfinite(scene_hand[hs, cand]).all(axis=1)]
    if kp.size < 3:
        raise ValueError("the Kabsch fit needs at least 3 keypoints known in both demos")
    R, rms = kabsch_rotation(wild_hand[hw, kp], scene_hand[hs, kp])
    yaw = yaw_of(R)
    Rz = rot_z(yaw)
    a = wild_hand[hw, kp] - wild_hand[hw, kp].mean(axis=0)
    b = scene_hand[hs, kp] - scene_hand[hs, kp].mean(axis=0)
    yaw_rms = float(np.sqrt(np.mean(np.sum((a @ Rz.T - b) ** 2, axis=1))))
    tilt = float(np.arccos(np.clip((np.trace(Rz.T @ R) - 1.0) / 2.0, -1.0, 1.0)))
    if wild_fit is not None:
        wild_points, wild_visible = wild_points[:, wild_fit], wild_visible[:, wild_fit]
    if scene_fit is not None:
        scene_points, scene_visible = scene_points[:, scene_fit], scene_visible[:, scene_fit]
    c_w, fw = object_centroid(wild_points, wild_visible, centroid_frames)
    c_s, fs = object_centroid(scene_points, scene_visible, centroid_frames)
    hand_yaw, fit, offset, contrast, hull = yaw, float("nan"), np.zeros(3), float("nan"), None
    if refine_search_deg > 0:
        cloud = lambda P, V, t: P[t][V[t] & np.isfinite(P[t]).all(axis=1)]  # noqa: E731
        A, B = cloud(wild_points, wild_visible, fw[0]), cloud(scene_points, scene_visible, fs[0])
        if object_fit == "yaw":
            yaw, fit = refine_yaw_on_objects(A, B, yaw, search_deg=refine_search_deg)
        elif object_fit == "hull":
            if wild_plane_height is None or scene_plane_height is None:
                raise ValueError("object_fit='hull' needs both demos' support-plane heights")
            hull = ObjectHull((B if scene_hull_points is None else np.asarray(scene_hull_points, float))
                              - [0.0, 0.0, scene_plane_height])
            yaw, offset, fit, contrast = register_on_hull(A - [0.0, 0.0, wild_plane_height], hull, c_w, c_s, yaw,
                                                          search_deg=refine_search_deg, fit_yaw=fit_yaw,
                                                          press=press, press_weight=press_weight)
        else:
            if object_fit == "yaw_then_xy" and fit_yaw:
                yaw, _ = refine_yaw_on_objects(A, B, yaw, search_deg=refine_search_deg)
            A, B = upward_surface(A), upward_surface(B)
            yaw, delta, fit, contrast = register_yaw_xy(A, B, yaw, search_deg=refine_search_deg,
                                                        fit_yaw=fit_yaw and object_fit == "yaw_xy")
            # B ~ R(p - mean A) + mean B + delta = R(p - c_w) + target, heights kept from the centroids
            target = B.mean(axis=0) + delta + rot_z(yaw) @ (c_w - A.mean(axis=0))
            offset = np.array([target[0] - c_s[0], target[1] - c_s[1], 0.0])
    T = yaw_about_pivot(yaw, c_w, c_s + offset)
    press_offset = float("nan") if press is None else \
        float(np.linalg.norm((apply_transform(T, press[0]) - np.asarray(press[1], float))[:2]))
    return Alignment(T, yaw, rms, yaw_rms, tilt, c_w, c_s, hw, hs, kp.tolist(), hand_yaw, fit, offset, contrast, hull,
                     press_offset)


def head_frame_to_workspace(T_world_device0: np.ndarray, device_forward: np.ndarray,
                            head_in_base: np.ndarray) -> np.ndarray:
    """T_base_world of the "fixed camera-to-workspace offset" baseline (no in-scene data): the
    first-frame head pose, reduced to its position and its yaw (the device's forward axis
    ``device_forward`` (3,) projected on the horizontal), is put at ``head_in_base`` (3,) looking
    along the base's +x."""
    fwd = T_world_device0[:3, :3] @ np.asarray(device_forward, float)
    yaw_head = float(np.arctan2(fwd[1], fwd[0]))
    return yaw_about_pivot(-yaw_head, T_world_device0[:3, 3], head_in_base)
