"""A stage's checkpoint directory survives a failed (or killed) attempt at the same key and is
removed once the entry is published; progress notes reach the runner."""
import sys
import textwrap

import numpy as np

from aina_pipe.engine.job import JobSpec, run_job
from aina_pipe.engine.store import Store
from aina_pipe.engine.writer import read_progress

STAGE = textwrap.dedent('''
    import numpy as np

    def resumable(out):
        d = out.checkpoint_dir()
        done = int((d / "epochs").read_text()) if (d / "epochs").exists() else 0
        for epoch in range(done, 4):
            (d / "epochs").write_text(str(epoch + 1))
            out.progress((epoch + 1) / 4, f"epoch {epoch + 1}/4")
            if epoch == 1 and done == 0:
                raise RuntimeError("killed in epoch 2")
        out.write("resumed_from", np.array([done]))
''')


def test_checkpoint_dir_survives_a_failed_attempt_and_goes_with_the_publish(tmp_path):
    (tmp_path / "ckpt_stage.py").write_text(STAGE)
    sys.path.insert(0, str(tmp_path))
    try:
        key = "ab" * 32
        spec = JobSpec(stage="train", item="demo", task="demo", key=key, fn="ckpt_stage:resumable", params={},
                       inputs={}, context={}, wants_out=True, record={"code": {"modules": {}}},
                       cache_root=str(tmp_path / "cache"))
        store = Store(tmp_path / "cache")
        ckpt = store.layout.checkpoint_dir("train", key)
        first = run_job(spec)
        assert first.status == "failed" and "killed in epoch 2" in first.error
        assert (ckpt / "epochs").read_text() == "2" and not store.has_entry("train", key)
        assert read_progress(ckpt) == "50% epoch 2/4"
        second = run_job(spec)
        assert second.status == "done"
        entry = store.open_entry("train", key)
        assert np.asarray(entry["resumed_from"]).tolist() == [2]  # continued, not restarted
        assert not ckpt.exists()
    finally:
        sys.path.remove(str(tmp_path))
