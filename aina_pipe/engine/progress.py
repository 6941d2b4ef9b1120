"""Progress display: one rich bar per stage with done / cached / failed counts and ETA.
Quiet mode (CI, --quiet) prints only failures as they happen."""
from __future__ import annotations

import os
import sys
from collections import Counter


class StageProgress:
    def __init__(self, totals: dict[str, int], quiet: bool = False):
        self.quiet = quiet
        self.counts: dict[str, Counter] = {s: Counter() for s in totals}
        self.totals = totals
        self._progress = None
        self._tasks = {}
        self._notes: dict[str, str] = {}
        self._fd = os.dup(sys.stderr.fileno())
        if not quiet:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            from rich.console import Console

            # a duplicate of the terminal's fd: stages' output is redirected away from fd 1/2 while they run
            console = Console(file=os.fdopen(os.dup(sys.stderr.fileno()), "w"), stderr=True)
            self._progress = Progress(TextColumn("{task.fields[stage]:<12}"), BarColumn(), MofNCompleteColumn(),
                                      TextColumn("{task.fields[detail]}"), TimeRemainingColumn(),
                                      transient=False, redirect_stdout=False, redirect_stderr=False, console=console)
            for s, n in totals.items():
                self._tasks[s] = self._progress.add_task("", total=n, stage=s, detail="")

    def __enter__(self) -> "StageProgress":
        if self._progress:
            self._progress.start()
        return self

    def __exit__(self, *_):
        if self._progress:
            self._progress.stop()
            self._progress.console.file.close()
        os.close(self._fd)

    def _update(self, stage: str, advance: int = 0) -> None:
        if not self._progress:
            return
        c = self.counts[stage]
        detail = f"done {c['done']}  cached {c['cached']}  failed {c['failed']}" + (f"  skipped {c['skipped']}" if c["skipped"] else "") + (f"  running {c['running']}" if c["running"] else "")
        if c["running"] and self._notes.get(stage):
            detail += f"  ({self._notes[stage]})"
        self._progress.update(self._tasks[stage], advance=advance, detail=detail)

    def note(self, stage: str, text: str) -> None:
        """A running job's own progress report, shown beside its stage's counts."""
        self._notes[stage] = text
        self._update(stage)

    def cached(self, stage: str, n: int) -> None:
        self.counts[stage]["cached"] += n
        self._update(stage, n)

    def started(self, stage: str, item: str) -> None:
        self.counts[stage]["running"] += 1
        self._update(stage)

    def finished(self, stage: str, item: str, status: str, error: str | None, was_running: bool) -> None:
        if was_running:
            self.counts[stage]["running"] -= 1
        self.counts[stage][status] += 1
        self._update(stage, 1)
        if status == "failed":
            msg = f"FAILED {stage}[{item}]: {error}"
            if self._progress:
                from rich.markup import escape

                self._progress.console.print(f"[red]{escape(msg)}[/red]", highlight=False)
            else:
                os.write(self._fd, (msg + "\n").encode())
