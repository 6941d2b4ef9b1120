"""Neural perception backends over local weights: CoTracker 3 (track), Grounded-SAM 2 (segment),
HaMeR (hands2d). Nothing is ever downloaded.

Each adapter mirrors the classical implementation it can replace (same call, shapes, dtypes,
units) and, like :class:`~aina_pipe.perception.backends.FoundationStereoMatcher`, checks its
weights, its model's code checkout (put on ``sys.path``) and torch up front, raising
:class:`~aina_pipe.perception.backends.BackendUnavailable` naming the setting to fix. Weights are
read with ``torch.load(weights_only=True)``; a checkpoint that also pickles other objects is
refused with the one-line conversion that extracts its tensors. CUDA is used when present.
Importing this module is cheap (torch and the model code are imported by the constructors).

Coordinates: pixels (u, v) = (x, y) of the image given, pixel centres at integers.
"""
from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np

from aina_pipe.perception.backends import BackendUnavailable, require_file, require_torch

# HaMeR's 21 joints are in OpenPose hand order (MANO's 16 joints reordered by its
# ``mano_to_openpose`` map, plus 5 fingertip vertices):
#   0 wrist, 1-4 thumb CMC, MCP, IP, tip, 5-8 index MCP, PIP, DIP, tip, 9-12 middle,
#   13-16 ring, 17-20 pinky (each MCP, PIP, DIP, tip).
# Aria's landmarks (aina_pipe.sources.aria.HAND_LANDMARK_NAMES) name each finger point by the
# bone that STARTS at it: *_proximal = the MCP joint (start of the proximal phalanx),
# *_intermediate = PIP, *_distal = DIP; on the thumb, whose metacarpal plays the proximal
# role, thumb_intermediate = MCP and thumb_distal = IP (aina_pipe/sim/hand.py). The thumb CMC
# (OpenPose 1) has no Aria landmark; Aria's palm_center (20) has no OpenPose joint and is
# derived as the simulator defines it (:func:`aria_from_openpose`).
ARIA_FROM_OPENPOSE: tuple[int, ...] = (
    4, 8, 12, 16, 20,   # 0-4 fingertips thumb, index, middle, ring, pinky
    0,                  # 5 wrist
    2, 3,               # 6 thumb_intermediate = thumb MCP, 7 thumb_distal = thumb IP
    5, 6, 7,            # 8-10 index_proximal / intermediate / distal = index MCP, PIP, DIP
    9, 10, 11,          # 11-13 middle MCP, PIP, DIP
    13, 14, 15,         # 14-16 ring MCP, PIP, DIP
    17, 18, 19,         # 17-19 pinky MCP, PIP, DIP
)
OPENPOSE_WRIST = 0
OPENPOSE_FINGER_MCPS: tuple[int, ...] = (5, 9, 13, 17)  # index, middle, ring, pinky

COTRACKER3_OFFLINE_WINDOW = 60  # the scaled offline model's window (upstream hubconf)


def aria_from_openpose(joints: np.ndarray) -> np.ndarray:
    """(..., 21, D) joints in OpenPose hand order -> (..., 21, D) float32 in Aria's landmark order;
    palm_center = midpoint of the wrist and the mean of the four finger MCPs."""
    joints = np.asarray(joints, np.float32)
    out = np.empty(joints.shape, np.float32)
    out[..., :20, :] = joints[..., ARIA_FROM_OPENPOSE, :]
    mcp_mean = joints[..., OPENPOSE_FINGER_MCPS, :].mean(axis=-2)
    out[..., 20, :] = 0.5 * (joints[..., OPENPOSE_WRIST, :] + mcp_mean)
    return out


def _put_on_sys_path(code: Path) -> None:
    if str(code) not in sys.path:
        sys.path.insert(0, str(code))


def _tensors_only(backend: str, setting: str, path: Path, extract: str) -> BackendUnavailable:
    """The refusal of a checkpoint that pickles more than tensors, with the one-off conversion
    (``extract``: what to keep of the loaded checkpoint ``c``)."""
    return BackendUnavailable(
        f"{backend}: {setting}={path} pickles more than tensors, which is never loaded here (torch.load "
        f"weights_only=True). From the trusted file, extract its weights once, in the model's own environment: "
        f"python -c \"import torch; c = torch.load('{path}', weights_only=False); "
        f"torch.save({extract}, 'weights.pt')\" and set {setting} to weights.pt")


class CoTrackerTracker:
    """CoTracker 3 offline (Karaev et al.), a drop-in for :class:`~aina_pipe.perception.track.LKTracker`.

    weights_path: ``scaled_offline.pth`` (a state dict); code_path: a checkout of
    facebookresearch/co-tracker (the folder holding ``cotracker/``). The clip from the query frame
    on is tracked at once (``CoTrackerPredictor``, no backward tracking) in CoTracker's own
    resolution; its visibility is the predictor's (occlusion probability thresholded upstream,
    0.9 for the offline model).
    """

    def __init__(self, weights_path: str | None, code_path: str | None):
        backend = "track.backend=cotracker"
        ckpt = require_file(backend, "track.weights_path", weights_path,
                            "a CoTracker 3 offline checkpoint (scaled_offline.pth)")
        code = require_file(backend, "track.code_path", code_path,
                            "a checkout of facebookresearch/co-tracker (the folder holding cotracker/)")
        torch = require_torch(backend)
        _put_on_sys_path(code)
        try:
            from cotracker.predictor import CoTrackerPredictor
        except ImportError as exc:
            raise BackendUnavailable(f"track.code_path={code_path}: cannot import CoTracker ({exc})") from None
        predictor = CoTrackerPredictor(checkpoint=None, offline=True, v2=False, window_len=COTRACKER3_OFFLINE_WINDOW)
        state = torch.load(ckpt, map_location="cpu", weights_only=True)
        predictor.model.load_state_dict(state.get("model", state))
        self._device = "cuda" if torch.cuda.is_available() else "cpu"
        self._predictor = predictor.to(self._device).eval()
        self._torch = torch

    def track(self, frames, queries: np.ndarray, t0: int = 0, groups: np.ndarray | None = None, hand=None):
        """frames: (T, H, W) uint8 grey; queries (N, 2) px (u, v) in frame ``t0``. Returns tracks
        (T, N, 2) float32 px (CoTracker's estimate where occluded; NaN before t0) and visible
        (T, N) bool (False before t0). ``groups`` and ``hand`` are accepted for LKTracker's
        interface; CoTracker tracks all points jointly and infers occlusion itself."""
        torch = self._torch
        T = frames.shape[0]
        N = len(queries)
        # frame by frame: a view's frames may be a lazy reader that decodes one index at a time
        clip = torch.as_tensor(np.stack([np.asarray(frames[t]) for t in range(t0, T)]),
                               device=self._device).float()                               # (T - t0, H, W)
        video = clip[:, None].expand(-1, 3, -1, -1)[None]                                 # (1, T - t0, 3, H, W), 0..255
        q = torch.zeros((1, N, 3), dtype=torch.float32, device=self._device)              # (t, x, y), t in the clip
        q[0, :, 1:] = torch.as_tensor(np.asarray(queries, np.float32), device=self._device)
        with torch.no_grad():
            pred_tracks, pred_visibility = self._predictor(video, queries=q, backward_tracking=False)
        tracks = np.full((T, N, 2), np.nan, np.float32)
        visible = np.zeros((T, N), bool)
        tracks[t0:] = pred_tracks[0].float().cpu().numpy()
        visible[t0:] = pred_visibility[0].cpu().numpy()
        return tracks, visible


class GroundedSam2Segmenter:
    """Grounded-SAM 2: a Grounding DINO box per text prompt, then the SAM 2 mask inside it.

    code_path: a checkout of IDEA-Research/Grounded-SAM-2 (the folder holding ``sam2/`` and
    ``grounding_dino/groundingdino/``); gdino_weights_path: e.g. ``groundingdino_swint_ogc.pth``
    with gdino_config its model config (a .py file; relative to code_path or absolute);
    sam2_weights_path: e.g. ``sam2.1_hiera_large.pt`` with sam2_config its Hydra config name
    inside the ``sam2`` package (e.g. ``configs/sam2.1/sam2.1_hiera_l.yaml``). Each prompt is its
    own caption; its best box is the most confident one above ``box_threshold``.
    """

    def __init__(self, *, code_path: str | None, gdino_weights_path: str | None, sam2_weights_path: str | None,
                 gdino_config: str = "grounding_dino/groundingdino/config/GroundingDINO_SwinT_OGC.py",
                 sam2_config: str = "configs/sam2.1/sam2.1_hiera_l.yaml",
                 box_threshold: float = 0.35, text_threshold: float = 0.25):
        backend = "segment.backend=grounded_sam2"
        gdino_ckpt = require_file(backend, "segment.gdino_weights_path", gdino_weights_path,
                                  "Grounding DINO weights (e.g. groundingdino_swint_ogc.pth)")
        sam2_ckpt = require_file(backend, "segment.sam2_weights_path", sam2_weights_path,
                                 "SAM 2 weights (e.g. sam2.1_hiera_large.pt)")
        code = require_file(backend, "segment.code_path", code_path,
                            "a checkout of IDEA-Research/Grounded-SAM-2 (the folder holding sam2/ and grounding_dino/)")
        gdino_cfg = code / gdino_config
        if not gdino_cfg.exists():
            raise BackendUnavailable(f"{backend}: segment.gdino_config={gdino_config}: {gdino_cfg} does not exist "
                                     f"(Grounding DINO's model config, matching segment.gdino_weights_path)")
        if not (code / "sam2" / sam2_config).exists():
            raise BackendUnavailable(f"{backend}: segment.sam2_config={sam2_config}: no such config in "
                                     f"{code / 'sam2'} (a Hydra config name inside the sam2 package, matching "
                                     f"segment.sam2_weights_path)")
        torch = require_torch(backend)
        _put_on_sys_path(code)
        try:
            import grounding_dino.groundingdino.datasets.transforms as gdino_transforms
            from grounding_dino.groundingdino.util.inference import load_model, predict
            from sam2.build_sam import build_sam2
            from sam2.sam2_image_predictor import SAM2ImagePredictor
        except ImportError as exc:
            raise BackendUnavailable(f"segment.code_path={code_path}: cannot import Grounded-SAM 2 ({exc})") from None
        self._device = "cuda" if torch.cuda.is_available() else "cpu"
        try:  # load_model's torch.load is weights_only by default since torch 2.6
            self._gdino = load_model(str(gdino_cfg), str(gdino_ckpt), device=self._device)
        except pickle.UnpicklingError:
            raise _tensors_only(backend, "segment.gdino_weights_path", gdino_ckpt, "{'model': c['model']}") from None
        self._sam = SAM2ImagePredictor(build_sam2(sam2_config, str(sam2_ckpt), device=self._device))
        # Grounding DINO's own inference preprocessing (as its load_image): shorter side 800, ImageNet normalisation
        self._gdino_input = gdino_transforms.Compose([
            gdino_transforms.RandomResize([800], max_size=1333),
            gdino_transforms.ToTensor(),
            gdino_transforms.Normalize([0.485, 0.456, 0.406], [0.229, 0.224, 0.225]),
        ])
        self._predict_boxes = predict
        self._torch = torch
        self.box_threshold = box_threshold
        self.text_threshold = text_threshold

    def segment(self, image_rgb: np.ndarray, prompts: list[str]):
        """image_rgb (H, W, 3) uint8; one mask per prompt. Returns masks (K, H, W) bool, scores (K,)
        float32 (Grounding DINO's box confidence) and boxes (K, 4) float32 xyxy px (clipped to the
        image). A prompt with no box above ``box_threshold`` raises SegmentationError naming it."""
        from PIL import Image

        from aina_pipe.perception.segment import SegmentationError

        H, W = image_rgb.shape[:2]
        gdino_image, _ = self._gdino_input(Image.fromarray(image_rgb), None)
        self._sam.set_image(image_rgb)
        masks = np.zeros((len(prompts), H, W), bool)
        scores = np.zeros(len(prompts), np.float32)
        boxes = np.zeros((len(prompts), 4), np.float32)
        for k, prompt in enumerate(prompts):
            cxcywh, confidence, _ = self._predict_boxes(model=self._gdino, image=gdino_image, caption=prompt,
                                                        box_threshold=self.box_threshold,
                                                        text_threshold=self.text_threshold, device=self._device)
            if len(confidence) == 0:
                raise SegmentationError(f"Grounding DINO found no box for prompt {prompt!r} above "
                                        f"box_threshold={self.box_threshold}")
            best = int(confidence.argmax())
            cx, cy, w, h = cxcywh[best].tolist()                      # normalised to the image
            box = np.array([(cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H])
            boxes[k] = np.clip(box, 0, [W, H, W, H])
            scores[k] = float(confidence[best])
            mask, _, _ = self._sam.predict(box=boxes[k], multimask_output=False)   # (1, H, W)
            masks[k] = mask[0].astype(bool)
        return masks, scores, boxes


class HamerHandDetector:
    """HaMeR (Pavlakos et al.) right-hand 2D keypoints in each image, inside a hand box given per image.

    HaMeR regresses a MANO hand from a crop around a hand box; its demo finds the boxes with a
    person detector + ViTPose, which this adapter does not use (none needs to be installed): the
    caller passes the boxes (e.g. from the recording's own detections or its 3D hand projected).
    weights_path: HaMeR's weights as plain tensors (its ``hamer.ckpt`` is a Lightning checkpoint
    that pickles its config: the error says how to extract them once); code_path: a checkout of
    geopavlakos/hamer (the folder holding ``hamer/``); data_path: HaMeR's ``_DATA`` folder, with
    ``hamer_ckpts/model_config.yaml`` and ``data/`` (``mano_mean_params.npz`` and
    ``mano/MANO_RIGHT.pkl``, the latter from the MANO website after registering).
    """

    def __init__(self, weights_path: str | None, code_path: str | None, data_path: str | None, *,
                 rescale_factor: float = 2.0, batch_size: int = 8):
        backend = "hands2d.backend=hamer"
        ckpt = require_file(backend, "hands2d.weights_path", weights_path,
                            "HaMeR's weights as plain tensors (extracted from hamer.ckpt)")
        code = require_file(backend, "hands2d.code_path", code_path,
                            "a checkout of geopavlakos/hamer (the folder holding hamer/)")
        data = require_file(backend, "hands2d.data_path", data_path,
                            "HaMeR's _DATA folder (hamer_ckpts/model_config.yaml, data/mano/MANO_RIGHT.pkl)")
        config = data / "hamer_ckpts" / "model_config.yaml"
        if not config.exists():
            raise BackendUnavailable(f"{backend}: hands2d.data_path={data_path}: {config} is missing "
                                     f"(it ships with HaMeR's demo data)")
        torch = require_torch(backend)
        _put_on_sys_path(code)
        try:
            from hamer.configs import get_config
            from hamer.datasets.vitdet_dataset import ViTDetDataset
            from hamer.models import HAMER
        except ImportError as exc:
            raise BackendUnavailable(f"hands2d.code_path={code_path}: cannot import HaMeR ({exc})") from None
        cfg = get_config(str(config), update_cachedir=False)
        cfg.defrost()
        # what hamer.models.load_hamer does, with MANO found under data_path instead of ./_DATA
        for key in ("MODEL_PATH", "MEAN_PARAMS"):
            cfg.MANO[key] = str(data / cfg.MANO[key])
        if cfg.MODEL.BACKBONE.TYPE == "vit" and "BBOX_SHAPE" not in cfg.MODEL:
            cfg.MODEL.BBOX_SHAPE = [192, 256]
        cfg.MODEL.BACKBONE.pop("PRETRAINED_WEIGHTS", None)   # training-time backbone init, not shipped
        cfg.freeze()
        mano = Path(cfg.MANO.MODEL_PATH)                     # smplx takes the folder or the file
        mano = mano if mano.suffix == ".pkl" else mano / "MANO_RIGHT.pkl"
        if not mano.exists():
            raise BackendUnavailable(f"{backend}: {mano} is missing: the MANO right-hand model (MANO_RIGHT.pkl, from "
                                     f"https://mano.is.tue.mpg.de after registering) belongs under hands2d.data_path")
        try:
            state = torch.load(ckpt, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError:
            raise _tensors_only(backend, "hands2d.weights_path", ckpt, "c['state_dict']") from None
        model = HAMER(cfg, init_renderer=False)
        result = model.load_state_dict(state.get("state_dict", state), strict=False)
        learned = [k for k in result.missing_keys if k.startswith(("backbone.", "mano_head."))]
        if learned:
            raise BackendUnavailable(f"{backend}: hands2d.weights_path={weights_path} lacks {len(learned)} of HaMeR's "
                                     f"weights (e.g. {learned[0]}): not a HaMeR checkpoint")
        self._device = "cuda" if torch.cuda.is_available() else "cpu"
        self._model = model.to(self._device).eval()
        self._cfg = cfg
        self._dataset = ViTDetDataset
        self._torch = torch
        self.rescale_factor = rescale_factor
        self.batch_size = batch_size

    def detect(self, images, boxes: np.ndarray | None):
        """images: T (H, W, 3) uint8 RGB; boxes (T, 4) float xyxy px of the right hand in each,
        a NaN row where there is none. Returns keypoints (T, 21, 2) float32 px in Aria's landmark
        order (NaN where no box) and score (T,) float32: 1 where HaMeR ran, 0 where no box
        (HaMeR gives no confidence of its own)."""
        torch = self._torch
        if boxes is None:
            raise ValueError("HaMeR needs a right-hand box per image and no hand detector is configured: "
                             "pass boxes (T, 4) xyxy px, NaN rows where there is no hand")
        boxes = np.asarray(boxes, np.float32).reshape(len(images), 4)
        keypoints = np.full((len(images), 21, 2), np.nan, np.float32)
        score = np.zeros(len(images), np.float32)
        has = np.flatnonzero(np.isfinite(boxes).all(axis=1))
        if not has.size:
            return keypoints, score
        openpose = []
        for start in range(0, len(has), self.batch_size):
            # HaMeR's crops, one per image, from the BGR image as its demo reads it (cv2), right hand; one
            # batch of frames at a time, so a long recording is never copied whole
            crops = [self._dataset(self._cfg, np.ascontiguousarray(np.asarray(images[t])[:, :, ::-1]), boxes[t][None],
                                   np.ones(1, np.float32), rescale_factor=self.rescale_factor)[0]
                     for t in has[start:start + self.batch_size]]
            batch = torch.utils.data.default_collate(crops)
            batch = {k: v.to(self._device) if torch.is_tensor(v) else v for k, v in batch.items()}
            with torch.no_grad():
                out = self._model(batch)
            # pred_keypoints_2d: the crop's normalised coordinates (crop centre 0, side 1)
            kp = out["pred_keypoints_2d"][:, :21].float()
            centre = batch["box_center"].float()[:, None, :]
            side = batch["box_size"].float()[:, None, None]
            openpose.append((centre + kp * side).cpu().numpy())
        keypoints[has] = aria_from_openpose(np.concatenate(openpose))
        score[has] = 1.0
        return keypoints, score
