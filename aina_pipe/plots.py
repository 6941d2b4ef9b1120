"""Figures as PNG files, drawn with matplotlib's Agg backend (no display, no pyplot state):
training curves, success per dataset variant beside the paper's numbers, per-episode progress.
Colours are the Okabe-Ito palette (readable for colour-blind readers and in print)."""
from __future__ import annotations

import math
from pathlib import Path

BLUE, ORANGE, GREEN, VERMILION, GREY = "#0072B2", "#E69F00", "#009E73", "#D55E00", "#8c8c8c"


def _figure(width_in: float, height_in: float, columns: int = 1):
    """A figure on an Agg canvas and its axes (one per column)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, columns, squeeze=False)[0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, list(axes)


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path


def _finite(value) -> float:
    return math.nan if value is None else float(value)


def training_curves(history: list[dict], path: Path) -> Path:
    """Writes train/val loss (log scale) and val ADE/FDE (cm) per epoch to ``path``."""
    fig, (loss, error) = _figure(10, 4, columns=2)
    epochs = [row["epoch"] for row in history]
    panels = ((loss, "loss (normalised MSE)", (("train_loss", "train", BLUE), ("val_loss", "validation", ORANGE))),
              (error, "validation error (cm)", (("val_ade_cm", "ADE", GREEN), ("val_fde_cm", "FDE", VERMILION))))
    for ax, ylabel, series in panels:
        for key, label, colour in series:
            values = [_finite(row.get(key)) for row in history]
            if any(math.isfinite(v) for v in values):
                ax.plot(epochs, values, marker="o" if len(epochs) < 30 else None, ms=3, color=colour, label=label)
        ax.set_xlabel("epoch")
        ax.set_ylabel(ylabel)
        if ax.lines:
            ax.legend()
    if any(v > 0 for line in loss.lines for v in line.get_ydata() if math.isfinite(v)):
        loss.set_yscale("log")
    fig.suptitle("training")
    return _save(fig, path)


def success_by_variant(rows: list[dict], task: str, path: Path) -> Path:
    """Writes the simulated success rate of each ablation row (``row``, ``successes``, ``n``,
    ``rate``, ``wilson_95`` or ``error``) with its Wilson 95 % interval, beside the paper's
    real-robot rate (``paper``), to ``path``."""
    fig, (ax,) = _figure(10, 4.5)
    width = 0.38
    for i, r in enumerate(rows):
        if "error" in r:
            ax.text(i - width / 2, 2, "failed", ha="center", va="bottom", rotation=90, color=VERMILION)
        else:
            lo, hi = r["wilson_95"]
            rate = 100 * r["rate"]
            ax.bar(i - width / 2, rate, width, color=BLUE, label="simulation (Wilson 95%)" if i == 0 else None)
            ax.errorbar(i - width / 2, rate, yerr=[[rate - 100 * lo], [100 * hi - rate]], color="black", capsize=4)
            ax.text(i - width / 2, 100 * hi + 2, f"{r['successes']}/{r['n']}", ha="center", va="bottom", fontsize=9)
        if r.get("paper") is not None:
            ax.bar(i + width / 2, 100 * r["paper"], width, color=GREY, hatch="//", edgecolor="white",
                   label="paper (real robot)")
            ax.text(i + width / 2, 100 * r["paper"] + 2, f"{100 * r['paper']:.0f}%", ha="center", va="bottom",
                    fontsize=9)
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    ax.legend(unique.values(), unique.keys(), loc="upper right")
    ax.set_xticks(range(len(rows)), [r["row"] for r in rows], rotation=15, ha="right")
    ax.set_ylim(0, 112)
    ax.set_ylabel("success (%)")
    ax.set_title(f"{task}: success per training-data variant")
    return _save(fig, path)


def episode_progress(progress, success, path: Path, *, dt: float, title: str) -> Path:
    """Writes each episode's task progress over time (E, S; NaN after it ended) and its best
    progress, coloured by success (E,), to ``path``."""
    import numpy as np
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator

    progress = np.asarray(progress, float)
    success = np.asarray(success, bool)
    fig, (over_time, best) = _figure(11, 4, columns=2)
    t = np.arange(progress.shape[1]) * dt
    for e in range(progress.shape[0]):
        over_time.plot(t, progress[e], color=GREEN if success[e] else ORANGE, lw=1, alpha=0.7)
    over_time.set_xlabel("time (s)")
    over_time.set_ylabel("task progress")
    over_time.set_title("progress over each episode")
    peak = np.nan_to_num(np.nanmax(np.where(np.isfinite(progress), progress, -np.inf), axis=1, initial=-np.inf),
                         nan=0.0, neginf=0.0)
    best.bar(np.arange(len(peak)), peak, color=[GREEN if s else ORANGE for s in success])
    best.set_xlabel("episode")
    best.xaxis.set_major_locator(MaxNLocator(integer=True))
    best.set_ylabel("best progress")
    best.set_title(f"best progress per episode ({int(success.sum())}/{len(success)} succeeded)")
    for ax in (over_time, best):
        ax.set_ylim(min(0.0, float(np.nanmin(progress, initial=0.0))) - 0.02, max(1.0, float(peak.max(initial=0))) + 0.05)
    over_time.legend(handles=[Patch(color=GREEN, label="success"), Patch(color=ORANGE, label="failure")],
                     loc="upper left")
    fig.suptitle(title)
    return _save(fig, path)
