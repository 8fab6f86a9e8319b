"""The package's layers run one way: cli -> analysis, io -> simulation -> core.

Every import of a pycollide module (at the top of a file or inside a
function, in Python and in Cython) is read from the source and checked
against the layer of the importing file.  analysis and io are siblings: neither
imports the other.  Nothing imports cli but ``pycollide/__main__.py``.  No
``except ImportError`` around the project's own modules may swallow the error.
"""
from __future__ import annotations

import ast
import os
import re

import pytest

PKG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "pycollide")

# rank of each layer; a module may import its own layer's modules and lower ranks
RANK = {"core": 0, "simulation": 1, "io": 2, "analysis": 2, "cli": 3}
# the package's own __init__ is the public facade over all layers but cli
FACADE = {"pycollide", "pycollide.__main__"}


def _layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in ("core", "io", "analysis", "cli"):
        return parts[1]
    return "simulation"            # scene, simulation, frames, generate, _version


def _module_name(path: str) -> str:
    rel = os.path.relpath(path, os.path.dirname(PKG))
    mod = rel.rsplit(".", 1)[0].replace(os.sep, ".")
    return mod[: -len(".__init__")] if mod.endswith(".__init__") else mod


def _resolve(importer: str, is_pkg: bool, level: int, target: str) -> str:
    if level == 0:
        return target
    base = importer.split(".")
    if not is_pkg:
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def _sources():
    for root, _, files in os.walk(PKG):
        for f in files:
            if f.endswith((".py", ".pyx", ".pxd")):
                yield os.path.join(root, f)


def _imports(path: str):
    """(line, absolute module) of every pycollide import in the file."""
    mod = _module_name(path)
    is_pkg = path.endswith("__init__.py")
    text = open(path).read()
    out = []
    if path.endswith(".py"):
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ImportFrom):
                target = _resolve(mod, is_pkg, node.level, node.module or "")
                names = [target + "." + a.name for a in node.names] if not node.module else [target]
                out += [(node.lineno, t) for t in names]
            elif isinstance(node, ast.Import):
                out += [(node.lineno, a.name) for a in node.names]
    else:
        for k, line in enumerate(text.splitlines(), 1):
            m = re.match(r"\s*from\s+(\.*)([\w.]*)\s+c?import\b", line)
            if m:
                out.append((k, _resolve(mod, False, len(m.group(1)), m.group(2))))
            m = re.match(r"\s*c?import\s+([\w.]+)", line)
            if m:
                out.append((k, m.group(1)))
    return [(k, t) for k, t in out if t == "pycollide" or t.startswith("pycollide.")]


def test_the_scan_sees_every_layer():
    layers = {_layer(_module_name(p)) for p in _sources()}
    assert layers == set(RANK)
    # and it reads function-level and Cython imports too
    found = {t for p in _sources() for _, t in _imports(p)}
    assert "pycollide.core._hash" in found and "pycollide.core._system" in found


def test_layers_run_one_way():
    bad = []
    for path in _sources():
        mod = _module_name(path)
        if mod in FACADE:
            continue
        mine = _layer(mod)
        for line, target in _imports(path):
            theirs = _layer(target)
            if target == "pycollide" or theirs == mine:
                if target == "pycollide" and mine != "cli":
                    bad.append(f"{mod}:{line} imports the package facade 'pycollide'")
                continue
            if RANK[theirs] >= RANK[mine]:
                bad.append(f"{mod}:{line} ({mine}) imports {target} ({theirs})")
    assert not bad, "\n".join(bad)


def test_nothing_imports_cli():
    users = [f"{_module_name(p)}:{line}" for p in _sources() for line, t in _imports(p)
             if _layer(t) == "cli" and _layer(_module_name(p)) != "cli"
             and _module_name(p) != "pycollide.__main__"]
    assert not users


def _catches_import_error(handler: ast.ExceptHandler) -> bool:
    names = []
    t = handler.type
    for n in (t.elts if isinstance(t, ast.Tuple) else [t]):
        if isinstance(n, ast.Name):
            names.append(n.id)
    return bool({"ImportError", "ModuleNotFoundError"} & set(names))


@pytest.mark.parametrize("path", [p for p in _sources() if p.endswith(".py")],
                         ids=lambda p: os.path.relpath(p, PKG))
def test_no_import_error_swallowed_around_own_modules(path):
    tree = ast.parse(open(path).read())
    mod = _module_name(path)
    for node in ast.walk(tree):
        if not isinstance(node, ast.Try):
            continue
        own = any(isinstance(n, (ast.Import, ast.ImportFrom))
                  and (getattr(n, "level", 0) > 0
                       or any(a.name.startswith("pycollide") for a in getattr(n, "names", []))
                       or (getattr(n, "module", "") or "").startswith("pycollide"))
                  for stmt in node.body for n in ast.walk(stmt))
        for h in node.handlers:
            if own and _catches_import_error(h):
                reraises = any(isinstance(n, ast.Raise) for n in ast.walk(h))
                assert reraises, f"{mod}:{h.lineno} swallows an ImportError of the project's own code"
