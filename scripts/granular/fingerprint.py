"""Code fingerprints for Snakemake ``params:``: what a rule's code computes, not how it is written.

A fingerprint hashes the normalised syntax tree (``ast.dump`` without docstrings, positions or
comments) of a script and of every ``granular`` module in its import closure, found by reading the
``import`` statements (lazy ones inside functions too). A comment, docstring or formatting edit
therefore changes nothing; an edited function changes the fingerprint of every rule whose code
imports its module. An import of a ``granular`` module that does not exist raises
:class:`FingerprintError`.

:func:`function_fingerprint` narrows this to one function of a module and the module-level
definitions it uses (so a stability case reruns only when the code it exercises changes).
"""
from __future__ import annotations

import ast
import copy
import hashlib
from functools import lru_cache
from pathlib import Path

PACKAGE = "granular"
PACKAGE_DIR = Path(__file__).resolve().parent


class FingerprintError(ImportError):
    """An import names a module of the package that does not exist."""


def _strip_docstrings(tree):
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


@lru_cache(maxsize=None)
def normalised(source: str) -> str:   # keyed by the text: a DAG asks for each module many times
    """The syntax tree of ``source`` as text, without docstrings, comments or positions."""
    return ast.dump(_strip_docstrings(ast.parse(source)), include_attributes=False)


def _module_path(dotted: str) -> Path | None:
    """File of ``granular.a.b`` (module or package), or None."""
    parts = dotted.split(".")[1:]
    base = PACKAGE_DIR.joinpath(*parts) if parts else PACKAGE_DIR
    if parts and base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _tree(path: Path):
    return _parse(path.read_text())


@lru_cache(maxsize=None)
def _parse(text: str):   # keyed by the text, so an edited file is parsed anew
    return ast.parse(text)


def _top_level_defs(path: Path) -> dict:
    """name -> the module-level statements that bind it (defs, classes, assignments, imports)."""
    defs = {}
    for node in _tree(path).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names = [node.name]
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [(a.asname or a.name).split(".")[0] for a in node.names]
        else:
            names = []
        for n in names:
            defs.setdefault(n, []).append(node)
    return defs


def _defined_names(path: Path) -> set:
    return set(_top_level_defs(path))


def _imported_modules(nodes, package: str, where: str) -> set:
    """``granular`` modules named by the import statements among ``nodes`` (relative to ``package``)."""
    out = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == PACKAGE or a.name.startswith(PACKAGE + "."):
                    out.add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not (mod == PACKAGE or mod.startswith(PACKAGE + ".")):
                continue
            out.add(mod)
            mpath = _module_path(mod)
            for a in node.names:       # ``from granular import run``: a submodule, or a name of the package
                if _module_path(f"{mod}.{a.name}") is not None:
                    out.add(f"{mod}.{a.name}")
                elif mpath is not None and mpath.name == "__init__.py" and a.name != "*" \
                        and a.name not in _defined_names(mpath):
                    raise FingerprintError(f"{where}: 'from {mod} import {a.name}': {mod} has no module "
                                           f"or name {a.name!r}")
    for mod in out:
        if _module_path(mod) is None:
            raise FingerprintError(f"{where}: imports {mod!r}, which does not exist")
    return out


def _package_of(dotted: str) -> str:
    path = _module_path(dotted)
    return dotted if path.name == "__init__.py" else dotted.rsplit(".", 1)[0]


def closure(modules) -> list[str]:
    """Every ``granular`` module that importing ``modules`` can load, parent packages included."""
    todo, seen = list(modules), set()
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        if _module_path(mod) is None:
            raise FingerprintError(f"module {mod!r} does not exist")
        seen.add(mod)
        parts = mod.split(".")
        todo.extend(".".join(parts[:k]) for k in range(1, len(parts)))      # parents run first
        todo.extend(_module_imports(mod, _module_path(mod).read_text()))
    return sorted(seen)


@lru_cache(maxsize=None)
def _module_imports(mod: str, text: str) -> frozenset:   # keyed by the text, as _parse
    return frozenset(_imported_modules(ast.walk(_parse(text)), _package_of(mod), str(_module_path(mod))))


def _script_modules(path: Path) -> set:
    return _imported_modules(ast.walk(ast.parse(path.read_text())), PACKAGE, str(path))


def _hash(parts) -> str:
    h = hashlib.sha256()
    for name, text in parts:
        h.update(name.encode() + b"\0" + text.encode() + b"\0")
    return h.hexdigest()[:16]


def _module_parts(modules):
    return [(m, normalised(_module_path(m).read_text())) for m in closure(modules)]


def fingerprint(*targets) -> str:
    """Fingerprint of scripts (paths ending in ``.py``) and/or modules (``"engine"`` or
    ``"granular.engine"``) with their import closure."""
    modules, parts, scripts = set(), [], []
    for t in targets:
        t = str(t)
        if t.endswith(".py"):
            scripts.append(Path(t))
        else:
            modules.add(t if t.startswith(PACKAGE) else f"{PACKAGE}.{t}")
    for path in _with_siblings(scripts):
        parts.append((path.name, normalised(path.read_text())))
        modules |= _script_modules(path)
    return _hash(sorted(parts) + _module_parts(modules))


def _with_siblings(scripts) -> list:
    """The scripts and the sibling modules they import (e.g. scripts/_helpers.py), transitively."""
    todo, seen, out = [Path(p) for p in scripts], set(), []
    while todo:
        path = todo.pop()
        if path.resolve() in seen:
            continue
        seen.add(path.resolve())
        out.append(path)
        todo += _sibling_imports(path)
    return out


def script_modules(path) -> list[str]:
    """The granular modules a script's fingerprint covers: its imports', and its sibling modules'."""
    mods = set()
    for p in _with_siblings([path]):
        mods |= _script_modules(p)
    return closure(mods)


def _sibling_imports(path: Path) -> list:
    """Modules next to a script that it imports (``import _helpers``, ``from _helpers import run``)."""
    out = []
    for node in ast.walk(_parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module] if isinstance(node, ast.ImportFrom) and node.module and not node.level else []
        for name in names:
            sib = path.parent / f"{name.split('.')[0]}.py"
            if sib.is_file() and sib.resolve() != path.resolve():
                out.append(sib)
    return out


def source_fingerprint(path) -> str:
    """Fingerprint of one file's normalised source alone (not what it imports)."""
    path = Path(path)
    return _hash([(path.name, normalised(path.read_text()))])


def _function_parts(module: str, name: str, exclude=()):
    """(normalised text of ``name`` and the module-level definitions it uses, granular modules imported)."""
    module = module if module.startswith(PACKAGE) else f"{PACKAGE}.{module}"
    path = _module_path(module)
    if path is None:
        raise FingerprintError(f"module {module!r} does not exist")
    defs = _top_level_defs(path)
    if name not in defs:
        raise FingerprintError(f"{module} has no top-level {name!r}")
    todo, used, seen = [name], [], set()
    while todo:
        n = todo.pop()
        if n in seen or n not in defs or n in exclude:
            continue
        seen.add(n)
        for node in defs[n]:
            if node not in used:
                used.append(node)
            todo.extend(x.id for x in ast.walk(node) if isinstance(x, ast.Name))
    used.sort(key=lambda node: node.lineno)
    text = "\n".join(ast.dump(_strip_docstrings(ast.Module(body=[copy.deepcopy(node)], type_ignores=[])),
                              include_attributes=False) for node in used)
    imports = _imported_modules([x for node in used for x in ast.walk(node)], _package_of(module), str(path))
    return f"{module}:{name}", text, imports | {_package_of(module)}


def function_modules(module: str, name: str, exclude=()) -> list[str]:
    """The ``granular`` modules that function ``name`` of ``module`` can load (its closure)."""
    return closure(_function_parts(module, name, exclude)[2])


def function_fingerprint(module: str, name: str, exclude=()) -> str:
    """Fingerprint of function ``name`` of ``module``: its own code, the module-level definitions it
    refers to (transitively, except the names in ``exclude``, e.g. a registry of every case), and
    the closure of the ``granular`` modules those import (not the rest of ``module``)."""
    key, text, imports = _function_parts(module, name, exclude)
    return _hash([(key, text)] + _module_parts(imports))
