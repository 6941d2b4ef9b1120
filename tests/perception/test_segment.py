"""Classical tabletop segmentation: support plane, objects on it, naming by the hand, masks."""
import numpy as np
import pytest

pytest.importorskip("open3d", reason="open3d-cpu is not installed")

from aina_pipe.perception import segment as S  # noqa: E402


def _plane(rng, n, z, half):
    return np.c_[rng.uniform(-half, half, (n, 2)), np.full(n, z) + rng.normal(0, 0.002, n)]


def _box(rng, n, centre, size):
    c, s = np.asarray(centre, float), np.asarray(size, float)
    pts = rng.uniform(-0.5, 0.5, (n, 3)) * s
    face = rng.integers(0, 3, n)                     # points on the box surface
    pts[np.arange(n), face] = np.sign(pts[np.arange(n), face]) * s[face] / 2
    return c + pts


def test_support_plane_is_the_table_not_the_floor_nor_an_object_top():
    rng = np.random.default_rng(0)
    floor = _plane(rng, 30000, 0.0, 2.0)
    table = _plane(rng, 12000, 0.75, 0.5)
    top = _plane(rng, 3000, 0.93, 0.12)              # a large flat object top
    n, d, inl = S.fit_support_plane(np.concatenate([floor, table, top]))
    assert n[2] > 0.99 and -d == pytest.approx(0.75, abs=0.005)
    assert inl[30000:42000].mean() > 0.95 and inl[:30000].mean() < 0.01


def test_a_table_with_fewer_points_than_the_floor_and_a_speck_above_it_is_still_the_support():
    """The table seen at a grazing angle has fewer inliers than the floor beyond it, and a small
    plane 35 cm above it (a shelf edge, a noisy patch) must not make the table a floor."""
    rng = np.random.default_rng(5)
    floor = _plane(rng, 30000, 0.0, 2.0)
    table = _plane(rng, 9000, 0.75, 0.5)
    speck = _plane(rng, 800, 1.10, 0.05)
    n, d, inl = S.fit_support_plane(np.concatenate([floor, table, speck]))
    assert -d == pytest.approx(0.75, abs=0.005) and inl[30000:39000].mean() > 0.95


def _scene(rng):
    table = _plane(rng, 20000, 0.75, 0.5)
    target = _box(rng, 9000, (0.1, 0.0, 0.85), (0.25, 0.15, 0.2))
    bowl = _box(rng, 6000, (-0.25, 0.2, 0.80), (0.18, 0.18, 0.1))
    distractor = _box(rng, 3000, (0.3, 0.3, 0.80), (0.08, 0.08, 0.1))
    pts = np.concatenate([table, target, bowl, distractor])
    pix = np.c_[np.arange(len(pts)) % 512, np.arange(len(pts)) // 512 % 512]
    return pts, pix, {"target": (0.1, 0.0, 0.85), "bowl": (-0.25, 0.2, 0.8), "distractor": (0.3, 0.3, 0.8)}


def _tips_path(points_at):
    """(T, 5, 3): the hand waits far away, then visits the given places in order."""
    T = 10 * len(points_at) + 10
    tips = np.full((T, 5, 3), [0.0, -1.0, 1.3])
    for k, p in enumerate(points_at):
        tips[10 + 10 * k: 20 + 10 * k] = np.asarray(p) + np.linspace(-0.01, 0.01, 5)[:, None]
    return tips


def test_prompts_are_named_by_what_the_hand_touches_then_where_it_goes():
    rng = np.random.default_rng(1)
    pts, pix, where = _scene(rng)
    n, d, inl = S.fit_support_plane(pts)
    clusters = S.objects_on_plane(pts, pix, n, d, inl)
    assert len(clusters) >= 3
    top_of = lambda c: (c[0], c[1], c[2] + 0.11)   # noqa: E731
    tips = _tips_path([top_of(where["target"]), (where["bowl"][0], where["bowl"][1], 1.0)])
    named = S.name_clusters(clusters, ["pink toy", "bowl"], tips, min_object_points=500)
    by_centroid = {k: np.linalg.norm(clusters[v["cluster"]].centroid[:2] - np.asarray(where[w][:2]))
                   for k, v, w in ((k, named[k], w) for k, w in (("pink toy", "target"), ("bowl", "bowl")))}
    assert by_centroid["pink toy"] < 0.03 and by_centroid["bowl"] < 0.03
    assert named["pink toy"]["frame"] == 10 and named["bowl"]["frame"] >= 15


def test_the_distractor_is_never_chosen_and_an_unmatched_prompt_is_a_clear_error():
    rng = np.random.default_rng(2)
    pts, pix, where = _scene(rng)
    n, d, inl = S.fit_support_plane(pts)
    clusters = S.objects_on_plane(pts, pix, n, d, inl)
    never = _tips_path([(0.0, -0.6, 1.2)])            # the hand never comes near any object
    with pytest.raises(S.SegmentationError, match="prompt 'toaster' matches no object.*touched by the fingertips"):
        S.name_clusters(clusters, ["toaster"], never, min_object_points=500)
    touch = _tips_path([(where["target"][0], where["target"][1], 0.96)])
    named = S.name_clusters(clusters, ["toaster"], touch, min_object_points=500)
    chosen = clusters[named["toaster"]["cluster"]].centroid
    assert np.linalg.norm(chosen[:2] - np.asarray(where["distractor"][:2])) > 0.2


def test_a_size_hint_prefers_the_object_over_a_piece_and_falls_back_with_a_note():
    """Two touched clusters: the hand touches the small one first (a piece split off by stereo
    holes), the other later; the size hint picks the later, object-sized one. A hint nothing
    meets falls back to the unhinted choice and says so."""
    rng = np.random.default_rng(2)
    pts, pix, where = _scene(rng)
    n, d, inl = S.fit_support_plane(pts)
    clusters = S.objects_on_plane(pts, pix, n, d, inl)
    ext = {name: min(clusters, key=lambda c: np.linalg.norm(c.centroid[:2] - np.asarray(where[name][:2])))
           for name in ("target", "distractor")}
    small, big = sorted(ext.values(), key=lambda c: c.extent_m)
    assert big.extent_m > small.extent_m + 0.01
    tips = _tips_path([(*small.centroid[:2], small.centroid[2] + small.extent_m / 2),
                       (*big.centroid[:2], big.centroid[2] + big.extent_m / 2)])
    kw = dict(min_object_points=500, contact_radius_m=0.15)
    plain = S.name_clusters(clusters, ["toaster"], tips, **kw)["toaster"]
    assert clusters[plain["cluster"]] is small
    lo = (small.extent_m + big.extent_m) / 2
    hinted = S.name_clusters(clusters, ["toaster"], tips, hints={"toaster": {"size_m": [lo, 1.0]}}, **kw)["toaster"]
    assert clusters[hinted["cluster"]] is big and "size_hint_missed" not in hinted
    missed = S.name_clusters(clusters, ["toaster"], tips, hints={"toaster": {"size_m": [2.0, 3.0]}}, **kw)["toaster"]
    assert missed["cluster"] == plain["cluster"] and missed["size_hint_missed"] == [2.0, 3.0]


def test_points_of_the_hand_are_not_objects():
    rng = np.random.default_rng(3)
    table = _plane(rng, 20000, 0.75, 0.5)
    lm = np.zeros((21, 3)) + [0.0, 0.0, 0.80]
    lm[:, 0] = np.linspace(-0.08, 0.08, 21)           # a hand lying just above the table
    hand_cloud = lm[rng.integers(0, 21, 3000)] + rng.normal(0, 0.008, (3000, 3))
    pts = np.concatenate([table, hand_cloud])
    pix = np.zeros((len(pts), 2), int)
    n, d, inl = S.fit_support_plane(pts)
    assert S.objects_on_plane(pts, pix, n, d, inl, exclude=S.hand_points(lm)) == []
    assert len(S.objects_on_plane(pts, pix, n, d, inl)) >= 1


def test_grabcut_grows_a_mask_over_the_part_stereo_missed():
    import cv2

    rng = np.random.default_rng(4)
    img = np.clip(rng.normal(90, 25, (200, 240)), 0, 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 1.5)
    img[60:140, 80:180] = 220                         # a bright object
    truth = np.zeros(img.shape, bool)
    truth[60:140, 80:180] = True
    vv, uu = np.mgrid[60:100, 80:180]                 # depth only on its upper half
    cl = S.Cluster(0, np.zeros((uu.size, 3)) + rng.normal(0, 0.01, (uu.size, 3)), np.c_[uu.ravel(), vv.ravel()])
    background = np.zeros(img.shape, bool)
    background[:50] = True
    m0 = S.cluster_mask(cl, img, background, grabcut_iters=0)
    m = S.cluster_mask(cl, img, background, grow_px=50)
    iou = lambda a: (a & truth).sum() / (a | truth).sum()  # noqa: E731
    assert iou(m0) < 0.6 and iou(m) > 0.9


def test_grabcut_trims_the_depth_block_matching_spread_beside_an_object():
    """Stereo gives the 2 px of table left of an object the object's depth (SGBM's blocks
    straddle the edge): those pixels join the cluster, and GrabCut, which sees they look like
    the table, takes them out of the mask again (the cluster's rim is its to decide)."""
    import cv2

    rng = np.random.default_rng(6)
    img = cv2.GaussianBlur(np.clip(rng.normal(80, 20, (200, 240)), 0, 255).astype(np.uint8), (0, 0), 1.0)
    img[60:140, 80:180] = np.clip(rng.normal(200, 10, (80, 100)), 0, 255).astype(np.uint8)
    truth = np.zeros(img.shape, bool)
    truth[60:140, 80:180] = True
    vv, uu = np.mgrid[60:140, 78:180]                 # the object and the spread band (columns 78-79)
    cl = S.Cluster(0, rng.normal(0, 0.01, (uu.size, 3)), np.c_[uu.ravel(), vv.ravel()])
    m = S.cluster_mask(cl, img, np.zeros(img.shape, bool), grow_px=25)
    band = np.zeros(img.shape, bool)
    band[60:140, 78:80] = True
    assert (m & band).sum() < 0.2 * band.sum()
    assert (m & truth).sum() / (m | truth).sum() > 0.97


def test_masks_do_not_grow_onto_the_table_around_the_object():
    """The table within 4 cm of a box's base (as close to it in 3D as its lowest points) looks
    like the box (a shadow, a patch of the same colour): without the support plane GrabCut
    spreads the mask over it; with the plane those pixels, less than min_height_m above it, are
    background."""
    import cv2

    rng = np.random.default_rng(5)
    vv, uu = np.mgrid[0:200, 0:200]
    box = (uu >= 80) & (uu < 120) & (vv >= 80) & (vv < 120)
    ring = np.minimum.reduce([uu - 80, 119 - uu, vv - 80, 119 - vv])       # px inside the box's edge
    alike = ring >= -15                                                    # the box and 3 cm of table
    img = np.clip(rng.normal(np.where(alike, 200, 70), 20), 0, 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    z = np.where(box, 0.015 + 0.002 * np.clip(ring, 0, 17), 0.0)           # its sides reach down to 1.5 cm
    points = np.c_[0.002 * uu.ravel(), 0.002 * vv.ravel(), z.ravel()]
    pixels = np.c_[uu.ravel(), vv.ravel(), np.zeros(uu.size, int)]
    obj = S.Cluster(0, points[box.ravel()], pixels[box.ravel()])
    plain = S.prompt_masks([img], points, pixels, [obj], grow_px=25)[0, 0]
    planed = S.prompt_masks([img], points, pixels, [obj], grow_px=25, plane=(np.array([0.0, 0.0, 1.0]), 0.0))[0, 0]
    iou = lambda a: (a & box).sum() / (a | box).sum()  # noqa: E731
    assert iou(plain) < 0.7                 # the table ring joined the box
    assert (planed & ~box).sum() == 0       # not one table pixel; GrabCut may take the box's 2 px rim
    assert iou(planed) > 0.8                # (it looks like the table there), never its interior


def test_a_bowls_floor_at_table_height_is_in_its_mask_and_the_table_around_it_is_not():
    """A bowl's inner floor is as low as the table (below min_height_m), but it lies well inside
    the footprint of the bowl's walls, where the table is hidden: it is the bowl, not the table
    background that the plane rule makes of every other low pixel."""
    import cv2

    rng = np.random.default_rng(7)
    vv, uu = np.mgrid[0:200, 0:200]
    r = np.hypot(uu - 100, vv - 100) * 0.002                     # 2 mm per px: the bowl is 16 cm across
    wall, floor = (r >= 0.04) & (r < 0.08), r < 0.04
    img = np.clip(rng.normal(np.where(r < 0.08, 200, 70), 20), 0, 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    z = np.where(wall, 0.02 + 0.5 * (r - 0.04), np.where(floor, 0.005, 0.0))
    seen = ~(wall & (vv > 100) & (np.abs(uu - 100) < 30))        # no depth on the near wall: the floor is
    points = np.c_[0.002 * uu[seen], 0.002 * vv[seen], z[seen]]  # not a hole the walls' pixels enclose
    pixels = np.c_[uu[seen], vv[seen], np.zeros(seen.sum(), int)]
    obj = S.Cluster(0, points[wall[seen]], pixels[wall[seen]])
    plane = (np.array([0.0, 0.0, 1.0]), 0.0)
    m = S.prompt_masks([img], points, pixels, [obj], grow_px=25, plane=plane)[0, 0]
    no_rule = S.prompt_masks([img], points, pixels, [obj], grow_px=25, plane=plane, inner_floor_margin_m=1.0)[0, 0]
    deep = r < 0.04 - 0.025 - 0.004                              # the floor beyond the margin (+2 px)
    assert m[deep].all() and not no_rule[deep].any()
    assert (m & (r >= 0.082)).sum() == 0                         # not one table pixel beyond its rim


def _top_down_camera(height_m=1.0, f=200.0, c=100.0):
    """K and T_frame_cam of a camera ``height_m`` above the origin looking straight down."""
    K = np.array([[f, 0, c], [0, f, c], [0, 0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # camera x = world x, camera z (forward) = world -z
    T[2, 3] = height_m
    return K, T


def test_the_extent_mask_is_the_image_of_the_prism_over_the_objects_footprint():
    rng = np.random.default_rng(8)
    box = _box(rng, 2000, (0.0, 0.0, 0.05), (0.1, 0.1, 0.1))     # 10 cm cube on the plane z = 0
    K, T = _top_down_camera()
    m = S.object_extent_mask(box, (np.array([0.0, 0.0, 1.0]), 0.0), K, T, (200, 200), margin_m=0.02)
    # footprint +-7 cm, top 12 cm: at most +-0.07 / 0.88 m * 200 px = +-15.9 px around the centre
    assert m[100, 100] and m[100, 114] and m[86, 100]
    assert not m[100, 118] and not m[82, 100] and m.sum() < 34 ** 2
    behind = T.copy()
    behind[2, 3] = 0.05                                           # the camera inside the prism
    assert S.object_extent_mask(box, (np.array([0.0, 0.0, 1.0]), 0.0), K, behind, (200, 200), 0.02).all()


def test_masks_do_not_spread_over_depthless_pixels_beyond_the_object():
    """A bright patch beside a box, without depth (glare, a surface stereo missed), looks like
    the box: GrabCut would grow the mask over it; no ray through it meets the box, so with the
    cameras it is background."""
    import cv2

    rng = np.random.default_rng(9)
    vv, uu = np.mgrid[0:200, 0:200]
    K, T = _top_down_camera()
    box = (np.abs(uu - 100) <= 11) & (np.abs(vv - 100) <= 11)     # its top (z = 0.1) seen from 0.9 m
    patch = (uu > 111) & (uu < 150) & (np.abs(vv - 100) <= 11)
    img = np.clip(rng.normal(np.where(box | patch, 200, 70), 15), 0, 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    z = np.where(box, 0.1, 0.0)
    depth = 1.0 - z
    x, y = (uu - 100) / 200.0 * depth, -(vv - 100) / 200.0 * depth
    seen = ~patch
    points = np.c_[x[seen], y[seen], z[seen]]
    pixels = np.c_[uu[seen], vv[seen], np.zeros(seen.sum(), int)]
    obj = S.Cluster(0, points[box[seen]], pixels[box[seen]])
    plane = (np.array([0.0, 0.0, 1.0]), 0.0)
    plain = S.prompt_masks([img], points, pixels, [obj], grow_px=40, plane=plane)[0, 0]
    bounded = S.prompt_masks([img], points, pixels, [obj], grow_px=40, plane=plane, cameras=[(K, T)])[0, 0]
    far = patch & (uu > 125)                                      # beyond the prism's image (+-16 px)
    assert (plain & far).sum() > 0.5 * far.sum()
    assert (bounded & far).sum() == 0 and bounded[box].mean() > 0.95

def test_inside_footprint_keeps_the_margin_and_ignores_degenerate_footprints():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    xy = np.array([[0.5, 0.5], [0.15, 0.5], [0.05, 0.5], [1.5, 0.5]])
    np.testing.assert_array_equal(S.inside_footprint(xy, square, 0.1), [True, True, False, False])
    assert not S.inside_footprint(xy, square[:2], 0.0).any()            # fewer than 3 points
    assert not S.inside_footprint(xy, np.c_[np.arange(5.0), np.zeros(5)], 0.0).any()  # collinear

def test_a_size_hint_is_checked_on_the_object_the_touched_piece_belongs_to():
    """Stereo holes split the toaster into two halves 3 cm apart, each too small for the hint; the
    hand touches one half first, then a toaster-sized distractor. On the pieces alone the hint
    would pick the distractor; checked on the piece joined with its other half (as its mask
    will be) it keeps the touched toaster."""
    rng = np.random.default_rng(3)
    table = _plane(rng, 20000, 0.75, 0.6)
    half_a = _box(rng, 4000, (-0.085, 0.0, 0.79), (0.14, 0.12, 0.08))
    half_b = _box(rng, 4000, (0.085, 0.0, 0.79), (0.14, 0.12, 0.08))
    other = _box(rng, 8000, (0.0, 0.35, 0.79), (0.30, 0.12, 0.08))
    pts = np.concatenate([table, half_a, half_b, other])
    pix = np.c_[np.arange(len(pts)) % 512, np.arange(len(pts)) // 512 % 512]
    n, d, inl = S.fit_support_plane(pts)
    clusters = S.objects_on_plane(pts, pix, n, d, inl)
    near = lambda xy: min(range(len(clusters)), key=lambda i: np.linalg.norm(clusters[i].centroid[:2] - xy))  # noqa: E731
    ia, ib, io = near((-0.085, 0.0)), near((0.085, 0.0)), near((0.0, 0.35))
    assert len({ia, ib, io}) == 3 and clusters[ia].extent_m < 0.2 and clusters[io].extent_m > 0.25
    tips = _tips_path([(-0.085, 0.0, 0.85), (0.0, 0.35, 0.85)])
    kw = dict(min_object_points=500, hints={"toaster": {"size_m": [0.25, 0.45]}})
    pieces = S.name_clusters(clusters, ["toaster"], tips, **kw)["toaster"]
    assert pieces["cluster"] == io
    merged = S.name_clusters(clusters, ["toaster"], tips, merge_gap_m=0.04, **kw)["toaster"]
    assert merged["cluster"] == ia and "size_hint_missed" not in merged
    assert 0.25 < merged["extent_merged_m"] < 0.35


def test_a_toy_split_into_pieces_is_judged_whole_and_its_pieces_are_not_the_bowl():
    """Stereo splits the toy into pieces 2.5 cm apart, each under the speck thresholds: judged
    one by one nothing is touched; joined with its pieces (merge_gap_m) the touched toy is named,
    and the place the hand goes next is the bowl, not a piece of the toy it just held."""
    rng = np.random.default_rng(8)
    table = _plane(rng, 20000, 0.75, 0.5)
    pieces = [_box(rng, 200, (x, 0.0, 0.78), (0.03, 0.05, 0.05)) for x in (-0.055, 0.0, 0.055)]
    bowl = _box(rng, 4000, (-0.25, 0.25, 0.80), (0.18, 0.18, 0.1))
    pts = np.concatenate([table, *pieces, bowl])
    pix = np.c_[np.arange(len(pts)) % 512, np.arange(len(pts)) // 512 % 512]
    n, d, inl = S.fit_support_plane(pts)
    clusters = S.objects_on_plane(pts, pix, n, d, inl, min_points=30)  # the scene keeps 30-point specks
    toy = [i for i, c in enumerate(clusters) if abs(c.centroid[1]) < 0.05]
    assert len(toy) >= 3 and all(len(clusters[i].points) < 300 for i in toy)
    # the hand grasps the toy at its middle piece, lifts it over its last piece (longer than it
    # then stays over the bowl), then drops it into the bowl
    tips = _tips_path([(0.0, 0.0, 0.82), (0.06, 0.0, 0.83), (0.06, 0.0, 0.85), (-0.25, 0.25, 0.9)])
    kw = dict(min_object_points=300, min_extent_m=0.04)
    with pytest.raises(S.SegmentationError, match="'pink toy' matches no object"):
        S.name_clusters(clusters, ["pink toy", "bowl"], tips, **kw)
    named = S.name_clusters(clusters, ["pink toy", "bowl"], tips, merge_gap_m=0.04, **kw)
    assert named["pink toy"]["cluster"] in toy
    assert np.linalg.norm(clusters[named["bowl"]["cluster"]].centroid[:2] - (-0.25, 0.25)) < 0.03
    assert len(S.merge_fragments(clusters, named["pink toy"]["cluster"], 0.04).points) == sum(
        len(clusters[i].points) for i in toy)


def _stereo_table(seed: int, size: int = 256) -> np.ndarray:
    """A table (z = 0) with a box on it as SGBM sees it: a camera 0.5 m above, tilted 50° down,
    f·B = 300 px × 0.135 m, disparities with 0.3 px noise quantised to 1/16 px (the depth comes in
    layers, so many planes fit about as well)."""
    rng = np.random.default_rng(seed)
    f, B = 300.0, 0.135
    v, u = np.mgrid[0:size, 0:size].astype(float)
    rays = np.stack([(u - size / 2) / f, (v - size / 2) / f, np.ones_like(u)], -1).reshape(-1, 3)
    tilt = np.radians(50)
    R = np.array([[1, 0, 0], [0, -np.sin(tilt), np.cos(tilt)], [0, -np.cos(tilt), -np.sin(tilt)]])  # camera -> world
    C = np.array([0.0, -0.45, 0.5])
    dirs = rays @ R.T
    t = -C[2] / dirs[:, 2]
    hit = C + t[:, None] * dirs
    keep = (t > 0) & (np.abs(hit[:, 0]) < 0.6) & (np.abs(hit[:, 1]) < 0.6) & \
        ~((np.abs(hit[:, 0]) < 0.1) & (np.abs(hit[:, 1]) < 0.08))
    disparity = np.round((f * B / (t * rays[:, 2]) + rng.normal(0, 0.3, len(t))) * 16) / 16
    table = C + (f * B / disparity / rays[:, 2])[:, None] * dirs
    top = np.c_[rng.uniform(-0.1, 0.1, 4000), rng.uniform(-0.08, 0.08, 4000), 0.2 + rng.normal(0, 0.002, 4000)]
    return np.concatenate([table[keep], top])


def test_the_support_plane_is_the_same_on_every_call():
    """The same points give the same plane and inliers, call after call (open3d 0.20's seeded
    segment_plane did not with more than one thread: on these clouds it gave two planes on
    alternate calls for 4 of 6 seeds), and it is the table."""
    for seed in range(6):
        points = _stereo_table(seed)
        fits = [S.fit_support_plane(points) for _ in range(4)]
        n, d, inl = fits[0]
        for n2, d2, inl2 in fits[1:]:
            assert np.array_equal(n, n2) and d == d2 and np.array_equal(inl, inl2)
        assert np.degrees(np.arccos(n[2])) < 0.5 and abs(d) < 0.003
        assert inl[-4000:].sum() == 0                  # not the box's top
