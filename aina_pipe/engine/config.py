"""Configuration: `pipeline.yaml` composed with Hydra's compose API (no chdir, no
outputs/ folders), the task from `data_registry/<task>.yaml`, plus overrides.

User-facing override spellings are translated to Hydra's:
  task=drawer              -> data_registry@task=drawer
  track.num_points=300     -> stages.track.params.num_points=300
  executor=dask            -> ++executor.name=dask   (executor.* and cache.* keys may be new: ++)
The composed, resolved config is memoised as JSON under the user cache dir,
keyed by the contents of every YAML file that can take part and the overrides,
so a cached `aina status` does not import Hydra at all. Configs that read the
environment or the clock (${oc.env:…}, ${now:…}) are composed afresh every time.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

PIPELINE_FILE = "pipeline.yaml"
REGISTRY_DIR = "data_registry"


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

    h = hashlib.sha256(b"aina-compose-v2\0")
    h.update(Path(__file__).read_bytes())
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


def translate_overrides(overrides: list[str], pipeline_yaml: dict) -> list[str]:
    stages = set((pipeline_yaml.get("stages") or {}))
    top = set(pipeline_yaml) - {"defaults"}
    out = []
    for o in overrides:
        if "=" not in o:
            raise ConfigError(f"override {o!r} is not of the form key=value")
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
            if head in stages and head not in top and "." in key:
                key = f"stages.{head}.params.{key.split('.', 1)[1]}"
        out.append(f"{prefix}{key}={value}")
    return out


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
    try:
        memo.parent.mkdir(parents=True, exist_ok=True)
        tmp = memo.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(cfg))
        os.replace(tmp, memo)
    except OSError:
        pass  # a read-only home only costs speed
    return cfg


def _compose_with_hydra(root: Path, overrides: list[str]) -> dict:
    import yaml
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    raw = yaml.safe_load((root / PIPELINE_FILE).read_text()) or {}
    hydra_overrides = translate_overrides(overrides, raw)
    try:
        with initialize_config_dir(config_dir=str(root), version_base="1.3", job_name="aina"):
            cfg = compose(config_name=PIPELINE_FILE.removesuffix(".yaml"), overrides=hydra_overrides)
        resolved = OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException) as exc:
        tasks = sorted(p.stem for p in (root / REGISTRY_DIR).glob("*.yaml"))
        raise ConfigError(f"cannot compose the config with overrides {overrides}: {exc}\n"
                          f"(tasks in {REGISTRY_DIR}/: {', '.join(tasks)})") from None
    task = resolved.get("task") or {}
    choice = next((o.split("=", 1)[1] for o in reversed(hydra_overrides) if o.startswith(f"{REGISTRY_DIR}@task=")), None)
    if choice and task.get("name") != choice:
        raise ConfigError(f"{REGISTRY_DIR}/{choice}.yaml must say name: {choice} (it says {task.get('name')!r})")
    return resolved
