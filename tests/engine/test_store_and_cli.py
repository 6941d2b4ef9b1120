"""Store layout safety, gc, and the read-only CLI commands (show, ls, history, status, inspect)."""
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from aina_pipe.engine.layout import CacheLayout, InvalidName
from aina_pipe.engine.store import Store
from aina_pipe.viz.session import read_rrd, read_rrd_column


@pytest.mark.parametrize("name", ["../etc", "a/b", "..", ".hidden", "", "x" * 200, "a\\b", "-rf", "a..b"])
def test_names_that_could_escape_the_cache_are_refused(tmp_path, name):
    layout = CacheLayout(tmp_path)
    with pytest.raises(InvalidName):
        layout.ref_path("demo", "stage", name)
    with pytest.raises(InvalidName):
        layout.entry_dir(name, "ab" * 32)


def test_keys_must_be_hex(tmp_path):
    with pytest.raises(InvalidName):
        CacheLayout(tmp_path).entry_dir("stage", "../../" + "a" * 58)


def test_gc_honours_refs_grace_and_dry_run(toy):
    toy.run_json()
    for offset in (0.1, 0.2, 0.3, 0.4):  # refs keep 4 earlier keys: the default-offset lift/pool entries stay
        toy.run_json(f"lift.offset={offset}")
    assert "would remove 0 item" in toy.aina("gc", "--grace", "0", "--dry-run").stdout
    toy.run_json("lift.offset=0.9")  # now the default-offset entries (4 lift + 1 pool) are unreachable
    store = Store(toy.cache)
    n_before = len(list(store.iter_entries()))
    dry = toy.aina("gc", "--grace", "0", "--dry-run").stdout
    assert dry.count("unreachable from refs") == 5 and len(list(store.iter_entries())) == n_before
    assert "removed 0 item" in toy.aina("gc").stdout  # default grace (1 h) protects fresh entries
    toy.aina("gc", "--grace", "0")
    assert len(list(store.iter_entries())) == n_before - 5
    assert toy.executed(toy.run_json("lift.offset=0.9")) == set()
    assert toy.executed(toy.run_json("lift.offset=0.4")) == set()
    assert toy.aina("verify").returncode == 0


def test_show_ls_history_and_status(toy):
    toy.run_json()
    show = toy.aina("show", "lift", "rec-0").stdout
    assert "centroid" in show and "(12, 40, 3)" in show and "world" in show and '"offset": 0.5' in show
    manifest = json.loads(toy.aina("show", "lift", "rec-0", "--json").stdout)
    assert manifest["arrays"]["points"]["attrs"] == {"frame": "world", "units": "m"}
    assert manifest["record"]["inputs"]["smooth"] == json.loads(
        (toy.cache / "refs/demo/smooth/rec-0.json").read_text())["key"]
    # show follows the overrides, not whichever entry was written last
    toy.run_json("lift.offset=0.9")
    assert '"offset": 0.5' in toy.aina("show", "lift", "rec-0").stdout
    assert '"offset": 0.9' in toy.aina("show", "lift", "rec-0", "lift.offset=0.9").stdout
    other = toy.aina("show", "lift", "rec-0", "lift.offset=0.7")
    assert '"offset": 0.9' in other.stdout and "not computed for the current code and params" in other.stderr
    toy.run_json()
    ls = toy.aina("ls").stdout.splitlines()
    assert len(ls) == 13 and any(line.startswith("demo/pool/demo") for line in ls)
    hist = json.loads(toy.aina("history", "smooth", "--json").stdout)
    assert len(hist) == 4 and all(r["status"] == "done" and r["peak_rss_mb"] > 10 for r in hist)
    status = toy.aina("status").stdout
    assert "cached 13" in status
    stale = json.loads(toy.aina("status", "--json", "smooth.window=5").stdout)
    states = {(e["stage"], e["item"]): e["state"] for e in stale["entries"]}
    assert states[("ingest", "rec-0")] == "cached" and states[("smooth", "rec-0")] == "stale"
    assert states[("pool", "demo")] == "stale"


def test_stage_timings_go_to_the_manifest_and_show_not_into_the_entrys_files(toy):
    toy.edit("toystages/smooth.py", "    out.set_attrs(window=window)", "    out.set_attrs(window=window)\n"
             "    out.set_timings(wall_s=time.perf_counter())")
    toy.run_json()
    key = json.loads((toy.cache / "refs/demo/smooth/rec-0.json").read_text())["key"]
    entry = toy.cache / "objects/smooth" / key[:2] / key
    assert json.loads((entry / "manifest.json").read_text())["timings"]["stage"]["wall_s"] > 0
    assert "wall_s" not in (entry / "zarr.json").read_text()
    assert 'timings {"wall_s": ' in toy.aina("show", "smooth", "rec-0").stdout


def test_inspect_writes_an_rrd_with_the_entry_and_its_upstream(toy, tmp_path):
    rrd = tmp_path / "lift.rrd"
    proc = toy.aina("inspect", "lift", "rec-1", "--out", str(rrd))
    out = proc.stdout
    assert str(rrd) in out and "rerun" in out and "?url=rerun%2Bhttp%3A%2F%2F" in out
    assert "requires migration" not in proc.stderr  # an application id rerun takes as it is
    from rerun.chunk import RrdReader

    (rec,) = RrdReader(rrd).recordings()
    assert rec.application_id.startswith("aina-") and rec.application_id.endswith("-lift")
    entities = read_rrd(rrd)
    assert {"/lift/rec-1/points", "/lift/rec-1/inputs/smooth/points"} <= set(entities)
    assert any("Points3D" in c for c in entities["/lift/rec-1/points"])
    logged = read_rrd_column(rrd, "/lift/rec-1/points", "positions")
    import zarr

    ref = json.loads((toy.cache / "refs/demo/lift/rec-1.json").read_text())
    stored = zarr.open_group(str(toy.cache / "objects/lift" / ref["key"][:2] / ref["key"]), mode="r")["points"][:]
    assert len(logged) == stored.shape[0]
    np.testing.assert_allclose(logged[3], stored[3])


def test_stage_writer_rejects_bad_outputs(toy):
    toy.edit("toystages/pool.py", 'return {"centroids"', 'return ["not", "a", "dict"]\n    return {"centroids"')
    summary = toy.run_json(expect_rc=1)
    err = next(o["error"] for o in summary["outcomes"] if o["stage"] == "pool")
    assert "pool[demo] returned list" in err


def test_ledger_is_parquet_and_records_failures(toy):
    toy.run_json("smooth.fail_items=[rec-2]", expect_rc=1)
    import pyarrow.parquet as pq

    files = list((toy.cache / "ledger").glob("*.parquet"))
    assert len(files) == 1
    rows = pq.read_table(files[0]).to_pylist()
    failed = [r for r in rows if r["status"] == "failed"]
    assert [(r["stage"], r["item"]) for r in failed] == [("smooth", "rec-2")] and "on purpose" in failed[0]["error"]
    assert all(r["host"] and r["seconds"] >= 0 for r in rows)


def test_compose_memo_is_invalidated_by_a_registry_edit(toy):
    toy.run_json()
    reg = toy.root / "data_registry/demo.yaml"
    reg.write_text(reg.read_text() + "  - {id: rec-3, role: wild, path: raw/rec-0.npy}\n")
    summary = toy.run_json()
    assert ("ingest", "rec-3") in toy.executed(summary)
    # rec-3 has the same raw content as rec-0 but another registry record: its own key
    keys = {(o["stage"], o["item"]): o["key"] for o in summary["outcomes"]}
    assert keys[("ingest", "rec-3")] != keys[("ingest", "rec-0")]


def test_staging_of_a_dead_process_is_collected_but_a_live_one_never(tmp_path):
    import subprocess
    import sys

    store = Store(tmp_path / "c")
    live = store.new_staging_dir()  # held by this (live) process
    code = ("import sys; from aina_pipe.engine.store import Store; d = Store(sys.argv[1]).new_staging_dir(); "
            "(d / 'junk').write_bytes(b'x' * 100); print(d)")
    dead = Path(subprocess.run([sys.executable, "-c", code, str(tmp_path / "c")], capture_output=True, text=True,
                               check=True).stdout.strip())
    old = time.time() - 7200
    for d in (live, dead):
        os.utime(d, (old, old))
    removed = store.gc(grace_seconds=3600)
    assert [(r, p) for r, p, _ in removed] == [("staging leftover", dead)] and not dead.exists()
    assert live.exists() and not Path(f"{dead}.lock").exists()
    assert store.gc(grace_seconds=0) == [] and live.exists()


def test_gc_during_a_long_stream_does_not_break_the_entry(toy):
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", "run", "-q", "smooth.sleep_s=0.1", "--items", "rec-0"],
                            cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list((toy.cache / "staging").glob("*/points")):
        time.sleep(0.02)
    toy.aina("gc", "--grace", "0")
    assert proc.wait(timeout=120) == 0
    assert toy.aina("verify").returncode == 0
    summary = toy.run_json("lift", "smooth.sleep_s=0.1", "--items", "rec-0")
    assert {o["status"] for o in summary["outcomes"]} <= {"cached", "done"} and not summary["corrupt"]


def test_a_leftover_entry_without_manifest_does_not_block_publishing(toy):
    toy.run_json()
    ref = json.loads((toy.cache / "refs/demo/smooth/rec-0.json").read_text())
    (toy.cache / "objects/smooth" / ref["key"][:2] / ref["key"] / "manifest.json").unlink()
    summary = toy.run_json("smooth", "--items", "rec-0")
    assert toy.executed(summary) == {("smooth", "rec-0")}
    assert (toy.cache / "objects/smooth" / ref["key"][:2] / ref["key"] / "manifest.json").is_file()
    assert toy.executed(toy.run_json("lift.offset=0.3")) >= {("lift", "rec-0")}


def test_a_missing_chunk_is_an_error_not_zeros(toy):
    from aina_pipe.engine.store import CorruptEntry

    toy.run_json()
    ref = json.loads((toy.cache / "refs/demo/smooth/rec-1.json").read_text())
    entry = Store(toy.cache).open_entry("smooth", ref["key"])
    arr = entry["points"]
    next((entry.path / "points").rglob("c/*/*/*")).unlink()
    with pytest.raises(CorruptEntry, match="missing"):
        arr[:]


def test_env_interpolation_is_never_served_stale_from_the_compose_memo(toy):
    toy.edit("pipeline.yaml", "      scale: 1.0", "      scale: ${oc.decode:${oc.env:TOY_SCALE,1.0}}")
    toy.env["TOY_SCALE"] = "2.0"
    a = json.loads(toy.aina("status", "--json").stdout)
    toy.env["TOY_SCALE"] = "3.0"
    b = json.loads(toy.aina("status", "--json").stdout)
    key = lambda s: next(e["key"] for e in s["entries"] if e["stage"] == "ingest" and e["item"] == "rec-0")  # noqa: E731
    assert key(a) != key(b)


def test_file_outputs_are_checksummed_and_published(tmp_path):
    from aina_pipe.engine.writer import EntryWriter

    store = Store(tmp_path / "c")
    staging = store.new_staging_dir()
    w = EntryWriter(staging)
    d = w.files("recording")
    (d / "sub").mkdir()
    (d / "sub" / "a.csv").write_text("x,y\n1,2\n")
    w.write("n", np.arange(3))
    written = w.finish()
    key = "fa" * 32
    store.seal(staging, {"stage": "sim", "key": key, "record": {}, "arrays": w.arrays, "file_dirs": w.file_dirs,
                         "attrs": {}}, written)
    store.publish(staging, "sim", key)
    entry = store.open_entry("sim", key)
    assert (entry.files("recording") / "sub" / "a.csv").read_text() == "x,y\n1,2\n"
    assert "recording/sub/a.csv" in entry.manifest["files"] and store.verify_entry("sim", key) == []
    (entry.files("recording") / "sub" / "a.csv").write_text("x,y\n1,3\n")
    assert any("a.csv" in p for p in store.verify_entry("sim", key))
    with pytest.raises(KeyError):
        entry.files("nope")


@pytest.mark.parametrize("codec, compressed", [("auto", True), ("none", False)])
def test_codec_auto_compresses_float_sensor_arrays_losslessly(tmp_path, codec, compressed):
    """Disparity-like floats (1/16-px steps, NaN holes) shrink several-fold under `auto`, stay raw
    under `none`, and read back bit for bit either way."""
    from aina_pipe.engine.writer import EntryWriter

    rng = np.random.default_rng(0)
    d = np.cumsum(np.sign(rng.normal(size=(8, 128, 128))), axis=2).astype(np.float32) / 16 + 40  # 1/16-px steps
    d[:, :, :30] = np.nan
    store = Store(tmp_path / "c")
    staging = store.new_staging_dir()
    w = EntryWriter(staging, codec=codec)
    w.write("disparity", d)
    written = w.finish()
    on_disk = sum(p.stat().st_size for p in (staging / "disparity").rglob("*") if p.is_file())
    key = "ab" * 32
    store.seal(staging, {"stage": "disparity", "key": key, "record": {}, "arrays": w.arrays, "file_dirs": w.file_dirs,
                         "attrs": {}}, written)
    store.publish(staging, "disparity", key)
    back = np.asarray(store.open_entry("disparity", key)["disparity"])
    assert np.array_equal(back, d, equal_nan=True)
    assert (on_disk < 0.5 * d.nbytes) if compressed else (on_disk >= d.nbytes)


def test_an_unknown_executor_is_one_line_naming_it(toy):
    proc = toy.aina("run", "executor.name=ray", check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == "aina run: unknown executor.name 'ray'; available: local, dask"
