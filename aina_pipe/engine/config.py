"""Configuration: `pipeline.yaml` composed with Hydra's compose API (no chdir, no
outputs/ folders), the task from `data_registry/<task>.yaml`, plus overrides.

User-facing override spellings are translated to Hydra's:
  task=drawer              -> data_registry@task=drawer
  track.num_points=300     -> stages.track.params.num_points=300
  executor=dask            -> ++executor.name=dask   (executor.* and cache.* keys may be new: ++)
The composed, resolved config is memoised as JSON under the user cache dir,
keyed by the contents of every YAML file that can take part and the overrides,
so a cached `aina status` does not import Hydra at all. Configs that read the
environment or the clock (${oc.env:…}, ${now:…}), and configs holding a URL with
credentials (never written to disk), are composed afresh every time. ``${shared:<path>}`` is a
path under the shared data folder (``aina_pipe.sources.shared``: ``$AINA_SHARED_DIR`` or
``../shared`` beside the checkout); that folder enters the memo's key.

A stage that names a ``params_class`` (``module:Class``, a dataclass of ``aina_pipe.params``)
takes its defaults from that class: the defaults list's ``stage_params`` entry is the class
defaults of every such stage, which pipeline.yaml then overrides (so its links between stages,
``${stages.<stage>.params.<param>}``, see every parameter). The resolved params are checked and
coerced by the class (every parameter present, each of its declared type, range and choices).
A top-level ``<block>_class: module:Class`` (``layout_class``: the in-scene layout) adds the block
``<block>`` to that entry: the class's ``defaults()``, checked after composing by its ``of(mapping)``,
so pipeline.yaml holds no copy and ``<block>.<field>=…`` overrides it.

Mistakes are one ConfigError line: a malformed YAML file (its name and line), an unknown
task or stage parameter, a parameter of the wrong type or value (``<stage>.<param>``; for a stage
without a params_class: not the type of its value in pipeline.yaml, null always accepted).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

from aina_pipe.engine.redact import has_userinfo, redact_text

PIPELINE_FILE = "pipeline.yaml"
REGISTRY_DIR = "data_registry"
STAGE_PARAMS = "stage_params"  # the defaults-list entry holding the params classes' defaults
_PARAMS_CLASS = re.compile(rb"_class:\s*['\"]?([\w.]+):")  # a stage's params_class or a top-level <block>_class
BLOCK_CLASS = "_class"  # a top-level `<block>_class: module:Class` registers the block <block> from Class's defaults


class ConfigError(ValueError):
    pass


def find_project_root(start: Path | None = None) -> Path:
    """The directory holding pipeline.yaml: $AINA_PROJECT, else the nearest parent of
    the working directory, else the checkout this package was installed from."""
    env = os.environ.get("AINA_PROJECT")
    if env:
        root = Path(env).expanduser().resolve()
        if not (root / PIPELINE_FILE).is_file():
            raise ConfigError(f"AINA_PROJECT={env} has no {PIPELINE_FILE}")
        return root
    here = (start or Path.cwd()).resolve()
    for d in (here, *here.parents):
        if (d / PIPELINE_FILE).is_file():
            return d
    pkg_root = Path(__file__).resolve().parents[2]
    if (pkg_root / PIPELINE_FILE).is_file():
        return pkg_root
    raise ConfigError(f"no {PIPELINE_FILE} found in {here} or its parents (set AINA_PROJECT)")


def _memo_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "aina-pipe" / "compose"


_VOLATILE = (b"${oc.env", b"${now", b"${oc.decode")  # resolvers whose value is not in the files


def _inputs_digest(root: Path, overrides: list[str]) -> str | None:
    """sha256 over every YAML file composition can read (the project's top-level *.yaml and
    data_registry/**), the overrides, this module and the Hydra/OmegaConf versions. None
    when a file or override uses a resolver that reads the environment or the clock."""
    from importlib import metadata

    from aina_pipe.sources.shared import shared_dir

    h = hashlib.sha256(b"aina-compose-v3\0")
    h.update(Path(__file__).read_bytes())
    h.update(str(shared_dir()).encode() + b"\0")  # what ${shared:…} resolves against
    for f in _params_sources(root):
        h.update(str(f).encode() + b"\0" + f.read_bytes() + b"\0")
    for dist in ("hydra-core", "omegaconf"):
        try:
            h.update(metadata.version(dist).encode())
        except metadata.PackageNotFoundError:
            pass
    files = [*sorted(root.glob("*.yaml")), *sorted((root / REGISTRY_DIR).rglob("*.yaml"))]
    for f in files:
        data = f.read_bytes()
        if any(v in data for v in _VOLATILE):
            return None
        h.update(str(f.relative_to(root)).encode() + b"\0" + data + b"\0")
    if any("${" in o for o in overrides):
        return None
    h.update(json.dumps(overrides).encode())
    return h.hexdigest()


def _params_sources(root: Path) -> list[Path]:
    """The Python files of the packages holding pipeline.yaml's params classes (their defaults
    enter the composed config), found without importing them."""
    from importlib.util import find_spec

    try:
        modules = set(_PARAMS_CLASS.findall((root / PIPELINE_FILE).read_bytes()))
    except OSError:
        return []
    dirs = set()
    for module in sorted(m.decode() for m in modules):
        top, *rest = module.split(".")
        spec = find_spec(top)
        if spec is None or not spec.submodule_search_locations:
            continue
        dirs.add(Path(list(spec.submodule_search_locations)[0]).joinpath(*rest[:-1]))
    return [f for d in sorted(dirs) for f in sorted(d.glob("*.py"))]


def params_classes(pipeline_yaml: dict) -> dict:
    """{stage: its params class} for the stages of pipeline.yaml that name one."""
    from aina_pipe.params.base import ParamError, load_class

    out = {}
    for stage, body in (pipeline_yaml.get("stages") or {}).items():
        path = (body or {}).get("params_class")
        if path:
            try:
                out[stage] = load_class(str(path))
            except ParamError as exc:
                raise ConfigError(f"{PIPELINE_FILE}: stage {stage}: {exc}") from None
    return out


def block_classes(pipeline_yaml: dict) -> dict:
    """{block: its class} for pipeline.yaml's top-level ``<block>_class: module:Class`` entries."""
    from aina_pipe.params.base import ParamError, load_dataclass

    out = {}
    for key, path in pipeline_yaml.items():
        if isinstance(key, str) and key.endswith(BLOCK_CLASS) and isinstance(path, str):
            try:
                out[key.removesuffix(BLOCK_CLASS)] = load_dataclass(path)
            except ParamError as exc:
                raise ConfigError(f"{PIPELINE_FILE}: {key}: {exc}") from None
    return out


def translate_overrides(overrides: list[str], pipeline_yaml: dict) -> list[str]:
    stages, blocks = pipeline_yaml.get("stages") or {}, block_classes(pipeline_yaml)
    top = (set(pipeline_yaml) | set(blocks)) - {"defaults"}
    out = []
    for o in overrides:
        if "=" not in o:
            raise ConfigError(f"override {redact_text(o)!r} is not of the form key=value")
        key, _, value = o.partition("=")
        prefix = ""
        while key and key[0] in "+~":
            prefix, key = prefix + key[0], key[1:]
        if key == "task":
            key = f"{REGISTRY_DIR}@task"
        elif key == "executor" or key.startswith(("executor.", "cache.")):
            # engine settings are free-form (executor address, remote options, …): add or override
            key = "executor.name" if key == "executor" else key
            prefix = "++"
        else:
            head = key.split(".", 1)[0]
            if head in blocks and "." in key and "+" not in prefix:
                _check_field_known(head, key.split(".")[1], blocks[head])
            if head in stages and head not in top and "." in key:
                if "+" not in prefix:
                    _check_param_known(head, key.split(".")[1], stages[head])
                key = f"stages.{head}.params.{key.split('.', 1)[1]}"
        out.append(f"{prefix}{key}={value}")
    return out


def _check_param_known(stage: str, param: str, body: dict | None) -> None:
    """An override of a stage parameter neither pipeline.yaml nor the stage's params class
    declares is a typo (+ adds one, to a stage without a params class)."""
    declared = list(((body or {}).get("params") or {}))
    if (body or {}).get("params_class"):
        from dataclasses import fields

        names = [f.name for f in fields(params_classes({"stages": {stage: body}})[stage])]
        declared = names + [p for p in declared if p not in names]
    if param not in declared:
        known = f"its params: {', '.join(declared)}" if declared else "it declares no params"
        hint = f"; `aina params {stage}` lists them" if (body or {}).get("params_class") else \
            f"; +{stage}.{param}=… adds one"
        raise ConfigError(f"unknown parameter {stage}.{param} ({known}{hint})")


def _check_field_known(block: str, name: str, cls: type) -> None:
    """An override of a field the block's class does not declare is a typo."""
    from dataclasses import fields

    names = [f.name for f in fields(cls)]
    if name not in names:
        raise ConfigError(f"unknown parameter {block}.{name} (its fields: {', '.join(names)}; "
                          f"`aina params {block}` lists them)")


def _fits(value, declared) -> bool:
    """Whether an override's value has the type of the value pipeline.yaml declares."""
    if declared is None or value is None or (isinstance(declared, str) and "${" in declared):
        return True
    if isinstance(declared, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(declared, bool)
    if isinstance(declared, float):
        return isinstance(value, (int, float))
    if isinstance(declared, int):
        return isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    for kind in (str, list, dict):
        if isinstance(declared, kind):
            return isinstance(value, kind)
    return True


def check_params(resolved: dict, classes: dict) -> None:
    """Every stage's resolved params checked and coerced (in place) by its params class."""
    for stage, cls in classes.items():
        body = (resolved.get("stages") or {}).get(stage) or {}
        body["params"] = _checked(cls, body.get("params"))


def check_blocks(resolved: dict, blocks: dict) -> None:
    """Every registered top-level block checked and normalised (in place) by its class's ``of``."""
    for name, cls in blocks.items():
        try:
            resolved[name] = cls.of(resolved.get(name)).as_dict()
        except (TypeError, ValueError) as exc:
            text = str(exc)
            raise ConfigError(text if text.startswith(name) else f"{name}: {text}") from None


def _checked(cls, params: dict | None) -> dict:
    """``params`` through the class: complete, coerced, or a ConfigError naming ``<stage>.<param>``."""
    from aina_pipe.params.base import ParamError

    try:
        return cls.from_config(params).to_dict()
    except ParamError as exc:
        raise ConfigError(str(exc)) from None


def stage_params(root: Path, stage: str, overrides: list[str] = (), **values) -> dict:
    """One stage's params as `aina run` composes them (pipeline.yaml, its params class, the
    overrides), then ``values`` over them, checked by the class: what tests and benchmarks that
    call a stage function directly pass it."""
    root = Path(root)
    params = {**(compose_config(root, list(overrides))["stages"][stage].get("params") or {}), **values}
    classes = params_classes(_load_yaml(root / PIPELINE_FILE, root) or {})
    return _checked(classes[stage], params) if stage in classes else params


def check_param_types(pipeline_yaml: dict, resolved: dict, classes: dict | None = None) -> None:
    """Every parameter of a stage without a params class must have the type of its value in
    pipeline.yaml."""
    bad = []
    for stage, body in (pipeline_yaml.get("stages") or {}).items():
        if stage in (classes or {}):
            continue
        given = ((resolved.get("stages") or {}).get(stage) or {}).get("params") or {}
        for param, declared in ((body or {}).get("params") or {}).items():
            if param in given and not _fits(given[param], declared):
                bad.append(f"{stage}.{param}={given[param]!r}: expected {type(declared).__name__} "
                           f"(pipeline.yaml has {declared!r})")
    if bad:
        raise ConfigError("wrong parameter type: " + "; ".join(bad))


def compose_config(root: Path, overrides: list[str] = ()) -> dict:
    """The resolved config as plain dicts/lists."""
    overrides = list(overrides)
    digest = _inputs_digest(root, overrides)
    if digest is None:
        return _compose_with_hydra(root, overrides)
    memo = _memo_dir() / f"{digest}.json"
    try:
        return json.loads(memo.read_text())
    except (OSError, ValueError):
        pass
    cfg = _compose_with_hydra(root, overrides)
    if has_userinfo(json.dumps(cfg)):
        return cfg  # a URL with credentials: secrets are not written to disk
    try:
        memo.parent.mkdir(parents=True, exist_ok=True)
        tmp = memo.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(cfg))
        os.replace(tmp, memo)
    except OSError:
        pass  # a read-only home only costs speed
    return cfg


def _register_resolvers() -> None:
    """``${shared:<path>}``: ``<path>`` under the shared data folder, absolute."""
    from omegaconf import OmegaConf

    from aina_pipe.sources.shared import shared_dir

    OmegaConf.register_new_resolver("shared", lambda path="": str(shared_dir() / str(path)), replace=True)


def _load_yaml(path: Path, root: Path):
    """A YAML file's content; a ConfigError naming the file and line if it is malformed."""
    import yaml

    try:
        with open(path) as fh:
            return yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise ConfigError(_yaml_problem(exc, root)) from None


def _yaml_problem(exc, root: Path) -> str:
    """'data_registry/x.yaml, line 4, column 6: expected …' from a yaml error."""
    mark = getattr(exc, "problem_mark", None)
    if mark is None:
        return f"malformed YAML: {exc}"
    name = Path(mark.name)
    where = name.relative_to(root) if name.is_relative_to(root) else name
    return f"{where}, line {mark.line + 1}, column {mark.column + 1}: {exc.problem or exc}"


def _check_task(root: Path, overrides: list[str]) -> None:
    """task=<name> must be a file in data_registry/."""
    for o in overrides:
        name = o.split("=", 1)[1] if o.lstrip("+~").startswith("task=") else None
        if name is not None and not (root / REGISTRY_DIR / f"{name}.yaml").is_file():
            tasks = sorted(p.stem for p in (root / REGISTRY_DIR).glob("*.yaml"))
            raise ConfigError(f"unknown task {name!r}; tasks in {REGISTRY_DIR}/: {', '.join(tasks)}")


def _hydra_message(exc: Exception, overrides: list[str]) -> str:
    """Hydra's message without its config search path, overrides without credentials."""
    text = " ".join(str(exc).split("\nConfig search path", 1)[0].split())
    return redact_text(f"cannot compose the config with overrides {overrides}: {text}")


def _compose_with_hydra(root: Path, overrides: list[str]) -> dict:
    import yaml
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    raw = _load_yaml(root / PIPELINE_FILE, root) or {}
    _register_resolvers()
    hydra_overrides = translate_overrides(overrides, raw)
    _check_task(root, overrides)
    classes, blocks = params_classes(raw), block_classes(raw)
    _store_stage_params(raw, classes, blocks)
    try:
        with initialize_config_dir(config_dir=str(root), version_base="1.3", job_name="aina"):
            cfg = compose(config_name=PIPELINE_FILE.removesuffix(".yaml"), overrides=hydra_overrides)
        resolved = OmegaConf.to_container(cfg, resolve=True)
    except yaml.YAMLError as exc:
        raise ConfigError(_yaml_problem(exc, root)) from None
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(_hydra_message(exc, overrides)) from None
    task = resolved.get("task") or {}
    choice = next((o.split("=", 1)[1] for o in reversed(hydra_overrides) if o.startswith(f"{REGISTRY_DIR}@task=")), None)
    if choice and task.get("name") != choice:
        raise ConfigError(f"{REGISTRY_DIR}/{choice}.yaml must say name: {choice} (it says {task.get('name')!r})")
    check_blocks(resolved, blocks)
    check_params(resolved, classes)
    check_param_types(raw, resolved, classes)
    return resolved


def _store_stage_params(raw: dict, classes: dict, blocks: dict) -> None:
    """Register the params classes' defaults and the top-level blocks' (``<block>_class``) as the
    config ``stage_params``, which pipeline.yaml's defaults list must name before ``_self_``."""
    if not classes and not blocks:
        return
    from hydra.core.config_store import ConfigStore

    listed = [d for d in raw.get("defaults") or [] if d == STAGE_PARAMS]
    if not listed:
        raise ConfigError(f"{PIPELINE_FILE}: stages name a params_class (or a block a <block>_class), so its defaults "
                          f"list must hold '- {STAGE_PARAMS}' before '- _self_'")
    node = {name: cls.defaults() for name, cls in blocks.items()}
    node["stages"] = {stage: {"params": cls.defaults()} for stage, cls in classes.items()}
    ConfigStore.instance().store(name=STAGE_PARAMS, node=node)
