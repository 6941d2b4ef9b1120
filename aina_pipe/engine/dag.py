"""The declarative pipeline: stage specs read from the composed config, the stage
graph, and its expansion into (stage, item) nodes for one task.

A `per: recording` stage has one node per recording of the task (optionally only
recordings of some `roles`); a `per: task` stage has a single node whose item is
the task's name. An input of a per-recording stage from a per-recording stage is
the same item; every other combination (or an input that names `roles`) is a
fan-in: a mapping item -> entry. An `optional: true` input from a per-recording stage
that does not run for the item (its `roles` exclude it) arrives as an empty mapping, so
one stage can serve recordings of different kinds (e.g. stereo depth only in the wild).
The top-level `exclude: [ids or globs]` drops recordings from the task before anything is
expanded (a recording that keeps failing no longer holds back the fan-ins that need it; their
keys then cover the remaining recordings only).
"""
from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from typing import Any

from aina_pipe.engine.layout import check_name


class PipelineError(ValueError):
    """The pipeline or task config is malformed."""


@dataclass(frozen=True)
class InputSpec:
    stage: str
    name: str                      # keyword the stage function receives it as
    roles: tuple[str, ...] | None  # fan-in over recordings of these roles
    optional: bool = False         # absent (an empty mapping) for items the upstream stage skips


@dataclass(frozen=True)
class StageSpec:
    name: str
    fn: str                        # "module.path:function"
    per: str                       # "recording" | "task"
    inputs: tuple[InputSpec, ...]
    params: dict
    roles: tuple[str, ...] | None = None
    source: str | None = None      # registry field holding the raw input path (source stages)
    versions: tuple[str, ...] = ()  # third-party distributions whose version changes results
    viz: str | None = None          # "module:function" logging an entry to Rerun
    task_fields: tuple[str, ...] | None = None  # registry fields the stage reads (None: the whole record)
    params_class: str | None = None  # "module:Class" whose defaults and checks the params went through

    @property
    def module(self) -> str:
        return self.fn.partition(":")[0]

    @property
    def function(self) -> str:
        return self.fn.partition(":")[2]


@dataclass(frozen=True)
class Node:
    stage: str
    item: str


@dataclass
class Pipeline:
    stages: dict[str, StageSpec]            # in topological order
    task: dict                              # the task's registry record
    recordings: dict[str, dict] = field(default_factory=dict)
    _items: dict[str, list[str]] = field(default_factory=dict, repr=False)

    @property
    def task_name(self) -> str:
        return self.task["name"]

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_config(cls, cfg: dict) -> "Pipeline":
        task = cfg.get("task")
        if not isinstance(task, dict) or "name" not in task:
            raise PipelineError("the config has no task: pass task=<name> (a file in data_registry/)")
        preset = cfg.get("preset")
        if preset:  # a registry's `presets: {name: {...}}` replace its top-level fields (e.g. fewer recordings)
            presets = task.get("presets") or {}
            if preset not in presets:
                raise PipelineError(f"task {task['name']} has no preset {preset!r} (presets: {sorted(presets)})")
            task = {**task, **presets[preset]}
        task = {k: v for k, v in task.items() if k != "presets"}
        check_name("task", str(task["name"]))
        recordings = {}
        for rec in task.get("recordings") or []:
            rid = check_name("recording", str(rec.get("id", "")))
            if rid in recordings:
                raise PipelineError(f"task {task['name']}: recording id {rid!r} appears twice")
            recordings[rid] = dict(rec)
        gone = set()
        for pattern in _exclusions(cfg.get("exclude")):
            hits = {rid for rid in recordings if fnmatch.fnmatchcase(rid, pattern)}
            if not hits:
                raise PipelineError(f"task {task['name']}: exclude={pattern!r} matches no recording "
                                    f"(recordings: {', '.join(recordings)})")
            gone |= hits
        recordings = {rid: rec for rid, rec in recordings.items() if rid not in gone}
        raw = cfg.get("stages") or {}
        if not raw:
            raise PipelineError("pipeline.yaml declares no stages")
        specs = {name: _parse_stage(name, body or {}) for name, body in raw.items()}
        return cls(stages=_toposort(specs), task=dict(task), recordings=recordings)

    # -- expansion ----------------------------------------------------------------------
    def items(self, stage: str) -> list[str]:
        if stage not in self._items:
            spec = self.stages[stage]
            self._items[stage] = [self.task_name] if spec.per == "task" else [
                rid for rid, rec in self.recordings.items() if spec.roles is None or rec.get("role") in spec.roles]
        return self._items[stage]

    def _item_set(self, stage: str) -> set[str]:
        key = f"{stage}\0set"
        if key not in self._items:
            self._items[key] = set(self.items(stage))
        return self._items[key]

    def input_items(self, spec: StageSpec, inp: InputSpec, item: str) -> str | list[str]:
        """The upstream item (one) or items (fan-in list) that node (spec, item) reads."""
        up = self.stages[inp.stage]
        if up.per == "task":
            return self.task_name
        if spec.per == "recording" and inp.roles is None:
            if item not in self._item_set(inp.stage) and inp.optional:
                return []
            if item not in self._item_set(inp.stage):
                raise PipelineError(
                    f"stage {spec.name!r} reads {inp.stage!r} for recording {item!r}, "
                    f"but {inp.stage!r} does not run for it (roles {list(up.roles or [])})")
            return item
        return [i for i in self.items(inp.stage)
                if inp.roles is None or self.recordings[i].get("role") in inp.roles]

    def upstream_stages(self, targets: list[str]) -> list[str]:
        """Targets and every stage they depend on, in topological order."""
        for t in targets:
            if t not in self.stages:
                raise PipelineError(f"unknown stage {t!r}; stages are: {', '.join(self.stages)}")
        need, todo = set(), list(targets)
        while todo:
            s = todo.pop()
            if s not in need:
                need.add(s)
                todo.extend(i.stage for i in self.stages[s].inputs)
        return [s for s in self.stages if s in need]

    def select_nodes(self, targets: list[str], items_glob: str | None = None) -> list[Node]:
        """The target nodes (glob-filtered per-recording items) plus their upstream closure,
        in topological order."""
        self.upstream_stages(targets)  # validates the names
        wanted: set[Node] = set()
        todo = []
        for t in targets:
            for item in self.items(t):
                if items_glob and self.stages[t].per == "recording" and not fnmatch.fnmatchcase(item, items_glob):
                    continue
                todo.append(Node(t, item))
        while todo:
            node = todo.pop()
            if node in wanted:
                continue
            wanted.add(node)
            spec = self.stages[node.stage]
            for inp in spec.inputs:
                ups = self.input_items(spec, inp, node.item)
                todo.extend(Node(inp.stage, u) for u in ([ups] if isinstance(ups, str) else ups))
        order = {s: i for i, s in enumerate(self.stages)}
        return sorted(wanted, key=lambda n: (order[n.stage], n.item))


def _as_tuple(value: Any, what: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if isinstance(value, str):
        return (value,)
    if isinstance(value, (list, tuple)):
        return tuple(str(v) for v in value)
    raise PipelineError(f"{what} must be a string or a list of strings, got {value!r}")


class TaskFields(dict):
    """The registry fields a stage declared (`task_fields`): only these enter its key, so reading
    any other is an error rather than a silent miss. Declared but absent fields read as absent."""

    def __init__(self, task: dict, fields: tuple[str, ...], stage: str):
        super().__init__({k: task[k] for k in fields if k in task})
        self.fields, self.stage = tuple(fields), stage

    def _check(self, key) -> None:
        if key not in self.fields:
            raise KeyError(f"stage {self.stage} reads task field {key!r}, which its task_fields in pipeline.yaml "
                           f"({', '.join(self.fields)}) do not declare — declare it, so that it enters the key")

    def __getitem__(self, key):
        self._check(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self._check(key)
        return super().get(key, default)


def _parse_stage(name: str, body: dict) -> StageSpec:
    check_name("stage", name)
    where = f"stage {name!r} in pipeline.yaml"
    unknown = set(body) - {"fn", "per", "inputs", "params", "roles", "source", "versions", "viz", "task_fields",
                          "params_class"}
    if unknown:
        raise PipelineError(f"{where}: unknown field(s) {sorted(unknown)}")
    fn = body.get("fn")
    if not isinstance(fn, str) or ":" not in fn:
        raise PipelineError(f"{where}: 'fn' must be 'module.path:function', got {fn!r}")
    per = body.get("per", "recording")
    if per not in ("recording", "task"):
        raise PipelineError(f"{where}: 'per' must be 'recording' or 'task', got {per!r}")
    inputs = []
    for raw in body.get("inputs") or []:
        if isinstance(raw, str):
            raw = {"stage": raw}
        if not isinstance(raw, dict) or "stage" not in raw:
            raise PipelineError(f"{where}: an input must be a stage name or {{stage: ..., as: ..., roles: ...}}, got {raw!r}")
        unknown_keys = set(raw) - {"stage", "as", "roles", "optional"}
        if unknown_keys:
            raise PipelineError(f"{where}: input {raw['stage']!r} has unknown field(s) {sorted(unknown_keys)}")
        inputs.append(InputSpec(stage=str(raw["stage"]), name=str(raw.get("as", raw["stage"])),
                                roles=_as_tuple(raw.get("roles"), f"{where}: input roles"),
                                optional=bool(raw.get("optional", False))))
    names = [i.name for i in inputs]
    if len(set(names)) != len(names):
        raise PipelineError(f"{where}: two inputs share the name(s) {names}; give one an 'as:'")
    params = body.get("params") or {}
    if not isinstance(params, dict):
        raise PipelineError(f"{where}: 'params' must be a mapping")
    return StageSpec(name=name, fn=fn, per=per, inputs=tuple(inputs), params=dict(params),
                     roles=_as_tuple(body.get("roles"), f"{where}: roles"),
                     source=body.get("source"), versions=_as_tuple(body.get("versions"), f"{where}: versions") or (),
                     viz=body.get("viz"), task_fields=_as_tuple(body.get("task_fields"), f"{where}: task_fields"),
                     params_class=body.get("params_class"))


def _toposort(specs: dict[str, StageSpec]) -> dict[str, StageSpec]:
    for spec in specs.values():
        for inp in spec.inputs:
            if inp.stage not in specs:
                raise PipelineError(f"stage {spec.name!r} reads unknown stage {inp.stage!r}")
    done: dict[str, StageSpec] = {}
    visiting: list[str] = []

    def visit(name: str) -> None:
        if name in done:
            return
        if name in visiting:
            cycle = visiting[visiting.index(name):] + [name]
            raise PipelineError(f"the stage graph has a cycle: {' -> '.join(cycle)}")
        visiting.append(name)
        for inp in specs[name].inputs:
            visit(inp.stage)
        visiting.pop()
        done[name] = specs[name]

    for name in specs:
        visit(name)
    return done


def _exclusions(value) -> list[str]:
    """`exclude` as a list of recording ids / globs (a single string or null allowed)."""
    if value is None:
        return []
    if isinstance(value, str):
        return [v for v in value.split(",") if v]
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return list(value)
    raise PipelineError(f"exclude must be a list of recording ids or globs, got {value!r}")
