"""The progress table's time column: each stage's real time, not the ETA's 0:00:00."""
import re
import subprocess
import sys
import time

from aina_pipe.engine.progress import StageProgress, format_seconds


def test_the_final_table_shows_the_time_a_slow_stage_took(toy):
    env = {k: v for k, v in toy.env.items() if k != "CI"}  # CI turns the progress bars off
    proc = subprocess.run([sys.executable, "-m", "aina_pipe.cli", "run", "smooth.sleep_s=0.05", "-j", "1"],
                          cwd=toy.root, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    row = next(line for line in proc.stderr.splitlines() if line.startswith("smooth "))
    took = re.search(r"(\d+\.\d)s\s*$", row)
    assert took, row
    assert float(took.group(1)) >= 4 * 12 * 0.05 * 0.9  # 4 recordings x 12 frames x 0.05 s


def test_a_stage_is_timed_from_its_first_start_to_its_last_end():
    with StageProgress({"a": 2, "b": 1}, quiet=True) as progress:
        progress.cached("b", 1)
        progress.started("a", "x")
        time.sleep(0.2)
        progress.finished("a", "x", "done", None, was_running=True)
        assert "a" not in progress.took  # one item still to come
        progress.finished("a", "y", "failed", "boom", was_running=False)
    assert progress.took["a"] >= 0.2
    assert "b" not in progress.took  # nothing of it ran


def test_seconds_read_as_seconds_then_as_clock_time():
    assert format_seconds(4.31) == "4.3s"
    assert format_seconds(3725) == "1:02:05"
