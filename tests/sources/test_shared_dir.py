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


def test_the_sample_registry_reads_its_recording_from_the_shared_folder(monkeypatch, tmp_path):
    from aina_pipe.engine.config import compose_config

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # the composed config's memo
    paths = {}
    for name in ("a", "b", "a"):  # the memo must not hand one folder's path to another
        monkeypatch.setenv("AINA_SHARED_DIR", str(tmp_path / name))
        task = compose_config(Path(REPO), ["task=aria_sample"])["task"]
        paths[name] = task["recordings"][0]["path"]
        assert paths[name] == str(tmp_path / name / "data/aria/gen2/aria_gen2_unit_test_sequence.vrs")
