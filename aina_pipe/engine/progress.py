"""Progress display: one rich bar per stage with done / cached / failed counts, the stage's
time (its first job's start to its last job's end; an ETA beside it while it runs).
Quiet mode (CI, --quiet) prints only failures as they happen."""
from __future__ import annotations

import os
import sys
import time
from collections import Counter


def format_seconds(seconds: float) -> str:
    """Seconds as `4.2s` under a minute, else `h:mm:ss`."""
    if seconds < 60:
        return f"{seconds:.1f}s"
    minutes, secs = divmod(int(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}"


def _time_column():
    """A rich column with the stage's time: `took` once it is over, the time so far and an ETA while it runs."""
    from rich.progress import ProgressColumn
    from rich.text import Text

    class StageTimeColumn(ProgressColumn):
        def render(self, task) -> Text:
            took, began = task.fields.get("took"), task.fields.get("began")
            if took is not None:
                return Text(format_seconds(took), style="progress.elapsed")
            if began is None:
                return Text("")
            text = format_seconds(time.monotonic() - began)
            if task.time_remaining is not None:
                text += f"  eta {format_seconds(task.time_remaining)}"
            return Text(text, style="progress.remaining")

    return StageTimeColumn()


class StageProgress:
    def __init__(self, totals: dict[str, int], quiet: bool = False):
        self.quiet = quiet
        self.counts: dict[str, Counter] = {s: Counter() for s in totals}
        self.totals = totals
        self._progress = None
        self._tasks = {}
        self._notes: dict[str, str] = {}
        self.began: dict[str, float] = {}
        self.took: dict[str, float] = {}
        self._fd = os.dup(sys.stderr.fileno())
        if not quiet:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

            from rich.console import Console

            # a duplicate of the terminal's fd: stages' output is redirected away from fd 1/2 while they run
            console = Console(file=os.fdopen(os.dup(sys.stderr.fileno()), "w"), stderr=True)
            self._progress = Progress(TextColumn("{task.fields[stage]:<12}"), BarColumn(), MofNCompleteColumn(),
                                      TextColumn("{task.fields[detail]}"), _time_column(),
                                      transient=False, redirect_stdout=False, redirect_stderr=False, console=console)
            for s, n in totals.items():
                self._tasks[s] = self._progress.add_task("", total=n, stage=s, detail="", began=None, took=None)

    def __enter__(self) -> "StageProgress":
        if self._progress:
            self._progress.start()
        return self

    def __exit__(self, *_):
        if self._progress:
            self._progress.stop()
            self._progress.console.file.close()
        os.close(self._fd)

    def _clock(self, stage: str) -> None:
        """Ends the stage's time once all its items are accounted for (a stage that ran nothing has none)."""
        c = self.counts[stage]
        over = sum(c[k] for k in ("done", "cached", "failed", "skipped")) >= self.totals[stage]
        if over and stage in self.began and stage not in self.took:
            self.took[stage] = time.monotonic() - self.began[stage]

    def _update(self, stage: str, advance: int = 0) -> None:
        self._clock(stage)
        if not self._progress:
            return
        c = self.counts[stage]
        detail = f"done {c['done']}  cached {c['cached']}  failed {c['failed']}" + (f"  skipped {c['skipped']}" if c["skipped"] else "") + (f"  running {c['running']}" if c["running"] else "")
        if c["running"] and self._notes.get(stage):
            detail += f"  ({self._notes[stage]})"
        self._progress.update(self._tasks[stage], advance=advance, detail=detail,
                              began=self.began.get(stage), took=self.took.get(stage))

    def note(self, stage: str, text: str) -> None:
        """A running job's own progress report, shown beside its stage's counts."""
        self._notes[stage] = text
        self._update(stage)

    def cached(self, stage: str, n: int) -> None:
        self.counts[stage]["cached"] += n
        self._update(stage, n)

    def started(self, stage: str, item: str) -> None:
        self.began.setdefault(stage, time.monotonic())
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
