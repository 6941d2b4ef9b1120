"""What is cached, stale, missing or failed, and why an entry is stale.

Both read only refs, failure records, manifests and one stat per entry file: no
array data, no stage module, no heavy library.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from aina_pipe.engine.dag import Node, Pipeline, PipelineError
from aina_pipe.engine.plan import Planner, PlannedNode
from aina_pipe.engine.store import Store


@dataclass
class NodeState:
    stage: str
    item: str
    state: str                 # cached | damaged | stale | missing | failed | invalid
    key: str | None
    ref_key: str | None
    detail: str | None = None


def plan_task(pipeline: Pipeline, store: Store, project_root: Path) -> dict[Node, PlannedNode]:
    return Planner(pipeline, store, project_root).plan(pipeline.select_nodes(list(pipeline.stages)))


def node_states(pipeline: Pipeline, store: Store, project_root: Path) -> list[NodeState]:
    states = []
    task = pipeline.task_name
    for node, p in plan_task(pipeline, store, project_root).items():
        ref = store.read_ref(task, node.stage, node.item)
        ref_key = ref.get("key") if ref else None
        failure = store.read_failure(task, node.stage, node.item)
        if p.error:
            state, detail = "invalid", p.error
        elif p.cached:
            state, detail = "cached", None
        elif failure and failure.get("key") == p.key:
            state, detail = "failed", failure.get("error")
        elif p.damaged:
            state, detail = "damaged", p.damaged
        elif ref_key and ref_key != p.key:
            state, detail = "stale", None
        else:
            state, detail = "missing", None
        states.append(NodeState(node.stage, node.item, state, p.key, ref_key, detail))
    return states


def diff_records(old, new, path: str = "") -> list[tuple[str, object, object]]:
    """(dotted path, old value, new value) for every leaf that differs."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += diff_records(old.get(k, "<absent>"), new.get(k, "<absent>"), f"{path}.{k}" if path else k)
        return out
    return [] if old == new else [(path, old, new)]


def explain(pipeline: Pipeline, store: Store, project_root: Path, stage: str, item: str) -> list[str]:
    """Human-readable reasons why (stage, item) is not the entry its ref points to."""
    planned = plan_task(pipeline, store, project_root)
    node = Node(stage, item)
    if node not in planned:
        items = pipeline.items(stage) if stage in pipeline.stages else []
        raise PipelineError(f"no node {stage}[{item}] in task {pipeline.task_name}; items of {stage}: {items}")
    return _explain(pipeline, store, planned, node, depth=0)


def _explain(pipeline, store, planned, node: Node, depth: int) -> list[str]:
    p = planned[node]
    pad = "  " * depth
    label = f"{node.stage}[{node.item}]"
    if p.error:
        return [f"{pad}{label} cannot be planned: {p.error}"]
    ref = store.read_ref(pipeline.task_name, node.stage, node.item)
    if ref is None:
        state = "cached (no ref yet)" if p.cached else "never computed for this task"
        return [f"{pad}{label}: {state} (key {p.key[:12]})"]
    if ref["key"] == p.key:
        if p.cached:
            return [f"{pad}{label}: up to date (key {p.key[:12]})"]
        if p.damaged:
            return [f"{pad}{label}: its entry {p.key[:12]} is damaged: {p.damaged}"]
        return [f"{pad}{label}: its entry {p.key[:12]} is gone from the cache (gc'd or corrupt)"]
    lines = [f"{pad}{label} is stale: last run {ref['key'][:12]} (run {ref.get('run_id')}), now {p.key[:12]}"
             + (" — already cached" if p.cached else "")]
    for path, old, new in diff_records(ref.get("record") or {}, p.record):
        if path.startswith("params."):
            lines.append(f"{pad}  param {path[7:]}: {old!r} -> {new!r}")
        elif path.startswith("code.modules."):
            mod = path[13:]
            what = "added" if old == "<absent>" else "no longer imported" if new == "<absent>" else "changed"
            lines.append(f"{pad}  code: module {mod} {what}")
        elif path.startswith("code.versions."):
            lines.append(f"{pad}  package {path[14:]}: {old} -> {new}")
        elif path.startswith("inputs."):
            name, _, up_item = path[7:].partition(".")
            inp = next((i for i in pipeline.stages[node.stage].inputs if i.name == name), None)
            if inp is None:
                lines.append(f"{pad}  input {name!r} was removed from the stage")
                continue
            up_item = up_item or pipeline.input_items(pipeline.stages[node.stage], inp, node.item)
            if old == "<absent>":
                what = f"upstream {inp.stage}[{up_item}]" if isinstance(up_item, str) else f"input {name!r}"
                lines.append(f"{pad}  {what} was added")
            elif new == "<absent>":
                lines.append(f"{pad}  upstream {inp.stage}[{up_item}] is no longer part of the task")
            elif Node(inp.stage, up_item) in planned:
                lines.append(f"{pad}  upstream {inp.stage}[{up_item}] changed:")
                lines += _explain(pipeline, store, planned, Node(inp.stage, up_item), depth + 2)
        elif path.startswith("source."):
            lines.append(f"{pad}  raw input {path[7:]}: {str(old)[:16]} -> {str(new)[:16]}")
        else:
            lines.append(f"{pad}  {path}: {old!r} -> {new!r}")
    return lines
