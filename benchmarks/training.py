"""Policy validation error on the simulated tasks (the cached `train` stage, quick preset):
the model vs the same model without object points vs constant velocity, per task; the error at
the held-out contacts over the whole horizon and over the chunk the closed loop executes.
Standalone: `.venv/bin/python benchmarks/training.py [--preset quick]`."""
from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TASKS = ("toaster", "drawer", "toy")


def built_entry(ctx, stage: str):
    """(the entry of ``stage`` in ``ctx``, built if missing, None) or (None, what failed)."""
    summary = ctx.build(stage)
    entry = ctx.entry(stage)
    if summary.failed or entry is None:
        return None, "; ".join(f"{f.stage}[{f.item}]: {f.error}" for f in summary.failed)
    return entry, None


def bench_training(preset: str | None = "quick", variant: str = "aina") -> dict:
    from aina_pipe.engine.project import Context
    from aina_pipe.policy.baselines import held_out_contact_error

    out = {}
    for task in TASKS:
        row = {}
        for label, extra in (("model", []), ("no_objects", ["+train.preset_overrides.use_objects=false"])):
            ctx = Context([f"task={task}", f"variant={variant}", *([f"preset={preset}"] if preset else []), *extra])
            trained, error = built_entry(ctx, "train")
            if error is not None:
                row[label] = {"error": error}
                continue
            a = {**trained.attrs, **trained.timings}
            row[label] = {k: a.get(k) for k in ("val_ade_cm", "val_fde_cm", "val_contact_error", "train_windows",
                                                 "val_windows", "train_windows_per_s", "wall_s", "parameters", "epochs")}
            executed = ctx.cfg["stages"]["evaluate"]["params"]["execute_steps"]  # the chunk the closed loop runs
            row[label]["executed_frames"] = executed
            row[label]["val_contact_error_executed"] = held_out_contact_error(trained, executed)
            row["constant_velocity"] = {"val_ade_cm": a.get("constant_velocity_ade_cm"),
                                        "val_fde_cm": a.get("constant_velocity_fde_cm")}
        out[task] = row
    return out


if __name__ == "__main__":
    import argparse
    import json

    sys.path.insert(0, str(REPO))
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="quick")
    args = ap.parse_args()
    print(json.dumps(bench_training(args.preset), indent=1))
