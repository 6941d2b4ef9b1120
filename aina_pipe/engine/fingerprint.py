"""Code fingerprints: the normalised AST of a module and of every project module it
imports, transitively (lazy imports inside functions included).

Docstrings, comments and formatting do not change a fingerprint; any change to
logic does. A stage module's top-level `visualize` (its Rerun view) is left out,
with the imports inside it: it changes no result. Per-file results are memoised on (size, mtime_ns) so a cached check
parses nothing.
"""
from __future__ import annotations

import ast
import hashlib
import json
import os
from pathlib import Path


class ModuleNotInProject(LookupError):
    pass


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


DISPLAY_ONLY_FUNCTIONS = frozenset({"visualize"})
_INFO_VERSION = 2  # of the memoised per-file record (2: signatures mark required keyword-only parameters)


def _result_relevant(tree: ast.Module) -> ast.Module:
    """A copy of the module without its display-only functions."""
    body = [n for n in tree.body
            if not (isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name in DISPLAY_ONLY_FUNCTIONS)]
    return ast.Module(body=body, type_ignores=tree.type_ignores)


def _dump_hash(tree: ast.AST) -> str:
    return hashlib.sha256(ast.dump(tree, annotate_fields=False, include_attributes=False).encode()).hexdigest()


def normalised_ast_hash(source: str, filename: str = "<src>") -> str:
    """sha256 of a module's AST without docstrings, comments or layout."""
    return _dump_hash(_strip_docstrings(ast.parse(source, filename=filename)))


def _signature(fn: ast.FunctionDef) -> list[tuple[str, str | None]]:
    """[(parameter, type of its literal default or None; "required" for a keyword-only one without
    a default)], '**' for a **kwargs catch-all."""
    a = fn.args
    positional = [*a.posonlyargs, *a.args]
    defaults: dict[str, ast.expr] = dict(zip([p.arg for p in positional][len(positional) - len(a.defaults):], a.defaults))
    defaults.update({p.arg: d for p, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None})
    out = []
    for p in (*positional, *a.kwonlyargs):
        d = defaults.get(p.arg)
        kind = type(d.value).__name__ if isinstance(d, ast.Constant) and d.value is not None else None
        required = p in a.kwonlyargs and p.arg not in defaults
        out.append((p.arg, "required" if required else kind))
    if a.kwarg:
        out.append(("**", None))
    return out


def _imported_names(tree: ast.AST, module: str, is_package: bool) -> list[tuple[str, list[str]]]:
    """(base module, imported names) pairs for every import statement in the tree."""
    out = []
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((alias.name, []) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".") if package else []
                parts = parts[: len(parts) - (node.level - 1)] if node.level > 1 else parts
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            out.append((base, [a.name for a in node.names]))
    return out


class CodeFingerprinter:
    """Fingerprints modules that live under `project_root` (its top-level packages)."""

    def __init__(self, project_root: str | Path, memo_path: str | Path | None = None):
        self.root = Path(project_root).resolve()
        self.memo_path = Path(memo_path) if memo_path else None
        self._memo: dict = {}
        self._dirty = False
        if self.memo_path and self.memo_path.exists():
            try:
                self._memo = json.loads(self.memo_path.read_text())
            except (OSError, ValueError):
                self._memo = {}
        self._closure: dict[str, dict[str, str]] = {}
        self._infos: dict[str, dict] = {}  # module -> info, checked against the file once per process

    # -- module files -------------------------------------------------------------------
    def module_file(self, module: str) -> Path | None:
        rel = Path(*module.split("."))
        for cand in (self.root / rel.with_suffix(".py"), self.root / rel / "__init__.py"):
            if cand.is_file():
                return cand
        return None

    def _imports(self, tree: ast.AST, module: str, is_package: bool) -> list[str]:
        deps = set()
        for base, names in _imported_names(tree, module, is_package):
            plain = not names
            for name in names:  # `from pkg import a, b`: every name that is a module counts
                if self.module_file(f"{base}.{name}") is not None:
                    deps.add(f"{base}.{name}")
                else:
                    plain = True
            if plain:  # `import a.b.c`, or `from a.b import func`: the deepest module that exists
                parts = base.split(".")
                for i in range(len(parts), 0, -1):
                    cand = ".".join(parts[:i])
                    if cand and self.module_file(cand) is not None:
                        deps.add(cand)
                        break
        return sorted(deps - {module})

    def _file_info(self, module: str) -> dict:
        """Hash, imports and functions of a module, in two variants: as a dependency
        (`hash`, `imports`) and as a stage module, without its display-only functions
        (`stage_hash`, `stage_imports`)."""
        if module in self._infos:
            return self._infos[module]
        path = self.module_file(module)
        if path is None:
            raise ModuleNotInProject(f"module {module!r} is not a file under {self.root}")
        st = os.stat(path)
        rel = str(path.relative_to(self.root))
        info = self._memo.get(rel)
        if info and info["size"] == st.st_size and info["mtime_ns"] == st.st_mtime_ns and info.get("v") == _INFO_VERSION:
            self._infos[module] = info
            return info
        source = path.read_text()
        tree = _strip_docstrings(ast.parse(source, filename=str(path)))
        is_package = path.name == "__init__.py"
        functions = {n.name: _signature(n) for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
        full_hash = _dump_hash(tree)
        full_imports = self._imports(tree, module, is_package)
        stage_tree = _result_relevant(tree)
        info = {
            "v": _INFO_VERSION, "size": st.st_size, "mtime_ns": st.st_mtime_ns,
            "hash": full_hash, "imports": full_imports,
            "stage_hash": _dump_hash(stage_tree), "stage_imports": self._imports(stage_tree, module, is_package),
            "functions": functions,
        }
        self._memo[rel] = info
        self._infos[module] = info
        self._dirty = True
        return info

    # -- public ------------------------------------------------------------------------
    def module_hashes(self, module: str) -> dict[str, str]:
        """{module: normalised AST hash} for stage module `module` and its project imports,
        transitively. The stage module's own `visualize` is left out."""
        if module in self._closure:
            return self._closure[module]
        root = self._file_info(module)
        seen: dict[str, str] = {module: root["stage_hash"]}
        todo = list(root["stage_imports"])
        while todo:
            m = todo.pop()
            if m in seen:
                continue
            info = self._file_info(m)
            seen[m] = info["hash"]
            todo.extend(d for d in info["imports"] if d not in seen)
        self._closure[module] = dict(sorted(seen.items()))
        return self._closure[module]

    def function_args(self, module: str, function: str) -> list[str]:
        """Parameter names of a top-level function, read from source (nothing is imported)."""
        return [a for a, _ in self._signature(module, function)]

    def function_defaults(self, module: str, function: str) -> dict[str, str]:
        """{parameter: type name of its literal default} ("float", "int", ...; "required": keyword-only
        without a default)."""
        return {a: t for a, t in self._signature(module, function) if t}

    def _signature(self, module: str, function: str) -> list:
        functions = self._file_info(module)["functions"]
        if function not in functions:
            raise LookupError(f"{module}.py defines no top-level function {function!r}")
        return functions[function]

    def save(self) -> None:
        if not (self._dirty and self.memo_path):
            return
        self.memo_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.memo_path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self._memo))
        os.replace(tmp, self.memo_path)
        self._dirty = False
