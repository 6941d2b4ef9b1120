"""The base of every stage's parameter class: a frozen dataclass whose field defaults are the
stage's only defaults, checked (types, ranges, choices) when it is made.

A field is declared with :func:`param` (its checks) and documented by the comment on its line
and the comment-only lines right below it: comments stay out of the stage's code fingerprint, so
rewording a parameter's help re-runs nothing. ``aina params STAGE`` prints them (:func:`describe`).
Numbers are coerced to the annotated type (``1`` for a float field is ``1.0``), so two spellings
of one value share a key and the stage sees one type.
"""
from __future__ import annotations

import copy
import dataclasses
import importlib
import inspect
import io
import tokenize
import types
import typing
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar


class ParamError(ValueError):
    """A stage parameter of the wrong type or value: one line naming ``<stage>.<param>``."""


def param(default, *, choices=None, ge=None, gt=None, le=None, lt=None, each_ge=None):
    """A parameter field: ``default`` (lists and dicts are copied per instance), the values it may
    take (``choices``), bounds (``ge`` >=, ``gt`` >, ``le`` <=, ``lt`` <) and, for a list, a lower
    bound on each element (``each_ge``)."""
    meta = {"choices": tuple(choices) if choices is not None else None,
            "ge": ge, "gt": gt, "le": le, "lt": lt, "each_ge": each_ge}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: copy.deepcopy(d), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class StageParams:
    """One stage's parameters; subclasses set ``stage`` and declare fields with :func:`param`.
    A subclass's ``unkeyed`` (a tuple of field names, class attribute) names the parameters that
    change how the stage runs, not what it computes (e.g. worker processes): the planner leaves
    them out of the stage's cache keys."""

    stage: ClassVar[str] = ""

    def __post_init__(self):
        hints = typing.get_type_hints(type(self))
        for f in fields(self):
            where = f"{self.stage}.{f.name}"
            value = _conform(where, getattr(self, f.name), hints[f.name])
            _check_bounds(where, value, f.metadata)
            object.__setattr__(self, f.name, value)
        self.check()

    def check(self) -> None:
        """Rules across fields (raise :class:`ParamError` naming ``<stage>.<param>``)."""

    @classmethod
    def from_config(cls, params: dict | None) -> "StageParams":
        """The parameters from a config mapping; a key the class does not declare is an error."""
        params = dict(params or {})
        names = [f.name for f in fields(cls)]
        unknown = [k for k in params if k not in names]
        if unknown:
            raise ParamError(f"unknown parameter {cls.stage}.{unknown[0]} (its params: {', '.join(names)})")
        return cls(**params)

    def to_dict(self) -> dict:
        """{param: value}, as the stage function receives them."""
        return {f.name: copy.deepcopy(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def defaults(cls) -> dict:
        return cls().to_dict()


def _load(path: str, what: str):
    """The object named ``module.path:Name``; a ParamError saying ``what`` could not be loaded."""
    module, _, name = path.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ParamError(f"{what}{path!r} cannot be loaded: {exc}") from None


def load_class(path: str) -> type[StageParams]:
    """The class named ``module.path:ClassName``."""
    cls = _load(path, "params_class ")
    if not (isinstance(cls, type) and issubclass(cls, StageParams)):
        raise ParamError(f"params_class {path!r} is not a StageParams dataclass")
    return cls


def load_dataclass(path: str) -> type:
    """The dataclass named ``module.path:ClassName`` with ``defaults()`` (its fields' dict form),
    ``of(mapping)`` (an instance, checked) and ``as_dict()``: a top-level block of pipeline.yaml
    (``layout_class``)."""
    cls = _load(path, "")
    if not (dataclasses.is_dataclass(cls) and all(callable(getattr(cls, m, None)) for m in ("defaults", "of", "as_dict"))):
        raise ParamError(f"{path!r} is not a dataclass with defaults(), of() and as_dict()")
    return cls


def _type_name(tp) -> str:
    if tp is type(None):
        return "null"
    if isinstance(tp, type) and not typing.get_args(tp):
        return tp.__name__
    return str(tp).replace("typing.", "").replace("NoneType", "None")


def _conform(where: str, value, tp):
    """``value`` as type ``tp`` (numbers coerced, lists element-wise); a ParamError otherwise."""
    ok, out = _try(value, tp)
    if not ok:
        raise ParamError(f"wrong parameter type: {where}={value!r}: expected {_type_name(tp)}")
    return out


def _try(value, tp) -> tuple[bool, Any]:
    if tp is Any:
        return True, value
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        for arg in args:
            ok, out = _try(value, arg)
            if ok:
                return True, out
        return False, value
    if tp is type(None):
        return value is None, value
    if tp is bool:
        return isinstance(value, bool), value
    if tp is int:
        if isinstance(value, bool):
            return False, value
        if isinstance(value, float) and value.is_integer():
            return True, int(value)
        return isinstance(value, int), value
    if tp is float:
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        return number, float(value) if number else value
    if tp is str:
        return isinstance(value, str), value
    if tp is list or origin is list:
        if not isinstance(value, (list, tuple)):
            return False, value
        if not args:
            return True, list(value)
        items = [_try(v, args[0]) for v in value]
        return all(ok for ok, _ in items), [v for _, v in items]
    if tp is dict or origin is dict:
        if not isinstance(value, dict):
            return False, value
        if len(args) != 2:
            return True, dict(value)
        items = {k: _try(v, args[1]) for k, v in value.items()}
        return all(ok for ok, _ in items.values()), {k: v for k, (_, v) in items.items()}
    return isinstance(value, tp), value


def _check_bounds(where: str, value, meta) -> None:
    if value is None:
        return
    choices = meta.get("choices")
    if choices is not None and not any(value == c and type(value) is type(c) for c in choices):
        raise ParamError(f"{where}={value!r}: must be one of {', '.join(map(repr, choices))}")
    for key, holds, word in (("ge", lambda v, b: v >= b, ">="), ("gt", lambda v, b: v > b, ">"),
                             ("le", lambda v, b: v <= b, "<="), ("lt", lambda v, b: v < b, "<")):
        bound = meta.get(key)
        if bound is not None and isinstance(value, (int, float)) and not holds(value, bound):
            raise ParamError(f"{where}={value!r}: must be {word} {bound}")
    bound = meta.get("each_ge")
    if bound is not None and isinstance(value, list) and any(v < bound for v in value):
        raise ParamError(f"{where}={value!r}: every value must be >= {bound}")


def field_docs(cls: type) -> dict[str, str]:
    """{field: its help}: the comment on the field's line and the comment-only lines below it,
    over the class and its bases (a subclass's comment wins)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object or not dataclasses.is_dataclass(klass):
            continue
        try:
            source = inspect.getsource(klass)
        except (OSError, TypeError):
            continue
        docs.update(_comments(source, {f.name for f in fields(klass)}))
    return docs


def _comments(source: str, names: set[str]) -> dict[str, str]:
    lines = source.splitlines()
    comment_at: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comment_at[tok.start[0]] = tok.string.lstrip("#").strip()
    out: dict[str, str] = {}
    for i, line in enumerate(lines, start=1):
        head = line.strip().split(":", 1)[0]
        if head in names and line.startswith("    ") and not line.startswith("     "):
            parts = [comment_at[i]] if i in comment_at else []
            j = i + 1
            while j <= len(lines) and lines[j - 1].strip().startswith("#"):
                parts.append(comment_at.get(j, ""))
                j += 1
            out[head] = " ".join(p for p in parts if p)
    return out


def describe(cls: type[StageParams], values: dict | None = None) -> list[dict]:
    """[{name, type, default, value, doc}] of a stage's parameters (``value``: the composed one)."""
    hints, docs, defaults = typing.get_type_hints(cls), field_docs(cls), cls.defaults()
    return [{"name": f.name, "type": _type_name(hints[f.name]), "default": defaults[f.name],
             "value": (values or {}).get(f.name, defaults[f.name]), "doc": docs.get(f.name, "")}
            for f in fields(cls)]


def checked_layout(stage: str, layout) -> dict:
    """A `layout` parameter as SceneLayout's dict form; a bad one is a ParamError naming it."""
    from aina_pipe.world.layout import SceneLayout

    try:
        return SceneLayout.of(layout).as_dict()
    except (TypeError, ValueError) as exc:
        raise ParamError(f"{stage}.{exc}" if str(exc).startswith("layout") else f"{stage}.layout: {exc}") from None
