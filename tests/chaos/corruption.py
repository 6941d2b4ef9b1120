"""Corruption probes: damage one published entry and check the read path notices (a read names the
entry, or `status` / a cached `run` reports it) and the next run recomputes it — not `verify`."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from sandbox import Sandbox, has_traceback, parse_json

READ_ALL = """
import sys
import numpy as np
from aina_pipe.engine.store import Store
store = Store(sys.argv[1])
entry = store.open_entry(sys.argv[2], sys.argv[3])
for name in entry.keys():
    np.asarray(entry[name][...]).sum()
"""


def _entry_dir(sb: Sandbox, stage: str, item: str) -> tuple[str, Path]:
    ref = json.loads((sb.cache / "refs" / "demo" / stage / f"{item}.json").read_text())
    return ref["key"], sb.cache / "objects" / stage / ref["key"][:2] / ref["key"]


def _first_chunk(d: Path) -> Path:
    return sorted(p for p in d.rglob("*") if p.is_file() and "/c/" in p.as_posix())[0]


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])


def _append(path: Path) -> None:
    path.write_bytes(path.read_bytes() + b"\0" * 16)


DAMAGE = {  # name -> (what it does to an entry directory)
    "flipped byte in a compressed chunk": lambda d: _flip(_first_chunk(d)),
    "truncated chunk": lambda d: _truncate(_first_chunk(d)),
    "bytes appended to a chunk": lambda d: _append(_first_chunk(d)),
    "missing chunk": lambda d: _first_chunk(d).unlink(),
    "garbage manifest": lambda d: (d / "manifest.json").write_text("{not json"),
    "an array's zarr.json damaged": lambda d: _flip(sorted(d.glob("*/zarr.json"))[0]),
    "manifest deleted": lambda d: (d / "manifest.json").unlink(),
}


def _read_fails_naming_it(sb: Sandbox, stage: str, key: str) -> tuple[bool, bool]:
    """(a Python read of every array ends in CorruptEntry naming the entry, it ended in another error)."""
    proc = subprocess.run([sys.executable, "-c", READ_ALL, str(sb.cache), stage, key], cwd=sb.root, env=sb.env,
                          capture_output=True, text=True, timeout=60)
    last = (proc.stderr.strip().splitlines() or [""])[-1]
    named = last.startswith("aina_pipe.engine.store.CorruptEntry: ") and f"{stage}/{key[:12]}" in last
    return named, proc.returncode != 0 and not named


def _status_names_it(sb: Sandbox, stage: str, item: str, *extra: str) -> tuple[bool, subprocess.CompletedProcess]:
    """(`aina status --json` shows the entry as damaged, the status process)."""
    proc = sb.aina("status", "--json", *extra)
    entries = (parse_json(proc.stdout) or {}).get("entries", [])
    return any(e["stage"] == stage and e["item"] == item and e["state"] == "damaged" for e in entries), proc


def damage_probe(kind: str, stage: str = "pool", item: str = "demo", codec: str | None = None):
    def probe(sb: Sandbox, reference) -> dict:
        import numpy as np

        extra = [f"cache.codec={codec}"] if codec else []
        if codec:  # the codec is not part of the key: a cache written with it from the start
            shutil.rmtree(sb.cache)
            sb.run_json(*extra)
        key, d = _entry_dir(sb, stage, item)
        DAMAGE[kind](d)
        status_named, status = _status_names_it(sb, stage, item, *extra)  # before the read sets it aside
        read_named, read_other_error = _read_fails_naming_it(sb, stage, key)
        rerun = sb.aina("run", "--json", *extra)
        summary = parse_json(rerun.stdout) or {}
        recomputed = any(o["stage"] == stage and o["item"] == item and o["status"] == "done"
                         for o in summary.get("outcomes", []))
        if not recomputed:  # a run that found it only on reading: the one after recomputes it
            summary = parse_json(sb.aina("run", "--json", *extra).stdout) or {}
            recomputed = any(o["stage"] == stage and o["item"] == item and o["status"] == "done"
                             for o in summary.get("outcomes", []))
        output = sb.pooled()
        same = output is not None and np.array_equal(output, reference)
        run_named = bool(summary.get("corrupt") or summary.get("damaged"))
        detected = read_named or status_named or run_named
        problems = [t for c, t in ((not detected, "nothing on the read path noticed"),
                                   (not recomputed, "the next runs did not recompute it"),
                                   (not same, "the output after recovery differs"),
                                   (sb.aina("verify", "--keep").returncode != 0, "verify still finds damage")) if c]
        how = ", ".join(w for w, c in (("read", read_named), ("status", status_named), ("run", run_named)) if c)
        return {"survived": not problems, "lost": 0 if same else 1,
                "traceback": read_other_error or has_traceback(status.stderr, rerun.stderr),
                "note": "; ".join(problems) or f"caught by: {how}"}
    return probe


def downstream_probe(sb: Sandbox, reference) -> dict:
    """A flipped byte in smooth[rec-0], read by lift when its params change."""
    key, d = _entry_dir(sb, "smooth", "rec-0")
    _flip(_first_chunk(d))
    rerun = sb.aina("run", "--json", "lift.offset=0.7")
    summary = parse_json(rerun.stdout) or {}
    redone = any(o["stage"] == "smooth" and o["item"] == "rec-0" and o["status"] == "done"
                 for o in summary.get("outcomes", []))
    ok = summary.get("outcomes") and all(o["status"] in ("done", "cached") for o in summary["outcomes"])
    problems = [t for c, t in ((not redone, "smooth[rec-0] was not recomputed"),
                               (not ok, "the run did not complete")) if c]
    return {"survived": not problems, "lost": 0, "traceback": has_traceback(rerun.stderr),
            "note": "; ".join(problems) or "caught by: the downstream read"}


def probes() -> list[tuple[str, object]]:
    out = [(f"{kind} (pool, nothing reads it)", damage_probe(kind)) for kind in DAMAGE]
    out.append(("flipped byte in an uncompressed chunk (cache.codec=none)",
                damage_probe("flipped byte in a compressed chunk", codec="none")))
    out.append(("flipped byte in smooth, read by lift", downstream_probe))
    return out
