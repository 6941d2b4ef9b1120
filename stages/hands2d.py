"""hands2d: 2D right-hand keypoints per view of an in-scene recording (per in-scene recording).

Outputs: keypoints (T, V, 21, 2) float32 px (Aria landmark order; NaN = not detected in that
view), score (T, V) confidence; detections below ``min_score`` are dropped. Backends:
``recording`` — the detector output stored with the recording (ingest's hands2d: the simulator's,
or a real recording's optional hands2d.csv); ``mediapipe`` — MediaPipe's hand landmarker on each
view's RGB frames, from the models inside the wheel (aina_pipe.perception.mediapipe_hands; the
person's right hand, its handedness score as the confidence); ``auto`` — ``recording`` when the
recording carries detections, else ``mediapipe``; ``hamer`` — HaMeR from local weights
(aina_pipe.perception.neural.HamerHandDetector: ``weights_path``, ``code_path``, ``data_path``)
inside right-hand boxes: the bounding box of the recording's detections (or of MediaPipe's when
it has none), grown by ``box_margin`` (HaMeR's crop then scales it by its rescale factor 2, as its
demo does), with those detections' scores.
"""
from __future__ import annotations

BACKENDS = ("auto", "recording", "mediapipe", "hamer")


def hands2d(recording, ingest, out, *, backend: str, min_score: float, weights_path: str | None, code_path: str | None,
            data_path: str | None, box_margin: float):
    import numpy as np

    rid = recording["id"]
    if backend not in BACKENDS:
        raise ValueError(f"recording {rid}: unknown hands2d backend {backend!r} (available: {', '.join(BACKENDS)})")
    cams = (ingest.array_attrs("hands2d").get("cameras") if "hands2d" in ingest else None) or ingest.attrs.get("cameras")
    stored = "hands2d" in ingest
    if backend == "recording" and not stored:
        raise ValueError(f"recording {rid}: the recording carries no 2D hand detections (hands2d): "
                         f"use hands2d.backend=mediapipe (or auto)")
    extra = {}
    if stored and backend != "mediapipe":
        kp = np.asarray(ingest["hands2d"], dtype=np.float32).copy()
        score = np.asarray(ingest["hands2d_score"], dtype=np.float32).copy()
        source = "recording"
    else:
        kp, score, version = _mediapipe(ingest, cams, f"hands2d.backend={backend}"
                                        + (" (hand boxes, the recording has no detections)" if backend == "hamer" else ""))
        source, extra = "mediapipe", {"mediapipe_version": version}
    kp[score < min_score] = np.nan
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
        extra["boxes_from"] = source
    out.write("keypoints", kp, frame="image", units="px", cameras=cams, order="aria-21", missing="nan")
    out.write("score", score, cameras=cams)
    out.set_attrs(backend=backend if backend != "auto" else source, cameras=cams,
                  detections_per_view=[int(x) for x in (score >= min_score).sum(0)], **extra)


def _mediapipe(ingest, cams, setting: str):
    """MediaPipe's right hand in every view's RGB frames: (T, V, 21, 2) px, (T, V) scores, version."""
    import numpy as np

    from aina_pipe.perception.mediapipe_hands import MediaPipeHands

    detector = MediaPipeHands(setting=setting)
    T = len(ingest["timestamps_ns"])
    kp = np.full((T, len(cams), 21, 2), np.nan, np.float32)
    score = np.zeros((T, len(cams)), np.float32)
    try:
        for v, c in enumerate(cams):
            frames = ingest[f"rgb_{c}"]
            for t in range(T):
                kp[t, v], score[t, v] = detector.hand(np.asarray(frames[t]), "right")
    finally:
        detector.close()
    return kp, score, detector.version
