"""Where the data shared beside the project lives (the real Aria samples under ``data/aria``):
``$AINA_SHARED_DIR``, else the folder ``shared`` next to the checkout. A clone kept elsewhere
sets the variable."""
from __future__ import annotations

import os
from pathlib import Path

SHARED_DIR_ENV = "AINA_SHARED_DIR"
GEN2_SAMPLE_VRS = ("gen2", "aria_gen2_unit_test_sequence.vrs")  # the Gen 2 sample, under data/aria


def shared_dir() -> Path:
    """The shared data folder: ``$AINA_SHARED_DIR``, else ``<checkout>/../shared``."""
    env = os.environ.get(SHARED_DIR_ENV)
    return Path(env).expanduser() if env else Path(__file__).resolve().parents[3] / "shared"


def aria_sample(*parts: str) -> Path:
    """A path under the shared real Aria samples, ``<shared>/data/aria/<parts>``."""
    return shared_dir().joinpath("data", "aria", *parts)
