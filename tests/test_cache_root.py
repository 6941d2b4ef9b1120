"""gc and the other commands act only inside a real cache directory and never leave it."""
import json
import os
import time

from aina_pipe.engine.layout import CacheLayout


def _old(path):
    """Backdate `path` by two hours (past any grace period)."""
    t = time.time() - 7200
    os.utime(path, (t, t), follow_symlinks=False)


def _refused(proc, name):
    """The command failed as a user error naming `name`, without a traceback."""
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert str(name) in proc.stderr and "Traceback" not in proc.stderr


def test_gc_never_follows_a_symlink_inside_the_cache(toy, tmp_path):
    toy.run_json("ingest")
    outside = tmp_path / "outside"
    (outside / "ab" / "keep").mkdir(parents=True)
    (outside / "ab" / "keep" / "f").write_text("precious")
    (outside / "g").write_text("precious")
    (toy.cache / "staging").mkdir(exist_ok=True)
    (toy.cache / "objects" / "linked").symlink_to(outside)
    (toy.cache / "staging" / "linked").symlink_to(outside)
    _old(toy.cache / "staging" / "linked")
    gc = toy.aina("gc", "--grace", "0")
    assert (outside / "ab" / "keep" / "f").read_text() == "precious" and (outside / "g").exists()
    assert (toy.cache / "objects" / "linked").is_symlink() and (toy.cache / "staging" / "linked").is_symlink()
    assert str(toy.cache / "objects" / "linked") in gc.stdout and "symlink" in gc.stdout


def test_gc_refuses_a_directory_with_only_staging(toy, tmp_path):
    d = tmp_path / "d"
    (d / "staging" / "p").mkdir(parents=True)
    _old(d / "staging" / "p")
    _refused(toy.aina("gc", "--grace", "0", f"cache.dir={d}", check=False), d)
    assert (d / "staging" / "p").is_dir()


def test_gc_refuses_a_directory_whose_objects_are_not_entries(toy, tmp_path):
    d = tmp_path / "d"
    album = d / "objects" / "photos" / "2024" / "album"
    album.mkdir(parents=True)
    (album / "img.jpg").write_bytes(b"jpeg")
    _old(album)
    _refused(toy.aina("gc", "--grace", "0", f"cache.dir={d}", check=False), d)
    assert (album / "img.jpg").exists()


def test_an_empty_cache_dir_is_an_error_not_the_project_root(toy):
    (toy.root / "staging" / "p").mkdir(parents=True)
    _old(toy.root / "staging" / "p")
    _refused(toy.aina("gc", "--grace", "0", "cache.dir=", check=False), "cache.dir")
    assert (toy.root / "staging" / "p").is_dir()


def test_a_cache_dir_that_is_a_file_is_an_error(toy, tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("not a cache")
    _refused(toy.aina("gc", "--grace", "0", f"cache.dir={f}", check=False), f)
    _refused(toy.aina("run", "ingest", f"cache.dir={f}", check=False), f)
    assert f.read_text() == "not a cache"


def test_a_run_writes_the_marker_and_an_older_cache_is_adopted(toy):
    toy.run_json("ingest")
    marker = toy.cache / CacheLayout.MARKER
    assert json.loads(marker.read_text())["format"] == 1
    marker.unlink()  # as an older aina-pipe left it: valid entries, no marker
    assert toy.aina("gc", "--grace", "0").returncode == 0 and marker.is_file()


def test_a_ref_that_is_not_a_ref_is_skipped_not_a_crash(toy):
    toy.run_json("ingest")
    refs = toy.cache / "refs" / "demo" / "ingest"
    for name, body in {"num": "5", "text": '"key"', "list": '["key"]', "nokey": '{"key": 3}'}.items():
        (refs / f"{name}.json").write_text(body)
    for args in (("status",), ("gc", "--grace", "0", "--dry-run")):
        proc = toy.aina(*args, check=False)
        assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
