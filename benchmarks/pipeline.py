"""The default tier's pipeline figures: one in-scene and one in-the-wild demo per task through the
whole pipeline (simulate → perception → align → augment → a short training → replay → an oracle
evaluation), built by the engine as `aina run evaluate` builds it, in one cold cache.

Per task: the wall time of the build and the stage time per stage (from the run's outcomes), the
segment IoU of the wild demo against the simulator's masks, the alignment errors against the true
transform, the training's windows and speed (both demos train: one wild demo leaves none to hold
out) and the oracle evaluation's success. Standalone: `.venv/bin/python benchmarks/pipeline.py [--cache-dir DIR]`.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TASKS = ("toaster", "drawer", "toy")
# the quick preset's in-scene demo and wild-000; a short training; a few oracle episodes
OVERRIDES = ("preset=quick", "exclude=[wild-001,wild-002,wild-003]", "+train.preset_overrides.steps=200",
             "evaluate.obs=oracle", "evaluate.episodes=10", "evaluate.videos=0", "evaluate.rerun_episodes=0",
             "replay.seeds=2")
TRAIN_ATTRS = ("val_ade_cm", "val_fde_cm", "train_windows", "val_windows", "epochs", "parameters")


def bench_pipeline(cache_dir: Path, tasks: tuple[str, ...] = TASKS, jobs: int = 2) -> dict:
    from align import bench_alignment_pipeline
    from perception import bench_cached_segmentation

    from aina_pipe.engine.project import Context

    overrides = (*OVERRIDES, f"cache.dir={cache_dir}")
    out = {"overrides": list(OVERRIDES), "jobs": jobs, "load_average_1min_before": os.getloadavg()[0], "tasks": {}}
    for task in tasks:
        ctx = Context([f"task={task}", *overrides])
        t = time.perf_counter()
        summary = ctx.build("evaluate", jobs=jobs)
        row = {"wall_s": round(time.perf_counter() - t, 1), "load_average_1min_after": os.getloadavg()[0],
               "executed": sum(o.status == "done" for o in summary.outcomes),
               "stage_s": _stage_seconds(summary.outcomes),
               "failed": [f"{o.stage}[{o.item}]: {o.error}" for o in summary.failed]}
        row["segment_iou"] = bench_cached_segmentation(task, overrides)["per_recording"]
        align = bench_alignment_pipeline(None, jobs=jobs, overrides=overrides, tasks=(task,))[task]
        row["alignment"] = {k: v for k, v in align.items() if k != "failed"}
        trained, evaluated = ctx.entry("train"), ctx.entry("evaluate")
        if trained is not None:
            row["train"] = {**{k: trained.attrs.get(k) for k in TRAIN_ATTRS},
                            **{k: trained.timings.get(k) for k in ("wall_s", "train_windows_per_s")}}
        if evaluated is not None:
            a = evaluated.attrs
            row["evaluate"] = {k: a.get(k) for k in ("successes", "n", "success_rate", "wilson_95", "obs")}
        out["tasks"][task] = row
    return out


def _stage_seconds(outcomes) -> dict[str, float]:
    """Seconds of work per stage, summed over the entries the run computed."""
    per: dict[str, float] = {}
    for o in outcomes:
        if o.status == "done":
            per[o.stage] = round(per.get(o.stage, 0.0) + o.seconds, 1)
    return per


if __name__ == "__main__":
    import argparse
    import json
    import tempfile

    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.path.insert(0, str(REPO))
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache-dir", default=None, help="kept afterwards (default: a temporary one)")
    ap.add_argument("--tasks", default=",".join(TASKS))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="aina-bench-pipeline-") as tmp:
        res = bench_pipeline(Path(args.cache_dir or tmp), tuple(args.tasks.split(",")))
    print(json.dumps(res, indent=1))
