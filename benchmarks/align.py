"""Alignment accuracy against the simulator's ground truth.

The true in-the-wild -> robot-base transform maps the demo's object onto the in-scene demo's:
T_gt = T_base_obj(scene) · T_world_obj(wild)^-1 (both gravity-aligned), with "obj" the object's
own frame for the toaster and the drawer, and the task frame (the fixed bowl; the toy's own
orientation means nothing) for the toy.
Errors: yaw (deg, wrapped) and translation at the demo's object centroid, |T_est c - T_gt c| (m).
Two more that need no object frame: the translation at the anchor prompt's centroid (the object
the stage registers; the toy's bowl), and the yaw against the person's standing direction (the
wild demo's "toward the user" axis mapped by T_est against the in-scene one, base -x). On the
toy these are what alignment can recover: the round bowl fixes no yaw, and the simulated person
stands at a random azimuth (±26°) about the task frame, so the task-frame yaw is not in the data.

- ``bench_alignment_method``: AINA's alignment fed with true inputs (object surface points and
  hand landmarks at the first frame) over every in-the-wild demo of each registry (default
  1 + 50): the method's own error, from how differently people start (no perception noise).
- ``bench_alignment_pipeline``: the cached `align` entries of a pipeline run (perception
  included), e.g. after `make dataset TASK=... PRESET=quick`.
Standalone: `.venv/bin/python benchmarks/align.py [--pipeline-preset quick]`.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TASKS = ("toaster", "drawer", "toy")
GT_FRAME = {"toaster": "T_world_object", "drawer": "T_world_object", "toy": "T_world_task"}


def _episode_truth(task: str, kind: str, seed: int) -> dict:
    from aina_pipe.sim import episode as E
    from stage_params import scene_layout

    from aina_pipe.geometry.align import apply_transform

    if kind == "sim_wild":
        _, ep, _ = E.wild_episode(task, seed)
        T = np.eye(4)  # Aria world
    else:  # the in-scene layout the simulate stage composes
        _, ep, T_wb = E.scene_episode(task, seed, layout=scene_layout((f"task={task}",)))
        T = np.linalg.inv(T_wb)  # -> robot base
    toward_user = T[:3, :3] @ ep.toward_user
    P, inst = ep.object_points()
    return {"T_world_obj": T @ np.asarray(ep.spec.placement[GT_FRAME[task]], float), "points": apply_transform(T, P),
            "prompt": np.asarray(inst) - 1, "landmarks": apply_transform(T, ep.hand_state(0.0)["landmarks"]),
            "toward_user": toward_user}


def _anchor_index(task: str) -> int:
    import yaml

    doc = yaml.safe_load((REPO / "data_registry" / f"{task}.yaml").read_text())
    return doc["prompts"].index(doc.get("anchor_prompt") or doc["prompts"][0])  # as the align stage picks it


def _wrap_deg(a: float) -> float:
    return math.degrees((a + math.pi) % (2 * math.pi) - math.pi)


def _errors(T_est: np.ndarray, T_gt: np.ndarray, task: str, wild: dict, scene: dict) -> tuple[float, ...]:
    """(yaw deg, translation m at the wild object centroid, translation m at the wild anchor
    centroid, yaw deg of the mapped person's direction against the in-scene person's)."""
    from aina_pipe.geometry.align import apply_transform, yaw_of

    P, anchor = wild["points"], wild["prompt"] == _anchor_index(task)
    at = lambda c: float(np.linalg.norm(apply_transform(T_est, c) - apply_transform(T_gt, c)))  # noqa: E731
    u, v = T_est[:3, :3] @ wild["toward_user"], scene["toward_user"]
    return (_wrap_deg(yaw_of(T_est[:3, :3]) - yaw_of(T_gt[:3, :3])), at(P.mean(axis=0)), at(P[anchor].mean(axis=0)),
            _wrap_deg(math.atan2(u[1], u[0]) - math.atan2(v[1], v[0])))


def _summary(rows: list[tuple[str, float, float, float, float]], doubted: dict | None = None) -> dict:
    """Medians, tails and per-demo errors; ``doubted`` (id -> the align stage's doubts): the worst
    case is also given over the demos the training set keeps (augment.drop_doubtful)."""
    doubted = doubted or {}
    yaw = np.abs([r[1] for r in rows])
    tr, tr_anchor = np.array([r[2] for r in rows]), np.array([r[3] for r in rows])
    yaw_person = np.abs([r[4] for r in rows])
    worst = int(np.argmax(yaw))
    kept = np.array([r[0] not in doubted for r in rows])
    return {"doubted": doubted,
            "kept_yaw_abs_deg_max": float(yaw[kept].max()) if kept.any() else None,
            "kept_translation_m_max": float(tr[kept].max()) if kept.any() else None,
            "kept_within_5deg_2cm": float(np.mean((yaw[kept] <= 5) & (tr[kept] <= 0.02))) if kept.any() else None,
            "n": len(rows), "yaw_abs_deg_median": float(np.median(yaw)), "yaw_abs_deg_p90": float(np.percentile(yaw, 90)),
            "yaw_abs_deg_max": float(yaw.max()), "worst": rows[worst][0],
            "translation_m_median": float(np.median(tr)), "translation_m_p90": float(np.percentile(tr, 90)),
            "translation_m_max": float(tr.max()), "within_5deg_2cm": float(np.mean((yaw <= 5) & (tr <= 0.02))),
            "anchor_translation_m_median": float(np.median(tr_anchor)),
            "anchor_translation_m_max": float(tr_anchor.max()),
            "person_yaw_abs_deg_median": float(np.median(yaw_person)),
            "person_yaw_abs_deg_max": float(yaw_person.max()),
            "per_demo": [{"id": r[0], "yaw_deg": round(r[1], 2), "translation_m": round(r[2], 4),
                          "anchor_translation_m": round(r[3], 4), "person_yaw_deg": round(r[4], 2)} for r in rows]}


def bench_alignment_method(limit: int | None = None, refine_search_deg: float = 0.0, object_fit: str = "yaw",
                           fit_prompts: str = "anchor") -> dict:
    """``refine_search_deg=0, fit_prompts="all"``: AINA's method exactly. The whole surfaces are
    known here (no view bias), so the refinement overlays them centred (``object_fit="yaw"``);
    the anchor prompt and ``align_yaw`` as the align stage reads them from the registry."""
    import yaml

    from aina_pipe.geometry.align import align_wild_to_scene

    out = {}
    for task in TASKS:
        doc = yaml.safe_load((REPO / "data_registry" / f"{task}.yaml").read_text())
        recs = doc["recordings"]
        anchor = _anchor_index(task)
        scene = next(r for r in recs if r["role"] == "in_scene")
        s = _episode_truth(task, "sim_scene", scene["seed"])
        rows = []
        for r in [r for r in recs if r["role"] == "in_the_wild"][:limit]:
            w = _episode_truth(task, "sim_wild", r["seed"])
            fit_yaw = (doc.get("align_yaw") or "objects") == "objects"
            a = align_wild_to_scene(w["points"][None], np.ones((1, len(w["points"])), bool), w["landmarks"][None],
                                    s["points"][None], np.ones((1, len(s["points"])), bool), s["landmarks"][None],
                                    centroid_frames=1, refine_search_deg=refine_search_deg if fit_yaw else 0.0,
                                    wild_fit=w["prompt"] == anchor if fit_prompts == "anchor" else None,
                                    scene_fit=s["prompt"] == anchor if fit_prompts == "anchor" else None,
                                    object_fit=object_fit, fit_yaw=fit_yaw)
            T_gt = s["T_world_obj"] @ np.linalg.inv(w["T_world_obj"])
            rows.append((r["id"], *_errors(a.T_base_world, T_gt, task, w, s)))
        out[task] = _summary(rows)
    return out


def bench_alignment_pipeline(preset: str | None = "quick", jobs: int = 2, overrides: tuple[str, ...] = (),
                             tasks: tuple[str, ...] = TASKS) -> dict:
    """Runs `align` (cached after `make dataset`) with these Hydra overrides and scores every entry."""
    from aina_pipe.engine.project import Context

    out = {}
    for task in tasks:
        ctx = Context([f"task={task}", *([f"preset={preset}"] if preset else []), *overrides])
        summary = ctx.build("align", jobs=jobs)
        scene = next(i for i, r in ctx.pipeline.recordings.items() if r["role"] == "in_scene")
        s = _episode_truth(task, "sim_scene", ctx.pipeline.recordings[scene]["seed"])
        rows, doubted = [], {}
        for rid in ctx.pipeline.items("align"):
            e = ctx.entry("align", rid)
            if e is None:
                continue
            if e.attrs.get("doubts"):
                doubted[rid] = list(e.attrs["doubts"])
            w = _episode_truth(task, "sim_wild", ctx.pipeline.recordings[rid]["seed"])
            T_gt = s["T_world_obj"] @ np.linalg.inv(w["T_world_obj"])
            rows.append((rid, *_errors(np.asarray(e["T_base_world"]), T_gt, task, w, s)))
        out[task] = _summary(rows, doubted) if rows else {"n": 0}
        out[task]["failed"] = [f"{o.stage}[{o.item}]: {o.error}" for o in summary.failed]
    return out


if __name__ == "__main__":
    import argparse
    import json
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.path.insert(0, str(REPO))
    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--pipeline-preset", default=None,
                    help="also score the cached align entries of this preset ('full' = the whole registry)")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--pipeline-only", action="store_true", help="skip the method figures (true inputs)")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for the pipeline run, e.g. align.object_fit=yaw_xy")
    args = ap.parse_args()
    tasks = tuple(args.tasks.split(","))
    res = {} if args.pipeline_only else {"method": bench_alignment_method(args.limit, fit_prompts="all"),
                                         "method_refined": bench_alignment_method(args.limit, 90.0)}
    if args.pipeline_preset:
        preset = None if args.pipeline_preset == "full" else args.pipeline_preset
        res["pipeline"] = bench_alignment_pipeline(preset, overrides=tuple(args.overrides), tasks=tasks)
    for k, v in res.items():
        for t, s in v.items():
            s = {a: b for a, b in s.items() if a != "per_demo"}
            print(k, t, json.dumps(s))
