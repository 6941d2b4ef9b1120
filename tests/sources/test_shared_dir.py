"""Where the shared real data is: $AINA_SHARED_DIR, else `shared` beside the checkout."""
from pathlib import Path

from aina_pipe.sources.shared import GEN2_SAMPLE_VRS, aria_sample, shared_dir
from conftest import REPO


def test_the_shared_data_follows_the_variable_else_sits_beside_the_checkout(monkeypatch, tmp_path):
    monkeypatch.setenv("AINA_SHARED_DIR", str(tmp_path))
    assert shared_dir() == tmp_path
    assert aria_sample(*GEN2_SAMPLE_VRS) == tmp_path / "data/aria/gen2/aria_gen2_unit_test_sequence.vrs"
    monkeypatch.delenv("AINA_SHARED_DIR")
    assert shared_dir() == Path(REPO).resolve().parent / "shared"
