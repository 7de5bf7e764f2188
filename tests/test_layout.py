"""The package's layout shows its architecture: layers that import only downward, small functions.

Layers, lowest first: the base modules (interface, errors, status, userfile)
and the packaged data (models, scenarios); controllers; sim; design; io;
experiment; bench; cli. ``pr_sim/__init__.py`` (the Python API) and
``__main__.py`` sit on top of everything.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pr_sim

PKG = Path(pr_sim.__file__).resolve().parent
REPO = PKG.parent
LAYERS = {"base": 0, "models": 0, "scenarios": 0, "controllers": 1, "sim": 2, "design": 3, "io": 4,
          "experiment": 5, "bench": 6, "cli": 7}
BASE_MODULES = {"interface", "errors", "status", "userfile"}
CONTROLLER_INFRASTRUCTURE = {"registry", "guard", "builtin", "__init__"}
"""Modules of pr_sim.controllers that are not blocks (they may use pr_sim.errors and pr_sim.userfile)."""
LONG_FUNCTIONS_ALLOWED = {("sim/loop.py", "advance")}
"""The 1 kHz hot loop is one function on purpose (its docstring says why)."""


def _sources() -> dict[str, Path]:
    """Module name -> file, for pr_sim and the folders installed under it (controllers/, models/, scenarios/)."""
    out = {}
    for base, prefix in ((PKG, "pr_sim"), (REPO / "controllers", "pr_sim.controllers"),
                         (REPO / "models", "pr_sim.models"), (REPO / "scenarios", "pr_sim.scenarios")):
        for f in base.rglob("*.py"):
            rel = f.relative_to(base).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([prefix, *parts])] = f
    return out


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "pr_sim":
        return None
    if len(parts) == 1 or parts[1] in BASE_MODULES:
        return LAYERS["base"]
    return LAYERS.get(parts[1])


def _imports(f: Path) -> list[tuple[int, str]]:
    tree = ast.parse(f.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out += [(node.lineno, f"{node.module}.{a.name}") if node.module == "pr_sim" else (node.lineno, node.module)
                    for a in node.names]
    return out


def test_no_package_imports_a_higher_one() -> None:
    bad = []
    for name, f in _sources().items():
        if name in ("pr_sim", "pr_sim.__main__"):
            continue
        own = _layer(name)
        for line, target in _imports(f):
            layer = _layer(target)
            if layer is not None and own is not None and layer > own:
                bad.append(f"{name}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def test_controller_blocks_import_only_the_interface() -> None:
    bad = []
    for name, f in _sources().items():
        if not name.startswith("pr_sim.controllers") or name.rsplit(".", 1)[-1] in CONTROLLER_INFRASTRUCTURE \
                or name == "pr_sim.controllers":
            continue
        for line, target in _imports(f):
            if target.startswith("pr_sim") and not (target == "pr_sim.interface"
                                                    or target.startswith("pr_sim.controllers")):
                bad.append(f"{name}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def test_no_function_is_over_80_lines() -> None:
    long = []
    for name, f in _sources().items():
        rel = str(f.relative_to(PKG)) if f.is_relative_to(PKG) else str(f.relative_to(REPO))
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 80 and (rel, node.name) not in LONG_FUNCTIONS_ALLOWED:
                    long.append(f"{rel}:{node.lineno} {node.name} has {n} lines")
    assert not long, "\n".join(long)


def test_no_bare_gravity_constant() -> None:
    """g is read from the model (RobotInfo.g, opt.gravity); only the paper's own model states 9.81."""
    hits = []
    for name, f in _sources().items():
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#", 1)[0]
            if "9.81" in code and '"""' not in line and name != "pr_sim.design.analysis":
                hits.append(f"{name}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)
