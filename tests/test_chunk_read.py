"""Frame reads straight from chunk files (engine/chunk_read.py): the same values, types and errors
as zarr's own read for every selection, and damage caught in every chunk a read touches."""
import numpy as np
import pytest

from aina_pipe.engine.store import CorruptEntry, Store

ARRAYS = {
    "frames": np.random.default_rng(0).normal(size=(40, 256, 256)).astype(np.float32),  # 3 chunks of 16 frames
    "table": np.random.default_rng(1).normal(size=(17, 3)),
    "ids": np.arange(11, dtype=np.int32),
    "masks": np.random.default_rng(2).integers(0, 2, (9, 5, 4)).astype(bool),
    "empty": np.zeros((0, 3), np.float32),
}
SELECTIONS = [slice(None), Ellipsis, (), slice(1, -1), slice(-3, None), slice(5, 2), slice(2, 1000), 0, -1, 8,
              100, slice(10, 35), (slice(2, 5), Ellipsis), (3, slice(None)), (1, slice(None), slice(None)), slice(None, None, 2),
              [0, 2], np.int64(1), (slice(1, 4), 2)]


def _write(store, key, arrays, codec, checksums=True):
    from aina_pipe.engine.writer import EntryWriter

    staging = store.new_staging_dir()
    w = EntryWriter(staging, codec=codec, checksums=checksums)
    for name, data in arrays.items():
        w.write(name, data)
    written = w.finish()
    store.seal(staging, {"stage": "s", "key": key, "record": {}, "arrays": w.arrays, "attrs": {}}, written)
    store.publish(staging, "s", key)
    return store.layout.entry_dir("s", key)


def _outcome(read):
    try:
        return read()
    except Exception as exc:  # both ways must fail alike
        return type(exc)


@pytest.mark.parametrize("checksums", [True, False])
@pytest.mark.parametrize("codec", ["auto", "none"])
def test_every_selection_reads_what_zarr_reads(tmp_path, codec, checksums):
    store = Store(tmp_path / "c")
    _write(store, "ab" * 32, ARRAYS, codec, checksums)
    entry = store.open_entry("s", "ab" * 32)
    for name, data in ARRAYS.items():
        array = entry[name]
        assert array._chunks is not None, name  # the writer's layout takes the chunk-file path
        for sel in SELECTIONS:
            got, want = _outcome(lambda: array[sel]), _outcome(lambda: array._target[sel])
            if isinstance(want, type):
                assert got is want, (name, sel)
                continue
            assert type(got) is type(want) and np.shape(got) == np.shape(want), (name, sel)
            assert np.asarray(got).dtype == np.asarray(want).dtype and np.array_equal(got, want), (name, sel)
        assert np.array_equal(np.asarray(array), data) and np.asarray(array, dtype=np.float64).dtype == np.float64


def _flip(path, at):
    data = bytearray(path.read_bytes())
    data[at] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("codec", ["auto", "none"])
@pytest.mark.parametrize("damage", ["flip", "truncate", "append", "delete"])
def test_damage_in_a_chunk_a_read_touches_raises_naming_it(tmp_path, codec, damage):
    store = Store(tmp_path / "c")
    d = _write(store, "cd" * 32, {"frames": ARRAYS["frames"]}, codec)
    chunk = int(np.prod(store.open_entry("s", "cd" * 32)["frames"].chunks[:1]))
    victim = d / "frames" / "c" / "1" / "0" / "0"
    assert victim.exists() and chunk < len(ARRAYS["frames"]) // 2
    size = victim.stat().st_size
    {"flip": lambda: _flip(victim, size // 2),
     "truncate": lambda: victim.write_bytes(victim.read_bytes()[:-9]),
     "append": lambda: victim.write_bytes(victim.read_bytes() + b"\0" * 8),
     "delete": victim.unlink}[damage]()
    entry = store.open_entry("s", "cd" * 32) if damage == "flip" else None  # stat checks see the rest at open
    if entry is not None:
        assert np.array_equal(entry["frames"][:chunk], ARRAYS["frames"][:chunk])  # chunk 0 is intact
        with pytest.raises(CorruptEntry) as err:
            entry["frames"][chunk + 1]  # one frame inside chunk 1
        assert "frames/c/1/0/0" in str(err.value) and "crc32c" in str(err.value)
        assert "set aside" in str(err.value) and not d.exists()
    else:
        with pytest.raises(CorruptEntry):
            store.open_entry("s", "cd" * 32)["frames"][:]


def test_the_crc_helper_is_zarrs_crc32c_and_continues():
    import google_crc32c

    from aina_pipe.engine.crc import crc32c

    data = np.random.default_rng(3).integers(0, 256, 1 << 20, dtype=np.uint8).tobytes()
    assert crc32c(data) == google_crc32c.value(data)
    assert crc32c(data[1000:], crc32c(data[:1000])) == crc32c(data)
