"""Planning: the key of every selected node, computed from keys alone (a Merkle
chain), and what must run. No array data is read and no stage module imported; a
node is cached when its entry passes the store's cheap check (one stat per file).
"""
from __future__ import annotations

import fnmatch
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from aina_pipe.engine.dag import Node, Pipeline, StageSpec, TaskFields
from aina_pipe.engine.fingerprint import CodeFingerprinter
from aina_pipe.engine.keys import canonical, key_of
from aina_pipe.engine.store import Store, brief, write_json_atomic

_VERSIONS: dict[str, str] = {}
_CONTEXT = ("recording", "task", "out")  # what the engine passes a stage besides its inputs and params


def package_version(dist: str, project_root: Path | None = None) -> str:
    """The installed version of distribution ``dist``; for ``name@file`` (a package of another venv,
    e.g. ``lerobot@requirements-lerobot.txt``) the pin of ``name`` in that requirements file
    (relative to ``project_root``) and the file's sha256, since every pin there may change results."""
    if "@" in dist:
        return _pinned_version(*dist.split("@", 1), Path(project_root or "."))
    if dist not in _VERSIONS:
        from importlib import metadata

        try:
            _VERSIONS[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            _VERSIONS[dist] = "not-installed"
    return _VERSIONS[dist]


def _pinned_version(name: str, requirements: str, project_root: Path) -> str:
    path = project_root / requirements
    try:
        text = path.read_bytes()
    except OSError:
        return "no-requirements-file"
    pins = [line.split("==", 1)[1].strip() for line in text.decode().splitlines()
            if line.split("==", 1)[0].strip().lower() == name.lower() and "==" in line]
    return f"{pins[0] if pins else 'unpinned'} (sha256 {hashlib.sha256(text).hexdigest()[:16]})"


class SourceError(ValueError):
    """A recording's raw input is missing or differs from what the registry pins."""


class SourceHasher:
    """Content hashes of raw inputs, memoised on (path, size, mtime_ns)."""

    def __init__(self, memo_path: Path):
        self.memo_path = memo_path
        try:
            self._memo = json.loads(memo_path.read_text())
        except (OSError, ValueError):
            self._memo = {}
        self._dirty = False

    def _file_hash(self, path: Path) -> str:
        st = path.stat()
        hit = self._memo.get(str(path))
        if hit and hit[0] == st.st_size and hit[1] == st.st_mtime_ns:
            return hit[2]
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            while chunk := fh.read(1 << 24):
                h.update(chunk)
        self._memo[str(path)] = [st.st_size, st.st_mtime_ns, h.hexdigest()]
        self._dirty = True
        return h.hexdigest()

    def content_hash(self, path: Path) -> str:
        if path.is_file():
            return self._file_hash(path)
        if path.is_dir():
            h = hashlib.sha256()
            for f in sorted(p for p in path.rglob("*") if p.is_file()):
                h.update(f"{f.relative_to(path).as_posix()}\0{self._file_hash(f)}\n".encode())
            return h.hexdigest()
        raise SourceError(f"not found: {path}")

    def save(self) -> None:
        if self._dirty:
            write_json_atomic(self.memo_path, self._memo)
            self._dirty = False


@dataclass
class PlannedNode:
    node: Node
    key: str | None
    record: dict | None
    cached: bool = False
    error: str | None = None          # planning failed for this node (e.g. bad source)
    damaged: str | None = None        # why its entry is damaged (found now, or set aside earlier)
    inputs: dict = field(default_factory=dict)
    context: dict = field(default_factory=dict)
    deps: list[Node] = field(default_factory=list)
    wants_out: bool = False             # the stage function takes the streaming writer `out`
    params: dict = field(default_factory=dict)  # as the stage receives them (typed like its defaults)


def unkeyed_params(params_class: str | None) -> frozenset[str]:
    """The fields a params class (``module:Class``) names in its ``unkeyed`` tuple (none without a
    class); a name that is not a field is an error."""
    if not params_class:
        return frozenset()
    from dataclasses import fields

    from aina_pipe.params.base import load_class

    cls = load_class(params_class)
    names = frozenset(getattr(cls, "unkeyed", ()))
    unknown = sorted(names - {f.name for f in fields(cls)})
    if unknown:
        raise ValueError(f"{params_class}.unkeyed names {unknown}, which are not its fields")
    return names


class Planner:
    def __init__(self, pipeline: Pipeline, store: Store, project_root: Path):
        self.pipeline = pipeline
        self.store = store
        self.project_root = Path(project_root)
        self.code = CodeFingerprinter(self.project_root, store.layout.memo / "code.json")
        self.sources = SourceHasher(store.layout.memo / "sources.json")
        self._code_cache: dict[str, dict] = {}
        self._unkeyed: dict[str, frozenset[str]] = {}

    def code_record(self, spec: StageSpec) -> dict:
        if spec.name not in self._code_cache:
            self._code_cache[spec.name] = {
                "modules": self.code.module_hashes(spec.module),
                "versions": {d: package_version(d, self.project_root) for d in sorted(spec.versions)},
            }
        return self._code_cache[spec.name]

    def keyed_params(self, spec: StageSpec) -> dict:
        """The params that enter the key: all but those its params class names ``unkeyed``."""
        if spec.name not in self._unkeyed:
            self._unkeyed[spec.name] = unkeyed_params(spec.params_class)
        return {k: v for k, v in spec.params.items() if k not in self._unkeyed[spec.name]}

    def plan(self, nodes: list[Node]) -> dict[Node, PlannedNode]:
        """Plan `nodes` (topologically ordered, closed under dependencies)."""
        planned: dict[Node, PlannedNode] = {}
        for node in nodes:
            planned[node] = self._plan_node(node, planned)
        self.code.save()
        self.sources.save()
        return planned

    def _plan_node(self, node: Node, planned: dict[Node, PlannedNode]) -> PlannedNode:
        spec = self.pipeline.stages[node.stage]
        inputs, input_keys, deps = {}, {}, []
        for inp in spec.inputs:
            ups = self.pipeline.input_items(spec, inp, node.item)
            many = not isinstance(ups, str)
            up_nodes = [Node(inp.stage, u) for u in (ups if many else [ups])]
            bad = [planned[u] for u in up_nodes if planned[u].key is None]
            if bad:
                return PlannedNode(node, None, None, error=f"upstream {bad[0].node.stage}[{bad[0].node.item}] cannot be planned",
                                   deps=up_nodes)
            deps.extend(up_nodes)
            if many:
                mapping = {u.item: planned[u].key for u in up_nodes}
                inputs[inp.name] = ["many", inp.stage, mapping]
                input_keys[inp.name] = mapping
            else:
                inputs[inp.name] = ["one", inp.stage, planned[up_nodes[0]].key]
                input_keys[inp.name] = planned[up_nodes[0]].key
        try:
            args = self.code.function_args(spec.module, spec.function)
            record = {"stage": spec.name, "fn": spec.fn, "code": self.code_record(spec),
                      "params": canonical(self.keyed_params(spec)), "inputs": input_keys}
        except (LookupError, SyntaxError, OSError, ValueError) as exc:
            return PlannedNode(node, None, None, error=f"stage {spec.name}: {exc}", deps=deps)
        accepted = set(args) - {"**"}
        unknown = [k for k in [*spec.params, *inputs] if k not in accepted] if "**" not in args else []
        if unknown:
            return PlannedNode(node, None, None, deps=deps, error=(
                f"stage {spec.name}: {spec.fn} takes no argument(s) {unknown} (its arguments: {sorted(accepted)})"))
        defaults = self.code.function_defaults(spec.module, spec.function)
        missing = sorted(a for a, t in defaults.items()
                         if t == "required" and a not in spec.params and a not in inputs and a not in _CONTEXT)
        if missing:
            return PlannedNode(node, None, None, deps=deps, error=(
                f"stage {spec.name}: {spec.fn} needs parameter(s) {missing} that neither pipeline.yaml nor a "
                f"params_class gives"))
        params = {k: _coerce(v, defaults.get(k)) for k, v in spec.params.items()}
        context = {}
        if "recording" in args and spec.per == "recording":
            rec = dict(self.pipeline.recordings[node.item])
            record["recording"] = canonical(rec)
            context["recording"] = rec
        if "task" in args:
            task = {k: v for k, v in self.pipeline.task.items() if k != "recordings"}
            if spec.task_fields is not None:
                task = TaskFields(task, spec.task_fields, spec.name)
            record["task"] = canonical(task)
            context["task"] = task
        if spec.source and (self.pipeline.recordings.get(node.item) or {}).get(spec.source):
            try:
                record["source"], context["recording"] = self._source(spec, node)
            except SourceError as exc:
                return PlannedNode(node, None, None, error=str(exc), deps=deps)
        key = key_of(record)
        problems = self.store.check_entry(spec.name, key)
        return PlannedNode(node, key, record, cached=problems == [], damaged=self._damage(spec.name, key, problems),
                           inputs=inputs, context=context, deps=deps, wants_out="out" in args, params=params)

    def _damage(self, stage: str, key: str, problems: list[str] | None) -> str | None:
        """Why the entry is damaged: what the cheap check found now, or (no entry) why it was set aside."""
        if problems:
            return brief(problems)
        return self.store.quarantined(stage, key) if problems is None else None

    def _source(self, spec: StageSpec, node: Node) -> tuple[dict, dict]:
        rec = dict(self.pipeline.recordings.get(node.item) or {})
        where = f"recording {node.item!r} (stage {spec.name})"
        raw = rec.get(spec.source)
        if not raw:
            raise SourceError(f"{where}: the registry gives no {spec.source!r} for it")
        path = Path(os.path.expanduser(str(raw)))
        path = path if path.is_absolute() else (self.project_root / path)
        try:
            digest = self.sources.content_hash(path.resolve())
        except SourceError:
            raise SourceError(f"{where}: source {raw!r} not found (looked at {path})") from None
        pinned = rec.get("sha256")
        if pinned and pinned != digest:
            raise SourceError(f"{where}: source {raw!r} has sha256 {digest[:16]}…, the registry pins {str(pinned)[:16]}…")
        rec[spec.source] = str(path.resolve())
        return {"field": spec.source, "sha256": digest}, rec


def _coerce(value, default_type: str | None):
    """1 and 1.0 share a key, so the stage must not see a difference: give numbers the type
    of the function's literal default."""
    if default_type == "float" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if default_type == "int" and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def match_items(nodes: list[Node], stage: str | None, items_glob: str | None) -> set[Node]:
    """Nodes of `stage` whose item matches the glob (all items when no glob)."""
    return {n for n in nodes if n.stage == stage and (not items_glob or fnmatch.fnmatchcase(n.item, items_glob))}
