"""The tier interface: one place entries live, in the cache layout

    objects/<stage>/<key[:2]>/<key>/…files…, manifest.json   (the manifest is written last)

The local cache (`store.Store`) and a remote (`remote.RemoteTier`) are both tiers, so the runner
and the `aina status | gc | cache` commands ask either the same questions. Moving an entry
between them is the remote's job (`RemoteTier.fetch` into a store, `RemoteTier.upload` from
one): every file is checked against the manifest's size and crc32c on the way in.
"""
from __future__ import annotations

from abc import ABC, abstractmethod


class Tier(ABC):
    """An entry store. `display` says where it is in messages (credentials shown as `***`)."""

    display: str

    @abstractmethod
    def keys(self, stage: str) -> set[str]:
        """Keys of the stage's published entries."""

    @abstractmethod
    def has_entry(self, stage: str, key: str) -> bool:
        """Whether (stage, key) has a published manifest (its files are not looked at)."""

    @abstractmethod
    def read_manifest(self, stage: str, key: str) -> dict | None:
        """The entry's manifest when its checksum holds; None when there is none (the local tier
        also answers None for a damaged one, the remote raises RemoteCorrupt)."""

    @abstractmethod
    def withdraw(self, stage: str, key: str, reason: str = "") -> None:
        """Take a damaged entry out of the tier, so that the next run recomputes it."""

    @abstractmethod
    def gc(self, *, grace_seconds: float, dry_run: bool) -> list[tuple]:
        """Remove what no run can use any more, older than the grace period:
        (reason, path, bytes) of each thing removed (dry: removable)."""
