"""The public entry point for users who bring their own model."""
from __future__ import annotations


class DatasetUnavailable(RuntimeError):
    """The pipeline could not produce the requested training set (the message says why)."""


def open_dataset(task: str = "toaster", variant: str = "aina", split: str = "train", *, preset: str | None = None,
                 overrides: list[str] | tuple = (), jobs: int = 1, augment: bool | None = None, torch: bool = True):
    """The training windows of ``task`` / ``variant`` / ``split`` ("train" or "val") straight from
    the cache, computing whatever is missing first (simulation included, on a fresh machine).

    Returns a ``torch.utils.data.Dataset`` of dicts (``obs_objects`` (To, N, 3), ``obs_mask``
    (N,), ``obs_fingertips`` (To, 5, 3), ``target_fingertips`` (Tp, 5, 3); robot base frame, m),
    augmented in the training split (``augment`` overrides; call ``set_epoch`` every epoch), or
    with ``torch=False`` the same windows as numpy (:class:`~aina_pipe.dataset.torch_dataset.WindowArrays`).
    ``overrides`` are the CLI's (e.g. ``["augment.num_points=256"]``).
    """
    from aina_pipe.dataset.torch_dataset import WindowArrays, as_torch_dataset
    from aina_pipe.engine.project import Context

    ctx = Context([f"task={task}", f"variant={variant}", *([f"preset={preset}"] if preset else []), *overrides])
    summary = ctx.build("augment", jobs=jobs)
    entry = ctx.entry("augment")
    if summary.failed or entry is None:
        msgs = "; ".join(f"{f.stage}[{f.item}]: {f.error}" for f in summary.failed[:5]) if summary.failed else ""
        raise DatasetUnavailable(f"task {task!r}, variant {variant!r}: the training set could not be built"
                                 + (f" ({msgs})" if msgs else ""))
    arrays = WindowArrays(entry, split, augment=augment)
    return as_torch_dataset(arrays) if torch else arrays
