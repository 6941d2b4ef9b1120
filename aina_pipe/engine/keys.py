"""Cache keys: sha256 of a canonical JSON record.

Canonical form: mapping keys sorted, tuples as lists, integral floats spelled as
integers (1.0 == 1), other floats by their shortest round-trip repr, non-finite
floats as strings, numpy scalars/arrays as plain Python values.
"""
from __future__ import annotations

import hashlib
import json
import math
from typing import Any


class UnhashableParam(TypeError):
    pass


def canonical(value: Any) -> Any:
    """Return a JSON-ready value whose serialisation does not depend on spelling or order."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "Infinity" if value > 0 else "-Infinity"
        if value.is_integer() and abs(value) < 2**63:
            return int(value)
        return float(repr(value))
    if isinstance(value, dict) or hasattr(value, "items"):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                k = str(canonical(k))
            out[k] = canonical(v)
        return dict(sorted(out.items()))
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    # numpy scalars and arrays, without importing numpy
    if hasattr(value, "tolist") and hasattr(value, "dtype"):
        return canonical(value.tolist())
    if isinstance(value, (set, frozenset)):
        return sorted((canonical(v) for v in value), key=lambda v: json.dumps(v, sort_keys=True))
    raise UnhashableParam(f"cannot put a {type(value).__name__} into a cache key: {value!r}")


def canonical_json(value: Any) -> str:
    return json.dumps(canonical(value), sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def key_of(record: dict) -> str:
    """The cache key of a key record (64 hex digits)."""
    return hashlib.sha256(canonical_json(record).encode()).hexdigest()
