"""The matplotlib figures: PNGs with the data drawn in the palette's colours."""
import numpy as np
from PIL import Image

from aina_pipe import plots


def _pixels(path):
    with Image.open(path) as image:
        assert image.format == "PNG"
        return np.asarray(image.convert("RGB"))


def _share(rgb, hex_colour):
    """The fraction of pixels within a few levels of ``hex_colour``."""
    target = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])
    return float((np.abs(rgb.astype(int) - target).max(axis=2) <= 8).mean())


def test_training_curves_draw_both_losses_and_errors(tmp_path):
    history = [{"epoch": e, "train_loss": 1.0 / e, "val_loss": 1.2 / e, "val_ade_cm": 10.0 / e,
                "val_fde_cm": None if e == 3 else 20.0 / e} for e in range(1, 6)]
    rgb = _pixels(plots.training_curves(history, tmp_path / "plots" / "curves.png"))
    assert rgb.shape[1] > rgb.shape[0] > 200
    for colour in (plots.BLUE, plots.ORANGE, plots.GREEN, plots.VERMILION):
        assert _share(rgb, colour) > 1e-4, colour


def test_success_by_variant_shows_the_simulation_beside_the_paper(tmp_path):
    rows = [{"row": "AINA", "successes": 7, "n": 10, "rate": 0.7, "wilson_95": [0.4, 0.89], "paper": 0.86},
            {"row": "In-Scene Only", "successes": 0, "n": 10, "rate": 0.0, "wilson_95": [0.0, 0.28], "paper": 0.3},
            {"row": "In-The-Wild Only", "error": "train[toaster]: boom", "paper": 0.0}]
    rgb = _pixels(plots.success_by_variant(rows, "toaster", tmp_path / "ablation.png"))
    assert _share(rgb, plots.BLUE) > 0.01 and _share(rgb, plots.GREY) > 0.005


def test_episode_progress_colours_successes_and_failures(tmp_path):
    progress = np.full((4, 30), np.nan)
    progress[0, :30] = np.linspace(0, 0.9, 30)   # succeeds
    progress[1, :20] = np.linspace(0, 0.3, 20)   # fails, ends early
    progress[2, :5] = 0.1
    success = np.array([True, False, False, False])  # episode 3 crashed: no progress at all
    rgb = _pixels(plots.episode_progress(progress, success, tmp_path / "progress.png", dt=0.1, title="toaster"))
    assert _share(rgb, plots.GREEN) > 0.003 and _share(rgb, plots.ORANGE) > 0.003
