"""Integrity on every read: damaged entries raise on the read path, show as damaged in
status and runs (stat-only), are set aside and recomputed to the same output."""
import json

import numpy as np
import pytest

from aina_pipe.engine.store import CorruptEntry, Store


def _flip(path, at=None):
    data = bytearray(path.read_bytes())
    data[len(data) // 2 if at is None else at] ^= 0xFF
    path.write_bytes(bytes(data))


def _flip_json(path):
    _flip(path, path.read_bytes().index(b'"shape"') + 2)  # same size, no longer valid utf-8


def _chunk(d, array):
    return next(p for p in (d / array / "c").rglob("*") if p.is_file())


DAMAGE = {  # (entry dir, array) -> None
    "flipped byte in a compressed chunk": lambda d, a: _flip(_chunk(d, a)),
    "truncated chunk": lambda d, a: _chunk(d, a).write_bytes(_chunk(d, a).read_bytes()[:-9]),
    "appended bytes": lambda d, a: _chunk(d, a).write_bytes(_chunk(d, a).read_bytes() + b"\0" * 8),
    "deleted chunk": lambda d, a: _chunk(d, a).unlink(),
    "garbage manifest": lambda d, a: (d / "manifest.json").write_bytes(b"\x00not json{"),
    "damaged zarr.json": lambda d, a: _flip_json(d / a / "zarr.json"),
}
SAME_SIZE = {"flipped byte in a compressed chunk", "damaged zarr.json"}  # no stat can see these before a read


def _key(toy, stage="lift", item="rec-0"):
    return json.loads((toy.cache / "refs" / "demo" / stage / f"{item}.json").read_text())["key"]


def _read_all(store, stage, key):
    entry = store.open_entry(stage, key)
    return {name: np.asarray(entry[name]) for name in entry.keys()}


def _state(toy, stage="lift", item="rec-0"):
    entries = json.loads(toy.aina("status", "--json").stdout)["entries"]
    return next(e for e in entries if e["stage"] == stage and e["item"] == item)["state"]


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_damage_raises_on_read_shows_in_status_and_is_recomputed(toy, kind):
    toy.run_json()
    store, key = Store(toy.cache), _key(toy)
    d = store.layout.entry_dir("lift", key)
    before = _read_all(store, "lift", key)
    DAMAGE[kind](d, "points")
    assert _state(toy) == ("cached" if kind in SAME_SIZE else "damaged")
    with pytest.raises(CorruptEntry) as err:
        _read_all(store, "lift", key)
    assert f"lift/{key[:12]}" in str(err.value) and str(d) in str(err.value)
    assert kind == "garbage manifest" or "points" in str(err.value)
    assert _state(toy) == "damaged"  # the read set it aside
    assert (store.layout.quarantine_dir("lift", key)).is_dir() and not d.exists()
    summary = toy.run_json()
    assert ("lift", "rec-0") in toy.executed(summary)
    assert [(x["stage"], x["item"]) for x in summary["damaged"]] == [("lift", "rec-0")]
    after = _read_all(store, "lift", key)
    assert before.keys() == after.keys() and all(np.array_equal(before[k], after[k]) for k in before)
    assert _state(toy) == "cached" and toy.executed(toy.run_json()) == set()


@pytest.mark.parametrize("kind", sorted(set(DAMAGE) - SAME_SIZE))
def test_a_cached_run_names_a_damaged_entry_and_recomputes_it(toy, kind):
    toy.run_json()
    key = _key(toy, "pool", "demo")
    DAMAGE[kind](Store(toy.cache).layout.entry_dir("pool", key), "centroids")
    out = toy.aina("run").stdout
    assert f"damaged pool[demo] (key {key[:12]})" in out and "recomputed" in out, out
    assert "all 13 entries cached" in toy.aina("run").stdout
    assert "quarantined" in toy.aina("gc", "--grace", "0").stdout


def test_a_damaged_input_fails_the_stage_that_reads_it_naming_the_entry(toy):
    from aina_pipe.engine.job import open_inputs

    toy.run_json()
    store, key = Store(toy.cache), _key(toy, "smooth")
    _flip(store.layout.entry_dir("smooth", key) / "points/c/0/0/0")
    smooth = open_inputs(store, {"smooth": ["one", "smooth", key]})["smooth"]
    with pytest.raises(CorruptEntry, match=f"smooth/{key[:12]}.*'points'.*crc32c"):
        np.asarray(smooth["points"])[0]


def test_show_checks_every_file_and_names_the_damaged_chunk(toy):
    toy.run_json()
    key = _key(toy)
    _flip(_chunk(Store(toy.cache).layout.entry_dir("lift", key), "points"))
    proc = toy.aina("show", "lift", "rec-0", check=False)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert f"lift/{key[:12]}" in line and "file points/c/" in line
    assert "fails its checksum" in line and _state(toy) == "damaged"


def _write(store, key, data, **writer_args):
    from aina_pipe.engine.writer import EntryWriter

    staging = store.new_staging_dir()
    w = EntryWriter(staging, **writer_args)
    w.write("x", data)
    written = w.finish()
    store.seal(staging, {"stage": "s", "key": key, "record": {}, "arrays": w.arrays, "attrs": {}}, written)
    store.publish(staging, "s", key)
    return store.layout.entry_dir("s", key)


@pytest.mark.parametrize("codec", ["auto", "none"])
def test_entries_written_without_the_checksum_codec_still_read(tmp_path, codec):
    data = np.arange(600, dtype=np.float32).reshape(20, 30)
    store = Store(tmp_path / "c")
    d = _write(store, "ab" * 32, data, codec=codec, checksums=False)  # as entries were written before
    assert "crc32c" not in (d / "x/zarr.json").read_text()
    assert np.array_equal(store.open_entry("s", "ab" * 32)["x"][:], data)


@pytest.mark.parametrize("codec", ["auto", "none"])
def test_every_chunk_carries_a_crc32c_that_zarr_checks(tmp_path, codec):
    data = np.random.default_rng(0).random((5, 64, 64)).astype(np.float32)
    store = Store(tmp_path / "c")
    d = _write(store, "cd" * 32, data, codec=codec)
    assert json.loads((d / "x/zarr.json").read_text())["codecs"][-1] == {"name": "crc32c"}
    assert store.verify_entry("s", "cd" * 32) == [] and np.array_equal(store.open_entry("s", "cd" * 32)["x"][:], data)
    _flip(_chunk(d, "x"), at=7)
    with pytest.raises(CorruptEntry, match="crc32c"):
        store.open_entry("s", "cd" * 32)["x"][:]


def test_the_fast_manifest_checksum_is_the_canonical_one():
    """The cached path checks manifests from their bytes; it must agree with keys.canonical on any JSON."""
    import math

    from hypothesis import given, settings, strategies as st

    from aina_pipe.engine.store import _manifest_checksum_of, manifest_checksum

    leaves = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5) \
        | st.sampled_from([1.0, -0.0, 2.0**63, 1e16, math.inf, -math.inf, math.nan])
    values = st.recursive(leaves, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                                                               max_size=4), max_leaves=20)

    @settings(max_examples=300, deadline=None)
    @given(st.dictionaries(st.text(max_size=4), values, max_size=5))
    def agree(body):
        raw = json.dumps({**body, "checksum": "x"}, indent=1, sort_keys=True).encode()
        assert _manifest_checksum_of(raw) == manifest_checksum(json.loads(raw))

    agree()
