"""The local cache and a remote answer the tier interface the same way: keys, has_entry,
read_manifest, withdraw and gc, on an entry published locally and uploaded."""
from __future__ import annotations

import json

import pytest

from aina_pipe.engine.remote import RemoteCorrupt, RemoteTier
from aina_pipe.engine.store import Store
from aina_pipe.engine.tier import Tier

KEY = "ab" + "0" * 62
OTHER = "cd" + "1" * 62


def _local_entry(tmp_path) -> Store:
    store = Store(tmp_path / "cache")
    staging = store.new_staging_dir()
    (staging / "x").mkdir()
    (staging / "x" / "c.0").write_bytes(b"some bytes")
    store.seal(staging, {"stage": "smooth", "key": KEY})
    assert store.publish(staging, "smooth", KEY)
    return store


@pytest.fixture(params=["local", "remote"])
def tier(request, tmp_path) -> tuple[Tier, Store]:
    store = _local_entry(tmp_path)
    if request.param == "local":
        return store, store
    remote = RemoteTier(f"file://{tmp_path / 'remote'}", timeout_s=10.0)
    assert remote.upload("smooth", KEY, store) > 0
    return remote, store


def test_both_tiers_answer_for_a_published_entry(tier):
    t, store = tier
    assert isinstance(t, Tier) and t.display
    assert t.keys("smooth") == {KEY} and t.keys("other") == set()
    assert t.has_entry("smooth", KEY) and not t.has_entry("smooth", OTHER)
    m = t.read_manifest("smooth", KEY)
    assert m == store.read_manifest("smooth", KEY) and m["key"] == KEY and "x/c.0" in m["files"]
    assert t.read_manifest("smooth", OTHER) is None


def test_a_withdrawn_entry_is_gone_from_the_tier(tier):
    t, _ = tier
    t.withdraw("smooth", KEY, "test")
    assert not t.has_entry("smooth", KEY) and t.read_manifest("smooth", KEY) is None
    assert KEY not in t.keys("smooth")


def test_gc_removes_an_entry_no_run_can_use(tier):
    t, _ = tier
    t.withdraw("smooth", KEY, "test")
    removed = t.gc(grace_seconds=0, dry_run=False)
    assert removed and all(len(r) == 3 for r in removed)
    assert t.gc(grace_seconds=0, dry_run=True) == []


def test_a_remote_manifest_that_fails_its_checksum_is_corrupt(tmp_path):
    store = _local_entry(tmp_path)
    remote = RemoteTier(f"file://{tmp_path / 'remote'}", timeout_s=10.0)
    remote.upload("smooth", KEY, store)
    path = tmp_path / "remote" / "objects" / "smooth" / KEY[:2] / KEY / "manifest.json"
    m = json.loads(path.read_text())
    path.write_text(json.dumps({**m, "host": "elsewhere"}))
    with pytest.raises(RemoteCorrupt, match="fails its checksum"):
        remote.read_manifest("smooth", KEY)
