"""The neural perception adapters (aina_pipe.perception.neural) without real weights: missing
settings are named, and the data plumbing is checked against FAKE upstream checkouts written
into tmp_path — packages with the real module paths, names and signatures (CoTracker 3,
Grounded-SAM 2, HaMeR) returning known tensors — plus tiny checkpoints saved with torch.save."""
from __future__ import annotations

import importlib
import sys
import textwrap

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from aina_pipe.perception.backends import BackendUnavailable  # noqa: E402
from aina_pipe.perception.neural import CoTrackerTracker, GroundedSam2Segmenter, HamerHandDetector  # noqa: E402
from aina_pipe.perception.segment import SegmentationError  # noqa: E402
from aina_pipe.sources.aria import HAND_LANDMARK_NAMES  # noqa: E402

FAKE_PACKAGES = ("cotracker", "grounding_dino", "sam2", "hamer")


@pytest.fixture
def checkout(tmp_path, monkeypatch):
    """Writes a fake upstream checkout ({relative path: source}) and returns its folder; sys.path
    and every fake module imported from it are restored / dropped after the test."""
    monkeypatch.setattr(sys, "path", list(sys.path))
    root = tmp_path / "code"

    def write(files: dict[str, str]):
        for rel, src in files.items():
            p = root / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(textwrap.dedent(src))
        importlib.invalidate_caches()
        return root

    yield write
    for name in [m for m in sys.modules if m.split(".")[0] in FAKE_PACKAGES]:
        del sys.modules[name]


# ----------------------------------------------------------------------------- CoTracker 3

FAKE_COTRACKER = {
    "cotracker/__init__.py": "",
    "cotracker/predictor.py": '''
        import torch

        CALLS = []


        class _Offline(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.register_buffer("step", torch.zeros(2))   # px per frame; the checkpoint sets it


        class CoTrackerPredictor(torch.nn.Module):
            def __init__(self, checkpoint="./checkpoints/scaled_offline.pth", offline=True, v2=False, window_len=60):
                super().__init__()
                CALLS.append(dict(checkpoint=checkpoint, offline=offline, v2=v2, window_len=window_len))
                self.model = _Offline()

            @torch.no_grad()
            def forward(self, video, queries=None, segm_mask=None, grid_size=0, grid_query_frame=0,
                        backward_tracking=False):
                CALLS.append(dict(video=video.clone(), queries=queries.clone(), backward_tracking=backward_tracking))
                B, T = video.shape[:2]
                N = queries.shape[1]
                dt = torch.arange(T, dtype=torch.float32)[None, :, None] - queries[:, None, :, 0]   # (B, T, N)
                tracks = queries[:, None, :, 1:] + dt[..., None] * self.model.step
                visible = (dt.long() + torch.arange(N)[None, None, :]) % 3 != 0
                return tracks, visible
    ''',
}


def _cotracker(tmp_path, checkout, step=(1.5, -0.5)):
    code = checkout(FAKE_COTRACKER)
    ckpt = tmp_path / "scaled_offline.pth"
    torch.save({"step": torch.tensor(step)}, ckpt)
    return CoTrackerTracker(str(ckpt), str(code))


def test_cotracker_names_the_missing_setting(tmp_path, checkout):
    ckpt = tmp_path / "scaled_offline.pth"
    torch.save({"step": torch.zeros(2)}, ckpt)
    with pytest.raises(BackendUnavailable, match="track.weights_path"):
        CoTrackerTracker(None, str(tmp_path))
    with pytest.raises(BackendUnavailable, match=r"track.weights_path=.*does not exist"):
        CoTrackerTracker(str(tmp_path / "nope.pth"), str(tmp_path))
    with pytest.raises(BackendUnavailable, match="track.code_path"):
        CoTrackerTracker(str(ckpt), None)
    with pytest.raises(BackendUnavailable, match=r"track.code_path=.*does not exist"):
        CoTrackerTracker(str(ckpt), str(tmp_path / "no-checkout"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(BackendUnavailable, match=r"track.code_path=.*cannot import CoTracker"):
        CoTrackerTracker(str(ckpt), str(tmp_path / "empty"))


def test_cotracker_tracks_like_lk_from_the_query_frame(tmp_path, checkout):
    tracker = _cotracker(tmp_path, checkout)
    predictor = sys.modules["cotracker.predictor"]
    assert predictor.CALLS[0] == dict(checkpoint=None, offline=True, v2=False, window_len=60)

    T, H, W, t0 = 7, 24, 40, 2
    frames = np.stack([np.full((H, W), 10 * t, np.uint8) for t in range(T)])   # frame t is all 10·t
    queries = np.array([[3.0, 20.0], [30.5, 4.0], [12.0, 12.0], [39.0, 1.0], [0.0, 23.0]], np.float32)  # (u, v)
    tracks, visible = tracker.track(frames, queries, t0, groups=np.zeros(5, int))

    call = predictor.CALLS[-1]
    video, q = call["video"], call["queries"]
    assert call["backward_tracking"] is False
    assert video.dtype == torch.float32 and video.shape[0] == 1 and video.shape[2:] == (3, H, W)
    t_query = q[0, :, 0].long()
    assert (t_query == t_query[0]).all()
    assert float(video[0, t_query[0]].min()) == float(video[0, t_query[0]].max()) == 10.0 * t0  # 0..255, frame t0
    assert video.shape[1] - int(t_query[0]) == T - t0                                          # ... and on to the end
    np.testing.assert_array_equal(q[0, :, 1:].numpy(), queries)                                # (t, x, y)

    assert tracks.shape == (T, 5, 2) and tracks.dtype == np.float32
    assert visible.shape == (T, 5) and visible.dtype == bool
    assert np.isnan(tracks[:t0]).all() and not visible[:t0].any()
    for t in range(t0, T):
        np.testing.assert_allclose(tracks[t], queries + (t - t0) * np.array([1.5, -0.5], np.float32), atol=1e-5)
        np.testing.assert_array_equal(visible[t], (t - t0 + np.arange(5)) % 3 != 0)


# ----------------------------------------------------------------------------- Grounded-SAM 2

FAKE_GROUNDED_SAM2 = {
    # the real checkout has no grounding_dino/__init__.py either (a namespace package)
    "grounding_dino/groundingdino/__init__.py": "",
    "grounding_dino/groundingdino/config/GroundingDINO_SwinT_OGC.py": "batch_size = 1\n",
    "grounding_dino/groundingdino/datasets/__init__.py": "",
    "grounding_dino/groundingdino/datasets/transforms.py": '''
        import numpy as np
        import torch


        class Compose:
            def __init__(self, transforms):
                self.transforms = transforms

            def __call__(self, image, target):
                for t in self.transforms:
                    image, target = t(image, target)
                return image, target


        class RandomResize:
            def __init__(self, sizes, max_size=None):
                self.sizes, self.max_size = sizes, max_size

            def __call__(self, img, target=None):
                return img, target


        class ToTensor:
            def __call__(self, img, target):
                return torch.as_tensor(np.array(img), dtype=torch.float32).permute(2, 0, 1) / 255.0, target


        class Normalize:
            def __init__(self, mean, std):
                self.mean, self.std = torch.tensor(mean)[:, None, None], torch.tensor(std)[:, None, None]

            def __call__(self, image, target=None):
                return (image - self.mean) / self.std, target
    ''',
    "grounding_dino/groundingdino/util/__init__.py": "",
    "grounding_dino/groundingdino/util/inference.py": '''
        import torch

        CALLS = []
        # caption -> detections (cx, cy, w, h normalised to the image, confidence)
        DETECTIONS = {
            "red mug.": [(0.5, 0.5, 0.25, 0.5, 0.5), (0.25, 0.3, 0.2, 0.2, 0.8)],
            "plate.": [(0.9, 0.5, 0.4, 0.2, 0.6)],
            "bowl.": [(0.5, 0.8, 0.1, 0.1, 0.3)],
        }


        def preprocess_caption(caption):
            result = caption.lower().strip()
            return result if result.endswith(".") else result + "."


        def load_model(model_config_path, model_checkpoint_path, device="cuda"):
            checkpoint = torch.load(model_checkpoint_path, map_location="cpu")
            CALLS.append(dict(config=model_config_path, weights=checkpoint["model"]))
            return object()


        def predict(model, image, caption, box_threshold, text_threshold, device="cuda", remove_combined=False):
            caption = preprocess_caption(caption)
            CALLS.append(dict(image=image, caption=caption, box_threshold=box_threshold, text_threshold=text_threshold))
            dets = torch.tensor(DETECTIONS.get(caption, []), dtype=torch.float32).reshape(-1, 5)
            keep = dets[:, 4] > box_threshold
            return dets[keep, :4], dets[keep, 4], [caption[:-1]] * int(keep.sum())
    ''',
    "sam2/__init__.py": "",
    "sam2/configs/sam2.1/sam2.1_hiera_l.yaml": "model: {}\n",
    "sam2/build_sam.py": '''
        import torch

        CALLS = []


        def build_sam2(config_file, ckpt_path=None, device="cuda", mode="eval", hydra_overrides_extra=[],
                       apply_postprocessing=True, **kwargs):
            sd = torch.load(ckpt_path, map_location="cpu", weights_only=True)["model"]
            CALLS.append(dict(config=config_file, weights=sd, device=device))
            return object()
    ''',
    "sam2/sam2_image_predictor.py": '''
        import numpy as np

        CALLS = []


        class SAM2ImagePredictor:
            def __init__(self, sam_model, mask_threshold=0.0, max_hole_area=0.0, max_sprinkle_area=0.0, **kwargs):
                self._image = None

            def set_image(self, image):
                CALLS.append(dict(set_image=image.shape))
                self._image = image

            def predict(self, point_coords=None, point_labels=None, box=None, mask_input=None, multimask_output=True,
                        return_logits=False, normalize_coords=True):
                """the box's pixels (x0 <= u < x1, y0 <= v < y1, rounded) as the mask, (1, H, W) float 0/1"""
                CALLS.append(dict(box=np.array(box), multimask_output=multimask_output))
                H, W = self._image.shape[:2]
                vv, uu = np.mgrid[0:H, 0:W]
                x0, y0, x1, y1 = np.round(box)
                mask = ((uu >= x0) & (uu < x1) & (vv >= y0) & (vv < y1)).astype(np.float32)
                return mask[None], np.array([0.9], np.float32), np.zeros((1, 4, 4), np.float32)
    ''',
}


def _grounded_sam2_files(tmp_path, checkout):
    code = checkout(FAKE_GROUNDED_SAM2)
    gdino, sam2 = tmp_path / "groundingdino_swint_ogc.pth", tmp_path / "sam2.1_hiera_large.pt"
    torch.save({"model": {"w": torch.ones(1)}}, gdino)
    torch.save({"model": {"w": torch.full((1,), 2.0)}}, sam2)
    return dict(code_path=str(code), gdino_weights_path=str(gdino), sam2_weights_path=str(sam2))


def test_grounded_sam2_names_the_missing_setting(tmp_path, checkout):
    paths = _grounded_sam2_files(tmp_path, checkout)
    for setting in ("gdino_weights_path", "sam2_weights_path", "code_path"):
        with pytest.raises(BackendUnavailable, match=f"segment.{setting}"):
            GroundedSam2Segmenter(**{**paths, setting: None})
        with pytest.raises(BackendUnavailable, match=f"segment.{setting}=.*does not exist"):
            GroundedSam2Segmenter(**{**paths, setting: str(tmp_path / "nope")})
    with pytest.raises(BackendUnavailable, match="segment.sam2_config"):
        GroundedSam2Segmenter(**paths, sam2_config="configs/sam2.1/sam2.1_hiera_t.yaml")
    with pytest.raises(BackendUnavailable, match="segment.gdino_config"):
        GroundedSam2Segmenter(**paths, gdino_config="GroundingDINO_SwinB_cfg.py")


def test_grounded_sam2_gives_one_mask_per_prompt_inside_its_best_box(tmp_path, checkout):
    segmenter = GroundedSam2Segmenter(**_grounded_sam2_files(tmp_path, checkout), box_threshold=0.35)
    gd = sys.modules["grounding_dino.groundingdino.util.inference"]
    sam_build, sam_predictor = sys.modules["sam2.build_sam"], sys.modules["sam2.sam2_image_predictor"]
    assert gd.CALLS[0]["config"].endswith("grounding_dino/groundingdino/config/GroundingDINO_SwinT_OGC.py")
    assert float(gd.CALLS[0]["weights"]["w"]) == 1.0
    assert sam_build.CALLS[0]["config"] == "configs/sam2.1/sam2.1_hiera_l.yaml"
    assert float(sam_build.CALLS[0]["weights"]["w"]) == 2.0

    H, W = 60, 80
    image = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    masks, scores, boxes = segmenter.segment(image, ["Red mug", "plate"])

    assert masks.shape == (2, H, W) and masks.dtype == bool
    assert scores.shape == (2,) and boxes.shape == (2, 4)
    # red mug: the more confident of its two boxes; cxcywh (0.25, 0.3, 0.2, 0.2) of 80 x 60 px
    np.testing.assert_allclose(boxes[0], [12, 12, 28, 24], atol=1e-4)
    # plate: cxcywh (0.9, 0.5, 0.4, 0.2) reaches past the right edge: clipped to the image
    np.testing.assert_allclose(boxes[1], [56, 24, 80, 36], atol=1e-4)
    np.testing.assert_allclose(scores, [0.8, 0.6], atol=1e-6)
    expect = np.zeros((2, H, W), bool)
    expect[0, 12:24, 12:28] = True
    expect[1, 24:36, 56:80] = True
    np.testing.assert_array_equal(masks, expect)

    image_calls = [c for c in gd.CALLS if "caption" in c]
    assert [c["caption"] for c in image_calls] == ["red mug.", "plate."]           # one caption per prompt
    assert all(c["box_threshold"] == 0.35 and c["text_threshold"] == 0.25 for c in image_calls)
    gdino_image = image_calls[0]["image"]                                          # ImageNet-normalised (3, H, W)
    expect_px = (image[0, 0, 0] / 255.0 - 0.485) / 0.229
    assert gdino_image.shape == (3, H, W) and float(gdino_image[0, 0, 0]) == pytest.approx(expect_px, abs=1e-5)
    assert sam_predictor.CALLS[0] == dict(set_image=(H, W, 3))
    assert all(c["multimask_output"] is False for c in sam_predictor.CALLS[1:])


def test_grounded_sam2_names_the_prompt_it_cannot_find(tmp_path, checkout):
    paths = _grounded_sam2_files(tmp_path, checkout)
    image = np.zeros((60, 80, 3), np.uint8)
    segmenter = GroundedSam2Segmenter(**paths, box_threshold=0.35)
    with pytest.raises(SegmentationError, match=r"'bowl'.*box_threshold=0.35"):
        segmenter.segment(image, ["red mug", "bowl"])
    masks, _, boxes = GroundedSam2Segmenter(**paths, box_threshold=0.25).segment(image, ["red mug", "bowl"])
    assert masks.shape == (2, 60, 80)
    np.testing.assert_allclose(boxes[1], [36, 45, 44, 51], atol=1e-4)


# ----------------------------------------------------------------------------- HaMeR

# the fake HaMeR's joint j in the crop's normalised coordinates (centre 0, side 1), OpenPose order
FAKE_KP_NORM = np.stack([(np.arange(21) - 10) / 50.0, ((np.arange(21) * 7) % 21 - 10) / 50.0], axis=1)

FAKE_HAMER = {
    "hamer/__init__.py": "",
    "hamer/configs/__init__.py": '''
        import yaml


        class CfgNode(dict):
            def __getattr__(self, name):
                try:
                    return self[name]
                except KeyError:
                    raise AttributeError(name) from None

            def __setattr__(self, name, value):
                self[name] = value

            def defrost(self):
                pass

            def freeze(self):
                pass


        def _node(d):
            return CfgNode({k: _node(v) if isinstance(v, dict) else v for k, v in d.items()})


        def get_config(config_file, merge=True, update_cachedir=False):
            with open(config_file) as f:
                return _node(yaml.safe_load(f))
    ''',
    "hamer/datasets/__init__.py": "",
    "hamer/datasets/vitdet_dataset.py": '''
        import numpy as np
        import torch

        SEEN = []


        class ViTDetDataset(torch.utils.data.Dataset):
            def __init__(self, cfg, img_cv2, boxes, right, rescale_factor=2.5, train=False, **kwargs):
                SEEN.append(dict(corner=img_cv2[0, 0].copy(), boxes=boxes.copy(), right=right.copy(),
                                 rescale_factor=rescale_factor))
                self.img_cv2 = img_cv2
                self.center = (boxes[:, 2:4] + boxes[:, 0:2]) / 2.0
                self.size = rescale_factor * (boxes[:, 2:4] - boxes[:, 0:2]).max(axis=1)

            def __len__(self):
                return len(self.center)

            def __getitem__(self, idx):
                return {"img": np.zeros((3, 8, 8), np.float32), "personid": idx,
                        "box_center": self.center[idx].copy(), "box_size": float(self.size[idx]),
                        "img_size": np.array([self.img_cv2.shape[1], self.img_cv2.shape[0]], float),
                        "right": np.float32(1.0)}
    ''',
    "hamer/models/__init__.py": f'''
        import torch

        KP_NORM = torch.tensor({FAKE_KP_NORM.tolist()!r}, dtype=torch.float32)
        BUILT = []


        class HAMER(torch.nn.Module):
            def __init__(self, cfg, init_renderer=True):
                super().__init__()
                BUILT.append(dict(cfg=cfg, init_renderer=init_renderer))
                self.backbone = torch.nn.Linear(1, 1, bias=False)
                self.mano_head = torch.nn.Linear(1, 1, bias=False)
                torch.nn.init.zeros_(self.backbone.weight)

            def forward(self, batch):
                B = batch["img"].shape[0]
                kp = KP_NORM[None].expand(B, -1, -1) * self.backbone.weight[0, 0]   # 0 unless the weights loaded
                extra = torch.zeros(B, 3, 2)                                        # joints past the 21 (regressor)
                return {{"pred_keypoints_2d": torch.cat([kp, extra], dim=1)}}
    ''',
}

MODEL_CONFIG = """\
MODEL:
  IMAGE_SIZE: 256
  BACKBONE:
    TYPE: vit
    PRETRAINED_WEIGHTS: hamer_training_data/vitpose_backbone.pth
MANO:
  MODEL_PATH: data/mano
  MEAN_PARAMS: data/mano_mean_params.npz
"""


def _hamer_files(tmp_path, checkout, mano=True):
    code = checkout(FAKE_HAMER)
    data = tmp_path / "_DATA"
    (data / "hamer_ckpts").mkdir(parents=True)
    (data / "hamer_ckpts" / "model_config.yaml").write_text(MODEL_CONFIG)
    (data / "data" / "mano").mkdir(parents=True)
    if mano:
        (data / "data" / "mano" / "MANO_RIGHT.pkl").write_bytes(b"licensed")
    weights = tmp_path / "hamer_weights.pt"
    torch.save({"backbone.weight": torch.ones(1, 1), "mano_head.weight": torch.ones(1, 1)}, weights)
    return dict(weights_path=str(weights), code_path=str(code), data_path=str(data))


def _openpose_index(name: str) -> int:
    """Aria landmark name -> OpenPose hand joint, from the names: each finger point is the joint
    at the start of the named bone (thumb: intermediate = MCP, distal = IP)."""
    if name == "wrist":
        return 0
    finger, part = name.split("_")
    if finger == "thumb":
        return {"intermediate": 2, "distal": 3, "fingertip": 4}[part]
    base = {"index": 5, "middle": 9, "ring": 13, "pinky": 17}[finger]
    return base + {"proximal": 0, "intermediate": 1, "distal": 2, "fingertip": 3}[part]


def test_hamer_names_the_missing_setting(tmp_path, checkout):
    paths = _hamer_files(tmp_path, checkout)
    for setting in ("weights_path", "code_path", "data_path"):
        with pytest.raises(BackendUnavailable, match=f"hands2d.{setting}"):
            HamerHandDetector(**{**paths, setting: None})
        with pytest.raises(BackendUnavailable, match=f"hands2d.{setting}=.*does not exist"):
            HamerHandDetector(**{**paths, setting: str(tmp_path / "nope")})


def test_hamer_refuses_what_it_cannot_load_safely(tmp_path, checkout):
    import argparse

    paths = _hamer_files(tmp_path, checkout, mano=False)
    with pytest.raises(BackendUnavailable, match="MANO_RIGHT.pkl"):
        HamerHandDetector(**paths)
    (tmp_path / "_DATA" / "data" / "mano" / "MANO_RIGHT.pkl").write_bytes(b"licensed")
    lightning = tmp_path / "hamer.ckpt"   # a checkpoint that pickles its config
    torch.save({"state_dict": {"backbone.weight": torch.ones(1, 1)}, "hyper_parameters": argparse.Namespace(a=1)},
               lightning)
    convert = r"hands2d.weights_path=.*weights_only=False\); torch.save\(c\['state_dict'\]"
    with pytest.raises(BackendUnavailable, match=convert):
        HamerHandDetector(**{**paths, "weights_path": str(lightning)})
    unrelated = tmp_path / "other.pt"
    torch.save({"head.weight": torch.ones(1, 1)}, unrelated)
    with pytest.raises(BackendUnavailable, match="not a HaMeR checkpoint"):
        HamerHandDetector(**{**paths, "weights_path": str(unrelated)})


def test_hamer_keypoints_in_aria_order_and_image_pixels(tmp_path, checkout):
    paths = _hamer_files(tmp_path, checkout)
    detector = HamerHandDetector(**paths, rescale_factor=2.0, batch_size=2)
    built = sys.modules["hamer.models"].BUILT[-1]
    cfg = built["cfg"]
    assert built["init_renderer"] is False
    assert cfg.MANO.MODEL_PATH == str(tmp_path / "_DATA" / "data" / "mano")
    assert cfg.MANO.MEAN_PARAMS == str(tmp_path / "_DATA" / "data" / "mano_mean_params.npz")
    assert cfg.MODEL.BBOX_SHAPE == [192, 256] and "PRETRAINED_WEIGHTS" not in cfg.MODEL.BACKBONE

    images = [np.zeros((48, 64, 3), np.uint8) for _ in range(4)]
    for img in images:
        img[0, 0] = (10, 20, 30)                                                      # RGB
    boxes = np.array([[10, 8, 30, 20], [np.nan] * 4, [40, 10, 60, 40], [0, 0, 16, 16]], np.float32)
    keypoints, score = detector.detect(images, boxes)

    assert keypoints.shape == (4, 21, 2) and keypoints.dtype == np.float32
    assert score.dtype == np.float32
    np.testing.assert_array_equal(score, [1, 0, 1, 1])
    assert np.isnan(keypoints[1]).all() and np.isfinite(keypoints[[0, 2, 3]]).all()
    seen = sys.modules["hamer.datasets.vitdet_dataset"].SEEN
    assert len(seen) == 3 and all((s["corner"] == (30, 20, 10)).all() for s in seen)     # BGR, as HaMeR's demo
    assert all(s["right"].tolist() == [1.0] and s["rescale_factor"] == 2.0 for s in seen)

    aria_names = HAND_LANDMARK_NAMES[:20]
    for t in (0, 2, 3):
        x0, y0, x1, y1 = boxes[t]
        centre, side = np.array([(x0 + x1) / 2, (y0 + y1) / 2]), 2.0 * max(x1 - x0, y1 - y0)
        openpose = centre + FAKE_KP_NORM * side                                        # image px, OpenPose order
        for i, name in enumerate(aria_names):
            np.testing.assert_allclose(keypoints[t, i], openpose[_openpose_index(name)], atol=1e-4, err_msg=name)
        palm = 0.5 * (openpose[0] + openpose[[5, 9, 13, 17]].mean(axis=0))
        np.testing.assert_allclose(keypoints[t, 20], palm, atol=1e-4)
    assert HAND_LANDMARK_NAMES[20] == "palm_center"

    with pytest.raises(ValueError, match="boxes"):
        detector.detect(images, None)
    none_kp, none_score = detector.detect(images[:2], np.full((2, 4), np.nan))
    assert np.isnan(none_kp).all() and not none_score.any()


# ----------------------------------------------------------------------------- wired into the stages

def test_track_stage_runs_the_cotracker_backend(tmp_path, checkout):
    """track.backend=cotracker: the stage samples its queries on the masks as with LK and hands
    them to CoTracker; without weights it names the setting."""
    from stages.track import track as track_stage
    from stereo_fixtures import FakeEntry, run_stage

    _cotracker(tmp_path, checkout)  # writes the fake checkout + checkpoint
    frames = np.zeros((5, 60, 80), np.uint8)
    masks = np.zeros((1, 1, 60, 80), bool)
    masks[0, 0, 20:40, 30:50] = True
    seg = FakeEntry({"masks": masks}, {"frame": 1, "prompts": ["toaster"]})
    rect = FakeEntry({"rect_left": frames, "K": np.eye(3), "T_world_rect": np.tile(np.eye(4), (5, 1, 1)),
                      "frame_ok": np.ones(5, bool)})
    entry, attrs = run_stage(track_stage, tmp_path / "t", recording={"id": "rec-c"}, ingest=FakeEntry({}),
                             rectify=rect, segment=seg, num_points=20, backend="cotracker",
                             weights_path=str(tmp_path / "scaled_offline.pth"), code_path=str(tmp_path / "code"))
    tracks, queries = np.asarray(entry["tracks"]), np.asarray(entry["queries"])
    assert attrs["backend"] == "cotracker" and tracks.shape == (5, 20, 2)
    assert masks[0, 0, queries[:, 1].astype(int), queries[:, 0].astype(int)].all()
    np.testing.assert_allclose(tracks[4], queries + 3 * np.array([1.5, -0.5], np.float32), atol=1e-5)
    with pytest.raises(BackendUnavailable, match="track.weights_path"):
        run_stage(track_stage, tmp_path / "t2", recording={"id": "rec-c"}, ingest=FakeEntry({}), rectify=rect,
                  segment=seg, num_points=20, backend="cotracker")


def test_hands2d_stage_names_the_missing_weights(tmp_path):
    from stages.hands2d import hands2d as hands2d_stage
    from stereo_fixtures import FakeEntry, run_stage

    kp = np.full((2, 1, 21, 2), 10.0, np.float32)
    ingest = FakeEntry({"hands2d": kp, "hands2d_score": np.ones((2, 1), np.float32),
                        "rgb_cam": np.zeros((2, 20, 20, 3), np.uint8)}, {"cameras": ["cam"]}, {"hands2d": {"cameras": ["cam"]}})
    with pytest.raises(BackendUnavailable, match="hands2d.weights_path"):
        run_stage(hands2d_stage, tmp_path / "h", recording={"id": "scene-h"}, ingest=ingest, backend="hamer")
    with pytest.raises(ValueError, match="hands2d.backend='openpose': must be one of .*'mediapipe'"):
        run_stage(hands2d_stage, tmp_path / "h2", recording={"id": "scene-h"}, ingest=ingest, backend="openpose")


def test_cotracker_reads_a_views_lazy_grey_frames(tmp_path, checkout):
    """In scene the track stage hands over the RGB-D view's GreyFrames (decoded one index at a
    time, no slicing): the adapter must read it frame by frame."""
    from aina_pipe.perception.views import GreyFrames

    tracker = _cotracker(tmp_path, checkout)
    rgb = np.stack([np.full((24, 40, 3), 10 * t, np.uint8) for t in range(6)])
    tracks, visible = tracker.track(GreyFrames(rgb), np.array([[5.0, 6.0]], np.float32), 2)
    assert tracks.shape == (6, 1, 2) and np.isnan(tracks[:2]).all() and np.isfinite(tracks[2:]).all()
    video = sys.modules["cotracker.predictor"].CALLS[-1]["video"]
    assert video.shape[1] == 4 and float(video[0, 0].max()) == 20.0
