"""train: the fingertip policy of one task and dataset variant (per task).

A vector-neuron point transformer (aina_pipe.policy) trained on the `augment` entry's training
windows (augmented, seeded per epoch) and validated on its held-out recordings. Resumable: it
checkpoints into the engine's per-key checkpoint directory, so a killed `make train` continues
where it stopped. Outputs: ``policy/policy.safetensors`` (weights, normaliser, preset; no
pickle), ``plots/training_curves.png``; arrays ``history_*`` (per epoch: train/val loss in
normalised units, val ADE/FDE in cm); attrs: the preset, parameter count, final validation
ADE/FDE against the constant-velocity baseline, the error at contact frames (``val_contact_error``:
median and bias where the held-out targets touch the object, over the whole horizon;
aina_pipe.policy.baselines), throughput; arrays ``val_contact_errors`` / ``val_contact_frames`` (each
held-out contact's error and horizon frame: `evaluate` scores the chunk it executes).
"""
from __future__ import annotations


def train(task, augment, out, *, preset: str, seed: int, max_epochs: int | None, device: str,
          preset_overrides: dict | None, checkpoint_every_s: float, threads: int):
    import time

    import numpy as np
    import torch

    from aina_pipe.dataset.torch_dataset import WindowArrays, as_torch_dataset
    from aina_pipe.policy.baselines import ade_fde_cm, constant_velocity, contact_errors, summarize_contact_errors
    from aina_pipe.policy.io import FingertipPolicy
    from aina_pipe.policy.io import save_policy
    from aina_pipe.policy.model import get_preset
    from aina_pipe.plots import training_curves
    from aina_pipe.policy.training import train_policy

    torch.set_num_threads(max(1, int(threads)))  # 2 threads ran 10x slower than 1 on a loaded 2-core machine
    a = augment.attrs
    try:
        p = get_preset(preset, n_points=int(a["num_points"]), obs_frames=int(a["obs_frames"]),
                       pred_frames=int(a["pred_frames"]), **(preset_overrides or {}))
    except (KeyError, TypeError) as exc:
        raise ValueError(f"task {task['name']}: bad policy preset {preset!r} / overrides {preset_overrides}: {exc}") from None
    train_ds = as_torch_dataset(WindowArrays(augment, "train"))
    val_ds = as_torch_dataset(WindowArrays(augment, "val"))
    n_epochs = p.epochs_for(len(train_ds)) if max_epochs is None else int(max_epochs)
    t0 = time.perf_counter()

    def report(epoch, total, row):
        el = time.perf_counter() - t0
        eta = el / max(epoch, 1) * (total - epoch)
        val = f", val ADE {row['val_ade_cm']:.2f} cm" if row.get("val_ade_cm") is not None else ""
        out.progress(epoch / total, f"epoch {epoch}/{total}, loss {row['train_loss']:.4f}{val}, ETA {eta / 60:.1f} min")
        print(f"epoch {epoch}/{total}: {row}", flush=True)

    result = train_policy(train_ds, val_ds, preset=p, seed=seed, checkpoint_dir=out.checkpoint_dir(),
                          max_epochs=n_epochs, progress=report, checkpoint_every_s=checkpoint_every_s, device=device)
    wall = time.perf_counter() - t0
    hist = result.history
    policy_path = out.files("policy") / "policy.safetensors"
    save_policy(policy_path, result.weights, result.normalizer_state, p,
                metadata={"task": task["name"], "variant": a["variant"], "seed": seed, "epochs": n_epochs})
    training_curves(hist, out.files("plots") / "training_curves.png")
    for key in ("train_loss", "val_loss", "val_ade_cm", "val_fde_cm"):
        out.write(f"history_{key}", np.array([np.nan if r.get(key) is None else r[key] for r in hist], np.float64),
                  units="cm" if key.endswith("_cm") else "normalised MSE")
    cv = contact = None
    if len(val_ds):
        arrays = val_ds.arrays
        policy = FingertipPolicy.from_file(policy_path, device="cpu")
        preds, model_preds, targets, objects, masks = [], [], [], [], []
        for i in range(len(arrays)):
            w = arrays.window(i)
            preds.append(constant_velocity(w["obs_fingertips"], p.pred_frames))
            model_preds.append(policy(w["obs_objects"], w["obs_mask"], w["obs_fingertips"]))
            targets.append(w["target_fingertips"])
            objects.append(w["obs_objects"][-1])
            masks.append(w["obs_mask"])
        cv = ade_fde_cm(np.stack(preds), np.stack(targets))
        errors, frames = contact_errors(np.stack(model_preds), np.stack(targets), np.stack(objects), np.stack(masks))
        out.write("val_contact_errors", errors.astype(np.float32), frame="robot_base", units="m",
                  meaning="predicted - target fingertip at each held-out contact")
        out.write("val_contact_frames", frames, meaning="each contact's horizon frame, 0 = the first predicted")
        contact = summarize_contact_errors(errors, frames)
    last = hist[-1] if hist else {}
    windows_trained = len(train_ds) * len(hist) if result.resumed_at_epoch is None else None  # this run's share only
    out.set_attrs(task=task["name"], variant=a["variant"], preset=p.to_json(), seed=seed, epochs=n_epochs,
                  parameters=sum(int(w.numel()) for w in result.weights.values()), train_windows=len(train_ds), val_windows=len(val_ds),
                  val_recordings=a.get("val_recordings", []), val_ade_cm=last.get("val_ade_cm"),
                  val_fde_cm=last.get("val_fde_cm"),
                  constant_velocity_ade_cm=None if cv is None else cv[0],
                  constant_velocity_fde_cm=None if cv is None else cv[1],
                  val_contact_error=contact,
                  resumed_at_epoch=result.resumed_at_epoch)
    out.set_timings(wall_s=wall, train_windows_per_s=None if windows_trained is None else windows_trained / wall,
                    threads=torch.get_num_threads())


def visualize(rec, entry, item: str = "task", augment=None):
    """The training curves (train / validation loss, validation ADE / FDE per epoch) as scalars."""
    import numpy as np
    import rerun as rr

    written = []
    for key in ("train_loss", "val_loss", "val_ade_cm", "val_fde_cm"):
        name = f"history_{key}"
        if name not in entry.keys():
            continue
        for e, v in enumerate(np.asarray(entry[name]), 1):
            if np.isfinite(v):
                rec.set_time("epoch", sequence=e)
                rec.log(f"train/{key}", rr.Scalars(float(v)))
        written.append(f"train/{key}")
    return written
