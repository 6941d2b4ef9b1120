"""triangulate: the right hand's 21 landmarks in the robot base frame from the per-view 2D
keypoints (per in-scene recording), by DLT over the views.

Outputs: landmarks (T, 21, 3) float32 m (robot_base), fingertips (T, 5, 3) (thumb … pinky),
valid (T,) bool (hand triangulated in that frame), interpolated (T,) bool (filled between
neighbouring valid frames), reprojection_error (T, V, 21) px. Frames where fewer than two
views see a landmark are interpolated when the gap is at most ``max_gap_frames``, else left NaN;
a frame is valid when all five fingertips are known (measured or interpolated), otherwise it is
dropped (valid = False); both are counted in the attrs. Other landmarks may be NaN in valid frames.
"""
from __future__ import annotations


def triangulate(recording, ingest, hands2d, out, *, max_gap_frames: int, max_reprojection_px: float):
    import numpy as np

    from aina_pipe.geometry.triangulate import projection_matrix, reprojection_errors, triangulate_dlt

    rid = recording["id"]
    cams = hands2d.attrs["cameras"]
    P = np.stack([projection_matrix(np.asarray(ingest[f"K_{c}"]), np.asarray(ingest[f"T_base_{c}"])) for c in cams])
    kp = np.asarray(hands2d["keypoints"], dtype=np.float64)
    score = np.asarray(hands2d["score"], dtype=np.float64)
    T = kp.shape[0]
    L = np.full((T, 21, 3), np.nan)
    err = np.full((T, len(cams), 21), np.nan)
    for t in range(T):
        X = triangulate_dlt(P, kp[t], np.repeat(score[t][:, None], 21, 1))
        e = reprojection_errors(P, kp[t], X)
        worst = np.where(np.isfinite(e), e, -np.inf).max(axis=0)
        X[(worst > max_reprojection_px) | ~np.isfinite(X).all(axis=1)] = np.nan
        L[t], err[t] = X, e
    measured = np.isfinite(L).all(axis=2)                      # (T, 21): landmark triangulated
    tips_measured = measured[:, :5].all(axis=1)
    if not tips_measured.any():
        raise ValueError(f"recording {rid}: the hand is never seen by two views: nothing to triangulate")
    interp = np.zeros(T, bool)
    for j in range(21):  # each landmark's short gaps bridged linearly
        good = np.flatnonzero(measured[:, j])
        for a, b in zip(good[:-1], good[1:]):
            if 1 < b - a <= max_gap_frames + 1:
                w = (np.arange(a + 1, b) - a) / (b - a)
                L[a + 1:b, j] = (1 - w)[:, None] * L[a, j] + w[:, None] * L[b, j]
                if j < 5:
                    interp[a + 1:b] = True
    ok = np.isfinite(L[:, :5]).all(axis=(1, 2))                 # a usable frame has all five fingertips
    interp &= ok & ~tips_measured
    valid = tips_measured
    out.write("landmarks", L.astype(np.float32), frame="robot_base", units="m", order="aria-21", missing="nan")
    out.write("fingertips", L[:, :5].astype(np.float32), frame="robot_base", units="m",
              order=["thumb", "index", "middle", "ring", "pinky"], missing="nan")
    out.write("valid", ok)
    out.write("interpolated", interp)
    out.write("reprojection_error", err.astype(np.float32), units="px", cameras=cams)
    out.set_attrs(frame="robot_base", triangulated_frames=int(valid.sum()), interpolated_frames=int(interp.sum()),
                  dropped_frames=int((~ok).sum()), median_reprojection_px=float(np.nanmedian(err)))


def visualize(rec, entry, ingest=None, hands2d=None):
    """The triangulated hand skeleton in the robot base frame per frame, and each view's image
    with its 2D detections and the reprojected landmarks."""
    import numpy as np
    import rerun as rr

    from aina_pipe.geometry.triangulate import projection_matrix
    from aina_pipe.world.hand_topology import BONES

    L = np.asarray(entry["landmarks"])
    cams = entry.array_attrs("reprojection_error").get("cameras", [])
    written = {"robot_base/hand", "robot_base/hand/bones"}
    P = {c: projection_matrix(np.asarray(ingest[f"K_{c}"]), np.asarray(ingest[f"T_base_{c}"]))
         for c in cams} if ingest is not None else {}
    for t in range(L.shape[0]):
        rec.set_time("frame", sequence=t)
        ok = np.isfinite(L[t]).all(axis=1)
        rec.log("robot_base/hand", rr.Points3D(L[t][ok], radii=0.004))
        rec.log("robot_base/hand/bones", rr.LineStrips3D([L[t][[a, b]] for a, b in BONES if ok[a] and ok[b]]))
        for vi, c in enumerate(cams):
            if ingest is None:
                continue
            rec.log(f"views/{c}", rr.Image(np.asarray(ingest[f"rgb_{c}"][t])))
            if hands2d is not None:
                kp = np.asarray(hands2d["keypoints"][t, vi])
                rec.log(f"views/{c}/detections", rr.Points2D(kp[np.isfinite(kp).all(axis=1)], colors=[[255, 200, 0]],
                                                             radii=2.0))
            if ok.any():
                X = np.c_[L[t][ok], np.ones(ok.sum())] @ P[c].T
                rec.log(f"views/{c}/reprojected", rr.Points2D(X[:, :2] / X[:, 2:3], colors=[[0, 220, 0]], radii=1.5))
            written |= {f"views/{c}", f"views/{c}/detections", f"views/{c}/reprojected"}
    return sorted(written)
