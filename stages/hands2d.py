"""hands2d: 2D right-hand keypoints per view of an in-scene recording (per in-scene recording).

Outputs: keypoints (T, V, 21, 2) float32 px (Aria landmark order; NaN = not detected in that
view), score (T, V) confidence. Backends: ``recording`` — the detector output stored with the
recording (ingest's hands2d), with detections below ``min_score`` dropped; ``hamer`` — HaMeR from
local weights (aina_pipe.perception.neural.HamerHandDetector: ``weights_path``, ``code_path``,
``data_path``) on each view's RGB frames, inside right-hand boxes taken from the recording's own
detections (their keypoints' bounding box, grown by ``box_margin``; HaMeR's crop then scales it
by its rescale factor 2, as its demo does) and their scores: HaMeR needs a hand box and
no hand detector is wired in, so a recording without 2D detections cannot use it.
"""
from __future__ import annotations


def hands2d(recording, ingest, out, *, backend: str = "recording", min_score: float = 0.3,
            weights_path: str | None = None, code_path: str | None = None, data_path: str | None = None,
            box_margin: float = 0.0):
    import numpy as np

    rid = recording["id"]
    if backend not in ("recording", "hamer"):
        raise ValueError(f"recording {rid}: unknown hands2d backend {backend!r} (available: recording, hamer)")
    if "hands2d" not in ingest:
        raise ValueError(f"recording {rid}: the recording carries no 2D hand detections (hands2d)"
                         + (" to take HaMeR's hand boxes from" if backend == "hamer" else ""))
    kp = np.asarray(ingest["hands2d"], dtype=np.float32).copy()
    score = np.asarray(ingest["hands2d_score"], dtype=np.float32)
    kp[score < min_score] = np.nan
    cams = ingest.array_attrs("hands2d").get("cameras") or ingest.attrs.get("cameras")
    if backend == "hamer":
        from aina_pipe.perception.neural import HamerHandDetector

        detector = HamerHandDetector(weights_path, code_path, data_path)
        seen = np.isfinite(kp).all(axis=-1)                               # (T, V, 21)
        lo = np.where(seen[..., None], kp, np.inf).min(axis=2)           # (T, V, 2) box corners
        hi = np.where(seen[..., None], kp, -np.inf).max(axis=2)
        lo[~seen.any(axis=2)] = np.nan                                   # no detection: no box
        hi[~seen.any(axis=2)] = np.nan
        grow = box_margin * (hi - lo)
        boxes = np.concatenate([lo - grow, hi + grow], axis=-1)          # (T, V, 4) xyxy px
        for v, c in enumerate(cams):  # HaMeR has no confidence: keep the detector's, where HaMeR ran
            kp[:, v], ran = detector.detect(ingest[f"rgb_{c}"], boxes[:, v])
            score[:, v] = np.where(ran > 0, score[:, v], 0.0)
    out.write("keypoints", kp, frame="image", units="px", cameras=cams, order="aria-21", missing="nan")
    out.write("score", score, cameras=cams)
    out.set_attrs(backend=backend, cameras=cams, detections_per_view=[int(x) for x in (score >= min_score).sum(0)])
