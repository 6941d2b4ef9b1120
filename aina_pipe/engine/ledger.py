"""The run ledger: one Parquet file per run under ledger/, one row per stage
execution. Read back as one table (pyarrow is imported only here)."""
from __future__ import annotations

import time
from pathlib import Path

COLUMNS = ("run_id", "time", "task", "stage", "item", "key", "status", "published", "seconds", "peak_rss_mb", "host",
           "error", "nbytes")


class LedgerWriter:
    """Buffers a run's rows and writes them as ledger/<run_id>-<n>.parquet every `every`
    rows or `seconds`, so a run that is killed loses at most one batch."""

    def __init__(self, ledger_dir: Path, run_id: str, every: int = 64, seconds: float = 30.0):
        self.ledger_dir, self.run_id, self.every, self.seconds = ledger_dir, run_id, every, seconds
        self._rows: list[dict] = []
        self._batch = 0
        self._last = time.monotonic()

    def add(self, row: dict) -> None:
        self._rows.append(row)
        if len(self._rows) >= self.every or time.monotonic() - self._last > self.seconds:
            self.flush()

    def flush(self) -> None:
        if self._rows:
            append_rows(self.ledger_dir, f"{self.run_id}-{self._batch:04d}", self._rows)
            self._batch += 1
            self._rows = []
        self._last = time.monotonic()


def append_rows(ledger_dir: Path, run_id: str, rows: list[dict]) -> Path | None:
    if not rows:
        return None
    import pyarrow as pa
    import pyarrow.parquet as pq

    ledger_dir.mkdir(parents=True, exist_ok=True)
    table = pa.table({c: [r.get(c) for r in rows] for c in COLUMNS}, schema=pa.schema([
        ("run_id", pa.string()), ("time", pa.float64()), ("task", pa.string()), ("stage", pa.string()),
        ("item", pa.string()), ("key", pa.string()), ("status", pa.string()), ("published", pa.bool_()), ("seconds", pa.float64()),
        ("peak_rss_mb", pa.float64()), ("host", pa.string()), ("error", pa.string()), ("nbytes", pa.int64())]))
    path = ledger_dir / f"{run_id}.parquet"
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return path


def read_rows(ledger_dir: Path, stage: str | None = None) -> list[dict]:
    """All ledger rows (optionally of one stage), oldest first."""
    files = sorted(ledger_dir.glob("*.parquet")) if ledger_dir.is_dir() else []
    if not files:
        return []
    import pyarrow.parquet as pq

    rows = []
    for f in files:
        rows.extend(pq.read_table(f).to_pylist())
    if stage:
        rows = [r for r in rows if r["stage"] == stage]
    return sorted(rows, key=lambda r: r["time"])
