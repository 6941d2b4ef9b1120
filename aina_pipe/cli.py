"""`aina` — run, inspect and maintain the cached pipeline.

    aina run [TARGET] [key=value ...] [-j N] [--force STAGE] [--items GLOB]
    aina status [key=value ...] [--json]
    aina explain STAGE ITEM [key=value ...]
    aina ls [STAGE] | aina show STAGE ITEM | aina verify | aina gc | aina history STAGE
    aina inspect STAGE [ITEM] [--spawn | --serve] [--out FILE.rrd]
    aina export lerobot [training | robot] [key=value ...]
    aina params [STAGE] [key=value ...] [--json]

Overrides are Hydra's (`task=drawer`, `track.num_points=300`, `cache.dir=/data/aina`).
Heavy libraries are imported only by the commands that need them.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from pathlib import Path

from aina_pipe.engine.project import Context


def _split_positional(values: list[str], max_names: int, names: tuple[str, ...]) -> tuple[list[str], list[str]]:
    plain = [v for v in values if "=" not in v]
    overrides = [v for v in values if "=" in v]
    if len(plain) > max_names:
        expected = f"at most {max_names} name(s) ({', '.join(names)})" if max_names else "no names"
        raise SystemExit(f"aina: {_no_equals(plain[max_names])} (expected {expected})")
    return plain, overrides


def _no_equals(word: str) -> str:
    return f"{word!r} is not an override: an override is key=value, e.g. {word}=VALUE"


def _context(args, overrides: list[str]) -> Context:
    """The command's Context; its overrides are kept on args so that main can name cache.dir in an OSError."""
    args.overrides = overrides
    return Context(overrides)


def _console():
    from rich.console import Console

    return Console(highlight=False)


# -- run ---------------------------------------------------------------------------------
def cmd_run(args) -> int:
    from aina_pipe.engine.executors import make_executor
    from aina_pipe.engine.runner import run_pipeline

    plain, overrides = _split_positional(args.args, 1, ("TARGET",))
    ctx = _context(args, overrides)
    named = ctx.cfg.get("targets") or {}
    if plain and plain[0] not in named and plain[0] not in ctx.pipeline.stages and "." in plain[0]:
        raise SystemExit(f"aina run: {_no_equals(plain[0])}")
    targets = list(named[plain[0]]) if plain and plain[0] in named else plain
    ex_cfg = dict(ctx.cfg.get("executor") or {})
    jobs = args.jobs or int(ex_cfg.pop("jobs", 1) or 1)
    ex_cfg.pop("jobs", None)
    executor = make_executor(ex_cfg.pop("name", "local"), jobs, **ex_cfg)
    quiet = args.quiet or args.json or bool(os.environ.get("CI"))
    summary = run_pipeline(ctx.pipeline, ctx.store, ctx.root, executor, targets=targets or None, items=args.items,
                           force=args.force or [], verify_all=args.verify,
                           codec=str((ctx.cfg.get("cache") or {}).get("codec", "auto")), quiet=quiet,
                           remote=ctx.remote())
    if args.json:
        print(json.dumps({"run_id": summary.run_id, "task": summary.task, "wall_seconds": summary.wall_seconds,
                          "corrupt": summary.corrupt, "damaged": summary.damaged, "warnings": summary.warnings,
                          "fetched_bytes": summary.fetched_bytes,
                          "outcomes": [o.__dict__ for o in summary.outcomes]}, indent=1))
    else:
        _print_summary(summary, quiet)
    return summary.exit_code


def _print_summary(summary, quiet: bool) -> None:
    from rich.markup import escape

    out = _console()
    if summary.corrupt:
        out.print(f"[yellow]{len(summary.corrupt)} corrupt cached file(s) found; their entries were set aside "
                  "and recomputed:[/yellow]")
        for p in summary.corrupt[:20]:
            out.print(f"  {escape(p)}")
    done = {(o.stage, o.item) for o in summary.outcomes if o.status == "done"}
    for d in summary.damaged:
        needed = (d["stage"], d["item"]) in done
        fate = "set aside and recomputed" if needed else "set aside (this run does not need it)"
        what = f"{d['stage']}[{d['item']}] (key {d['key'][:12]}): {d['problem']}; {fate}"
        out.print(f"[yellow]damaged[/yellow] {escape(what)}", soft_wrap=True)
    for w in summary.warnings:
        out.print(f"[yellow]warning:[/yellow] {escape(w)}", soft_wrap=True)
    counts = summary.counts()
    total = sum(sum(c.values()) for c in counts.values())
    fetched = sum(c["fetched"] for c in counts.values())
    if fetched:
        out.print(f"{fetched} entries ({summary.fetched_bytes / 1e6:.1f} MB) fetched from the remote cache")
    if not summary.executed and not summary.skipped:
        out.print(f"task {summary.task}: all {total} entries cached ({summary.wall_seconds:.2f} s)")
        return
    if not quiet or summary.failed:
        from rich.table import Table

        table = Table(title=f"task {summary.task} · run {summary.run_id} · {summary.wall_seconds:.2f} s")
        for col in ("stage", "cached", "fetched", "done", "failed", "skipped"):
            table.add_column(col, justify="left" if col == "stage" else "right")
        for stage, c in counts.items():
            table.add_row(stage, str(c["cached"]), str(c["fetched"]), str(c["done"]),
                          f"[red]{c['failed']}[/red]" if c["failed"] else "0", str(c["skipped"]))
        out.print(table)
    else:
        done = sum(c["done"] for c in counts.values())
        out.print(f"task {summary.task}: {done} computed, {total - done} cached ({summary.wall_seconds:.2f} s)")
    for o in summary.failed:
        where = f" (log: {o.log})" if o.log else ""
        out.print(f"[red]FAILED[/red] {escape(f'{o.stage}[{o.item}]: {o.error}{where}')}", soft_wrap=True)
    if summary.failed:
        out.print(f"[red]{len(summary.failed)} failed[/red], {len(summary.skipped)} skipped because of them; "
                  "everything else is done and cached.")
        from aina_pipe.engine.job import CodeChanged

        changed = [o for o in summary.failed if (o.error or "").startswith(f"{CodeChanged.__name__}:")]
        if changed:  # the code was edited mid-run: nothing is wrong with those recordings
            out.print(f"{len(changed)} of them failed because the code changed during the run: run the same command "
                      "again.")
        environment = summary.environment_failures()
        for what, failures in environment.items():  # the machine, not the recordings: excluding them would not help
            stages = ", ".join(dict.fromkeys(o.stage for o in failures))
            out.print(escape(f"{len(failures)} of them ({stages}) failed because of the machine: {what}. "
                             "Fix that and run the same command again."), soft_wrap=True)
        per_recording = sorted({o.item for o in summary.failed if o.item != summary.task and o not in changed
                                and not o.environment})
        if per_recording and any(o.item == summary.task for o in summary.skipped):
            out.print(escape(f"To build the task's entries without them: 'exclude=[{','.join(per_recording)}]' "
                             "(with any exclusions already given)"))


# -- status / explain / history ----------------------------------------------------------
def cmd_status(args) -> int:
    from aina_pipe.engine.status import node_states

    _, overrides = _split_positional(args.args, 0, ())
    ctx = _context(args, overrides)
    states = node_states(ctx.pipeline, ctx.store, ctx.root)
    remote = ctx.remote()
    warning = None
    if remote is not None:
        from aina_pipe.engine.remote import RemoteUnavailable

        try:
            wanted = dict.fromkeys(s.stage for s in states if s.state in ("missing", "stale"))
            keys = {st: remote.keys(st) for st in wanted}  # nothing to ask when all is cached
            for s in states:
                if s.state in ("missing", "stale") and s.key in keys.get(s.stage, ()):
                    s.state = "remote"
        except RemoteUnavailable as exc:
            warning = str(exc)
    if args.json:
        print(json.dumps({"task": ctx.task, "cache": str(ctx.store.root),
                          "remote": remote.display if remote else None, "remote_warning": warning,
                          "entries": [s.__dict__ for s in states]}, indent=1))
        return 0
    # a plain grid (rich's table renderer costs ~0.5 ms per cell: too slow for 500 recordings)
    items = list(dict.fromkeys(s.item for s in states))
    stages = list(dict.fromkeys(s.stage for s in states))
    grid = {(s.stage, s.item): s.state for s in states}
    short = {"cached": "ok", "remote": "remote", "stale": "stale", "missing": ".", "failed": "FAIL", "invalid": "BAD",
             "damaged": "damaged"}
    colour = sys.stdout.isatty() and not os.environ.get("NO_COLOR")
    ansi = {"cached": "32", "remote": "36", "stale": "33", "missing": "2", "failed": "31", "invalid": "31",
            "damaged": "31"}
    w_item = max(len("item"), *(len(i) for i in items))
    widths = [max(len(st), 7) for st in stages]

    def cell(state: str | None, width: int) -> str:
        text = short.get(state, "").center(width)
        return f"\033[{ansi[state]}m{text}\033[0m" if colour and state else text

    lines = [f"task {ctx.task} · cache {ctx.store.root}" + (f" · remote {remote.display}" if remote else ""),
             "item".ljust(w_item) + "  " + "  ".join(st.center(w) for st, w in zip(stages, widths))]
    for item in items:
        lines.append(item.ljust(w_item) + "  " + "  ".join(cell(grid.get((st, item)), w) for st, w in zip(stages, widths)))
    totals = {k: sum(1 for s in states if s.state == k) for k in short}
    lines.append("  ".join(f"{k} {v}" for k, v in totals.items() if v)
                 + "   (ok = cached here, remote = in the remote cache only, . = missing, "
                   "damaged = `aina run` sets it aside and recomputes it)")
    if warning:
        lines.append(f"warning: {warning}")
    for s in states:
        if s.state in ("failed", "invalid", "damaged"):
            lines.append(f"{s.state} {s.stage}[{s.item}]: {s.detail}")
    print("\n".join(lines))
    return 0


def cmd_explain(args) -> int:
    from aina_pipe.engine.status import explain

    plain, overrides = _split_positional(args.args, 2, ("STAGE", "ITEM"))
    if len(plain) != 2:
        raise SystemExit("aina explain: give STAGE and ITEM (see `aina status`)")
    ctx = _context(args, overrides)
    print("\n".join(explain(ctx.pipeline, ctx.store, ctx.root, *plain)))
    return 0


def cmd_history(args) -> int:
    from aina_pipe.engine.ledger import read_rows

    plain, overrides = _split_positional(args.args, 1, ("STAGE",))
    ctx = _context(args, overrides)
    rows = read_rows(ctx.store.layout.ledger, plain[0] if plain else None)
    if args.json:
        print(json.dumps(rows, indent=1, default=str))
        return 0
    import time as _t

    from rich.table import Table

    table = Table(title=f"executions{' of ' + plain[0] if plain else ''} · {ctx.store.root}")
    for col in ("time", "run", "stage", "item", "status", "seconds", "peak MB", "host"):
        table.add_column(col)
    for r in rows[-args.last:]:
        table.add_row(_t.strftime("%Y-%m-%d %H:%M:%S", _t.localtime(r["time"])), r["run_id"], r["stage"], r["item"],
                      r["status"], f"{r['seconds']:.3f}", f"{r['peak_rss_mb']:.0f}", r["host"])
    _console().print(table)
    return 0


# -- params ------------------------------------------------------------------------------
def cmd_params(args) -> int:
    """A stage's parameters (or a top-level block's, e.g. the layout): type, value under the
    overrides, default (where it differs), help."""
    from aina_pipe.engine.config import (PIPELINE_FILE, _load_yaml, block_classes, compose_config, find_project_root,
                                         params_classes)
    from aina_pipe.params import describe

    plain, overrides = _split_positional(args.args, 1, ("STAGE",))
    root = find_project_root()
    raw = _load_yaml(root / PIPELINE_FILE, root) or {}
    classes, blocks = params_classes(raw), block_classes(raw)
    if not plain:
        rows = [{"stage": st, "params_class": f"{c.__module__}:{c.__name__}", "params": len(describe(c))}
                for st, c in classes.items()]
        rows += [{"block": b, "params_class": f"{c.__module__}:{c.__name__}", "params": len(describe(c))}
                 for b, c in blocks.items()]
        if args.json:
            print(json.dumps(rows, indent=1))
        else:
            print("\n".join(f"{r.get('stage') or r['block']:<18} {r['params']:>3} params  {r['params_class']}"
                            for r in rows))
            print("aina params STAGE lists one stage's")
        return 0
    stage = plain[0]
    if stage not in classes and stage not in blocks:
        raise SystemExit(f"aina params: no stage {stage!r} with a params_class (stages: {', '.join(classes)}; "
                         f"blocks: {', '.join(blocks)})")
    composed = compose_config(root, overrides)
    classes = {**classes, **blocks}
    values = composed[stage] if stage in blocks else composed["stages"][stage]["params"]
    rows = describe(classes[stage], values)
    if args.json:
        print(json.dumps(rows, indent=1, default=str))
        return 0
    from rich.table import Table

    table = Table(title=f"{stage} · {classes[stage].__module__}:{classes[stage].__name__}", show_lines=False)
    for col in ("param", "type", "value", "help"):
        table.add_column(col, overflow="fold")
    for r in rows:
        value = json.dumps(r["value"], default=str)
        if r["value"] != r["default"]:
            value += f"  (default {json.dumps(r['default'], default=str)})"
        if r["name"] in getattr(classes[stage], "unkeyed", ()):
            value += "  (not keyed)"
        table.add_row(r["name"], r["type"], value, r["doc"])
    _console().print(table)
    return 0


# -- ls / show / verify / gc -------------------------------------------------------------
def cmd_ls(args) -> int:
    plain, overrides = _split_positional(args.args, 1, ("STAGE",))
    ctx = _context(args, overrides)
    for task, stage, item, ref in ctx.store.iter_refs():
        if (task != ctx.task and not args.all) or (plain and stage != plain[0]):
            continue
        m = ctx.store.read_manifest(stage, ref["key"])
        if m is None:
            print(f"{task}/{stage}/{item}  {ref['key'][:12]}  missing")
            continue
        arrays = ", ".join(f"{n}{tuple(a['shape'])}:{a['dtype']}" for n, a in m["arrays"].items())
        size = sum(s for s, _ in m["files"].values())
        print(f"{task}/{stage}/{item}  {ref['key'][:12]}  {size / 1e6:8.2f} MB  "
              f"{ctx.store.layout.entry_dir(stage, ref['key'])}  {arrays}")
    return 0


def _resolve_entry(ctx: Context, stage: str, item: str) -> str:
    """The key of ``stage[item]`` under the current code, params and overrides; when that is not
    computed, the task's ref (the entry written last), said on stderr."""
    from aina_pipe.engine.dag import Node
    from aina_pipe.engine.status import plan_task

    planned = plan_task(ctx.pipeline, ctx.store, ctx.root).get(Node(stage, item))
    if planned is not None and planned.key and ctx.store.has_entry(stage, planned.key):
        return planned.key
    ref = ctx.store.read_ref(ctx.task, stage, item)
    if ref is None:
        raise SystemExit(f"aina: no entry for {stage}[{item}] in task {ctx.task}; run `aina run {stage} task={ctx.task}`")
    if planned is not None and planned.key:
        print(f"aina: {stage}[{item}] is not computed for the current code and params (key {planned.key[:12]}); "
              f"showing the entry written last, {ref['key'][:12]}", file=sys.stderr)
    return ref["key"]


def _checked_manifest(store, stage: str, key: str) -> dict:
    """The entry's manifest once every file matches it (show reads no array data, so it checks each
    file's crc32c: a damaged chunk is one line naming the entry, and the entry is set aside)."""
    from aina_pipe.engine.store import CorruptEntry

    try:
        return store.open_verified(stage, key).manifest
    except CorruptEntry as exc:
        raise SystemExit(f"aina: {exc}") from None


def cmd_show(args) -> int:
    plain, overrides = _split_positional(args.args, 2, ("STAGE", "ITEM"))
    if len(plain) != 2:
        raise SystemExit("aina show: give STAGE and ITEM")
    ctx = _context(args, overrides)
    key = _resolve_entry(ctx, *plain)
    m = _checked_manifest(ctx.store, plain[0], key)
    if args.json:
        print(json.dumps(m, indent=1))
        return 0
    t = m.get("timings", {})
    lines = [f"{plain[0]}[{plain[1]}]  key {key}",
             f"path    {ctx.store.layout.entry_dir(plain[0], key)}",
             f"made    on {m.get('host')} in {t.get('seconds', 0):.3f} s, peak {m.get('peak_rss_mb', 0):.0f} MB, "
             f"for {m.get('produced_for')}",
             *([f"timings {json.dumps(t['stage'])}"] if t.get("stage") else []),
             f"size    {sum(s for s, _ in m['files'].values()) / 1e6:.2f} MB in {len(m['files'])} files",
             *_entry_remarks(m.get("attrs") or {}), ""]
    rows = [("array", "shape", "dtype", "chunks", "frame", "units", "other attrs")]
    for name, a in m["arrays"].items():
        attrs = dict(a.get("attrs", {}))
        frame, units = attrs.pop("frame", ""), attrs.pop("units", "")
        rows.append((name, str(tuple(a["shape"])), a["dtype"], str(tuple(a["chunks"])), str(frame), str(units),
                     json.dumps(attrs) if attrs else ""))
    widths = [max(len(r[i]) for r in rows) for i in range(6)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[6] for r in rows]
    if m.get("attrs"):
        lines += ["", "attrs   " + json.dumps(m["attrs"])]
    lines += ["", "record  " + json.dumps(m["record"], indent=1)]
    print("\n".join(lines))
    return 0


def _entry_remarks(attrs: dict) -> list[str]:
    """The stage's ``warnings`` (what it assumed) and ``notes`` (what it left out), one line each."""
    return [f"{label} {text}" for label, key in (("warning", "warnings"), ("note   ", "notes"))
            for text in attrs.get(key) or []]


def cmd_verify(args) -> int:
    _, overrides = _split_positional(args.args, 0, ())
    ctx = _context(args, overrides)
    out = _console()
    n, bad = 0, 0
    for e in ctx.store.iter_entries():
        n += 1
        problems = ctx.store.verify_entry(e.stage, e.key)
        if problems:
            bad += 1
            for p in problems:
                out.print(f"[red]corrupt[/red] {p}")
            if not args.keep:
                moved = ctx.store.quarantine(e.stage, e.key, problems[0])
                out.print(f"  set aside as {moved}; the next run recomputes it")
    out.print(f"verified {n} entries: {n - bad} intact, {bad} corrupt")
    return 1 if bad else 0


def _parse_duration(text: str) -> float:
    units = {"s": 1, "m": 60, "h": 3600, "d": 86400}
    try:
        return float(text[:-1]) * units[text[-1]] if text[-1] in units else float(text)
    except (ValueError, IndexError):
        raise SystemExit(f"aina gc: bad --grace {text!r} (e.g. 30m, 2h, 0)") from None


def cmd_gc(args) -> int:
    _, overrides = _split_positional(args.args, 0, ())
    ctx = _context(args, overrides)
    grace = _parse_duration(args.grace)
    links: list[Path] = []
    removed = ctx.store.gc(grace_seconds=grace, dry_run=args.dry_run, links=links)
    remote = ctx.remote()
    if remote is not None:
        from aina_pipe.engine.remote import RemoteUnavailable

        try:
            removed += remote.gc(grace_seconds=grace, dry_run=args.dry_run)
        except RemoteUnavailable as exc:
            print(f"warning: {exc}", file=sys.stderr)
    verb = "would remove" if args.dry_run else "removed"
    for link in links:
        print(f"left {link} alone: a symlink (gc never follows links nor deletes their targets)")
    for reason, path, size in removed:
        print(f"{verb} {path} ({size / 1e6:.2f} MB, {reason})")
    print(f"{verb} {len(removed)} item(s), {sum(s for *_, s in removed) / 1e6:.2f} MB")
    return 0


def cmd_cache(args) -> int:
    """push: upload the entries the task's refs point to; pull: download them."""
    from aina_pipe.engine.remote import RemoteCorrupt, RemoteUnavailable

    plain, overrides = _split_positional(args.args, 1, ("push|pull",))
    if not plain or plain[0] not in ("push", "pull"):
        said = f"unknown verb {plain[0]!r}; " if plain else ""
        raise SystemExit(f"aina cache: {said}say push or pull, e.g. `aina cache push task=toaster cache.remote=s3://…`")
    ctx = _context(args, overrides)
    remote = ctx.remote()
    if remote is None:
        raise SystemExit("aina cache: no remote configured (cache.remote=<fsspec URL>)")
    moved = skipped = nbytes = 0
    problems = []
    try:
        for task, stage, item, ref in ctx.store.iter_refs():
            if task != ctx.task:
                continue
            key = ref["key"]
            try:
                if plain[0] == "push":
                    if not ctx.store.has_entry(stage, key):
                        problems.append(f"{stage}[{item}]: not in the local cache")
                        continue
                    n = remote.upload(stage, key, ctx.store)
                else:
                    if ctx.store.has_entry(stage, key):
                        skipped += 1
                        continue
                    n = remote.fetch(stage, key, ctx.store)
            except (RemoteCorrupt, FileNotFoundError) as exc:
                problems.append(f"{stage}[{item}]: {exc}")
                continue
            moved += bool(n) or plain[0] == "pull"
            skipped += plain[0] == "push" and not n
            nbytes += n
    except RemoteUnavailable as exc:
        print(f"aina cache: {exc}", file=sys.stderr)
        return 1
    verb = "uploaded" if plain[0] == "push" else "downloaded"
    print(f"{verb} {moved} entries ({nbytes / 1e6:.2f} MB) {'to' if plain[0] == 'push' else 'from'} {remote.display}; "
          f"{skipped} already there")
    for p in problems:
        print(f"  {p}")
    return 1 if problems else 0


# -- inspect -----------------------------------------------------------------------------
def cmd_inspect(args) -> int:
    from aina_pipe.engine.executors import make_executor
    from aina_pipe.engine.job import open_inputs
    from aina_pipe.engine.runner import run_pipeline
    from aina_pipe.engine.status import plan_task
    from aina_pipe.engine.dag import Node
    from aina_pipe.viz.entries import inspect_entry
    from aina_pipe.viz.session import application_id, close_recording, how_to_open, open_recording

    plain, overrides = _split_positional(args.args, 2, ("STAGE", "ITEM"))
    if not plain:
        raise SystemExit("aina inspect: give STAGE [ITEM] (no ITEM: every item of the stage, overlaid)")
    stage = plain[0]
    ctx = _context(args, overrides)
    if stage not in ctx.pipeline.stages:
        raise SystemExit(f"aina: no stage {stage!r}; stages are: {', '.join(ctx.pipeline.stages)}")
    items = ctx.pipeline.items(stage) if len(plain) == 1 else [plain[1]]
    if any(i not in ctx.pipeline.items(stage) for i in items):
        raise SystemExit(f"aina: no {stage}[{items[0]}] in task {ctx.task}")
    summary = run_pipeline(ctx.pipeline, ctx.store, ctx.root, make_executor("local", 1), targets=[stage],
                           items=plain[1] if len(plain) == 2 else None, quiet=True)
    if summary.failed:
        _print_summary(summary, True)
        if len(plain) == 2:
            return 1
    plan = plan_task(ctx.pipeline, ctx.store, ctx.root)
    items = [i for i in items if ctx.store.has_entry(stage, plan[Node(stage, i)].key)]
    label = plain[1] if len(plain) == 2 else "all"
    mode = "spawn" if args.spawn else "serve" if args.serve else "save"
    rrd = Path(args.out) if args.out else ctx.store.root / "inspect" / ctx.task / f"{stage}-{label}.rrd"
    rec = open_recording(application_id("aina", ctx.task, stage), mode=mode,
                         rrd_path=rrd if mode == "save" else None)
    written = []
    for index, item in enumerate(items):
        p = plan[Node(stage, item)]
        written += inspect_entry(rec, ctx.pipeline.stages[stage], item, ctx.store.open_entry(stage, p.key),
                                 open_inputs(ctx.store, p.inputs), index=index, logged=frozenset(written))
    item = label
    close_recording(rec) if mode != "serve" else None
    print(f"logged {len(written)} entit{'y' if len(written) == 1 else 'ies'} of {stage}[{item}]: {', '.join(written)}")
    if mode == "save":
        print(f"wrote {rrd}\n{how_to_open(rrd)}")
    elif mode == "serve":
        print("serving; press Ctrl-C to stop")
        try:
            import time

            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            close_recording(rec)
    return 0


# -- export ------------------------------------------------------------------------------
EXPORTS = {"training": "lerobot_training", "robot": "lerobot_robot"}  # kind -> the stage writing it


def _cached_anywhere(ctx, stage: str) -> bool:
    """Whether the task's ``stage`` entry (current code, params, inputs) is in the local cache or in
    the remote tier (a run fetches it from there)."""
    from aina_pipe.engine.dag import Node
    from aina_pipe.engine.remote import RemoteUnavailable
    from aina_pipe.engine.status import plan_task

    if ctx.entry(stage) is not None:
        return True
    remote = ctx.remote()
    key = plan_task(ctx.pipeline, ctx.store, ctx.root)[Node(stage, ctx.task)].key if remote else None
    try:
        return bool(key) and remote.has_entry(stage, key)
    except RemoteUnavailable:
        return False


def cmd_export(args) -> int:
    """The task's LeRobot datasets (default both kinds) from its cached training set; a kind whose
    stage is cached is a no-op. Prints each dataset's repo id, size and folder."""
    from aina_pipe.export.lerobot_env import LeRobotUnavailable, lerobot_python

    plain, overrides = _split_positional(args.args, 2, ("FORMAT", "KIND"))
    if not plain or plain[0] != "lerobot":
        raise SystemExit("aina export: name the format: `aina export lerobot [training|robot] task=…`")
    kinds = plain[1:] or list(EXPORTS)
    if kinds[0] not in EXPORTS:
        raise SystemExit(f"aina export: no kind {kinds[0]!r}; kinds are: {', '.join(EXPORTS)}")
    ctx = Context(overrides)
    if not _cached_anywhere(ctx, "augment"):
        given = " ".join(o for o in overrides if o.split("=")[0] in ("preset", "variant", "exclude"))
        raise SystemExit(f"aina export: task {ctx.task}'s training set is not built yet: build it with "
                         f"`aina run dataset task={ctx.task}{' ' + given if given else ''}` (or `make export`, "
                         "which builds everything it needs)")
    try:
        python = lerobot_python()
    except LeRobotUnavailable as exc:
        raise SystemExit(f"aina export: {exc}") from None
    from aina_pipe.engine.executors import make_executor
    from aina_pipe.engine.runner import run_pipeline

    summary = run_pipeline(ctx.pipeline, ctx.store, ctx.root, make_executor("local", 1),
                           targets=[EXPORTS[k] for k in kinds], quiet=args.quiet or bool(os.environ.get("CI")),
                           remote=ctx.remote())
    if summary.failed:
        _print_summary(summary, True)
        return 1
    for kind in kinds:
        e = ctx.entry(EXPORTS[kind])
        a, folder = e.attrs, e.path / e.attrs["dataset"]
        print(f"{kind}: {a['repo_id']}  {a['episodes']} episodes, {a['frames']} frames, {a['fps']} fps\n  {folder}\n"
              f"  view episode 0 (a Rerun .rrd in /tmp/aina-viz): {python.parent / 'lerobot-dataset-viz'} "
              f"--repo-id {a['repo_id']} --root {folder} --episode-index 0 --save 1 --output-dir /tmp/aina-viz "
              "--num-workers 1")
    return 0


# -- main --------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aina", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    def add(name, fn, help_, nargs_help):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("args", nargs="*", metavar="ARG", help=nargs_help)
        sp.set_defaults(fn=fn)
        return sp

    r = add("run", cmd_run, "compute TARGET (default: every stage) and whatever upstream is missing",
            "[TARGET] [key=value overrides]")
    r.add_argument("-j", "--jobs", type=int, default=0, help="worker processes (default: executor.jobs)")
    r.add_argument("--force", action="append", metavar="STAGE", help="recompute this stage even when cached (repeatable)")
    r.add_argument("--items", metavar="GLOB", help="only these recordings of the target / forced stage")
    r.add_argument("--verify", action="store_true", help="re-check the checksums of every cached entry used")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bars (default when $CI is set)")
    r.add_argument("--json", action="store_true", help="print the run summary as JSON")
    s = add("status", cmd_status, "stage × item table: cached / stale / missing / failed", "[key=value overrides]")
    s.add_argument("--json", action="store_true")
    add("explain", cmd_explain, "why an entry is stale: params, code, packages, upstream", "STAGE ITEM [overrides]")
    h = add("history", cmd_history, "past executions from the run ledger", "[STAGE] [overrides]")
    h.add_argument("--json", action="store_true")
    h.add_argument("--last", type=int, default=50)
    ls = add("ls", cmd_ls, "entries the task's refs point to", "[STAGE] [overrides]")
    ls.add_argument("--all", action="store_true", help="every task's refs")
    sh = add("show", cmd_show, "one entry: path, arrays, attrs, manifest", "STAGE ITEM [overrides]")
    sh.add_argument("--json", action="store_true", help="print the whole manifest")
    v = add("verify", cmd_verify, "re-check every entry's checksums", "[overrides]")
    v.add_argument("--keep", action="store_true", help="report corrupt entries but leave them in place")
    g = add("gc", cmd_gc, "remove staging leftovers and entries no ref points to", "[overrides]")
    g.add_argument("--grace", default="1h", help="only what is older than this (default 1h; 0 = everything)")
    g.add_argument("--dry-run", action="store_true")
    add("cache", cmd_cache, "sync the entries of a task's refs with the remote cache", "push|pull [overrides]")
    i = add("inspect", cmd_inspect, "log an entry (no ITEM: every item of the stage) and its upstream context to Rerun", "STAGE [ITEM] [overrides]")
    i.add_argument("--spawn", action="store_true", help="open the native viewer")
    i.add_argument("--serve", action="store_true", help="serve the web viewer")
    i.add_argument("--out", help="where to write the .rrd (default: <cache>/inspect/<task>/<stage>-<item>.rrd)")
    x = add("export", cmd_export, "the task's training set and robot episodes as LeRobot datasets (cached stages)",
            "lerobot [training|robot] [overrides]")
    x.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    pa = add("params", cmd_params, "a stage's parameters: type, value, default and help (no STAGE: the stages)",
             "[STAGE] [overrides]")
    pa.add_argument("--json", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)  # names/overrides may come after options too
    bad = [e for e in extra if e.startswith("-")]
    if bad:
        parser.error(f"unrecognized arguments: {' '.join(bad)}")
    args.args = [*args.args, *extra]
    from aina_pipe.engine.config import ConfigError
    from aina_pipe.engine.dag import PipelineError
    from aina_pipe.engine.layout import InvalidName, NotACache

    previous = _sigterm_interrupts()
    try:
        return args.fn(args)
    except (ConfigError, PipelineError, InvalidName, NotACache) as exc:
        print(f"aina {args.command}: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `aina show … | head`: the reader has gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:
        if exc.filename is None:
            raise
        print(f"aina {args.command}: {_os_error(exc, getattr(args, 'overrides', None))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\naina {args.command}: interrupted. Everything published so far is kept; half-written entries "
              "stay in staging until `aina gc`.", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _os_error(exc: OSError, overrides: list[str] | None) -> str:
    """One line for an OSError, naming cache.dir when the path lies in it."""
    what = f"{exc.strerror or exc}: {exc.filename}"
    cache = _cache_dir(overrides) if overrides is not None else None
    if cache is not None and Path(os.fsdecode(exc.filename)).resolve().is_relative_to(cache):
        return f"cache.dir {cache}" + (" is not a folder" if cache.is_file() else "") + f": {what}"
    return what


def _cache_dir(overrides: list[str]) -> Path | None:
    """cache.dir under these overrides (the config is composed again: the command may have failed
    making its Context), or None when that fails too."""
    from aina_pipe.engine.config import ConfigError, compose_config, find_project_root
    from aina_pipe.engine.project import cache_dir

    try:
        root = find_project_root()
        return cache_dir(compose_config(root, overrides), root).resolve()
    except (ConfigError, OSError):
        return None


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _sigterm_interrupts():
    """SIGTERM (``kill``, a batch scheduler's pre-emption) ends a command like Ctrl-C does: the run
    stops its worker processes and keeps what it published. Returns the previous handler (None
    off the main thread, where handlers cannot be set)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_interrupt)


if __name__ == "__main__":
    sys.exit(main())
