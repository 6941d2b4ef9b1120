"""hands2d: 2D right-hand keypoints per view of an in-scene recording (per in-scene recording).

Outputs: keypoints (T, V, 21, 2) float32 px (Aria landmark order; NaN = not detected in that
view), score (T, V) confidence. Backend ``recording``: the detector output stored with the
recording (ingest's hands2d), with detections below ``min_score`` dropped. HaMeR and MediaPipe
adapters over local weights are not written yet.
"""
from __future__ import annotations


def hands2d(recording, ingest, out, *, backend: str = "recording", min_score: float = 0.3):
    import numpy as np

    rid = recording["id"]
    if backend != "recording":
        raise ValueError(f"recording {rid}: unknown hands2d backend {backend!r} (available: recording)")
    if "hands2d" not in ingest:
        raise ValueError(f"recording {rid}: the recording carries no 2D hand detections (hands2d)")
    kp = np.asarray(ingest["hands2d"], dtype=np.float32).copy()
    score = np.asarray(ingest["hands2d_score"], dtype=np.float32)
    kp[score < min_score] = np.nan
    cams = ingest.array_attrs("hands2d").get("cameras") or ingest.attrs.get("cameras")
    out.write("keypoints", kp, frame="image", units="px", cameras=cams, order="aria-21", missing="nan")
    out.write("score", score, cameras=cams)
    out.set_attrs(backend=backend, cameras=cams, detections_per_view=[int(x) for x in (score >= min_score).sum(0)])
