"""The package's layers, read from its imports: nothing below the command line imports it (or argparse), and
the import graph of acrobot_mj's modules has no cycle (imports inside functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "acrobot_mj"


def module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def from_module(node: ast.ImportFrom, package: str) -> str:
    """The absolute dotted name of the module of ``from ... import`` in ``package``."""
    if not node.level:
        return node.module
    base = package.split(".")
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(path: Path) -> set[str]:
    """Every module that ``path`` imports, anywhere in the file, as absolute dotted names."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = from_module(node, package)
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)  # `from pkg import module`
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "import_module" and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                found.add(arg.value)
    return found


def graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in PKG.rglob("*.py")}
    return {m: {i for i in imports_of(p) if i in files and i != m} for m, p in files.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_cycle():
    assert cycles(graph()) == []


def test_nothing_below_the_command_line_imports_it_or_argparse():
    offenders = []
    for p in PKG.rglob("*.py"):
        m = module_name(p)
        if m == "acrobot_mj.cli" or m.startswith("acrobot_mj.cli."):
            continue
        for i in imports_of(p):
            if i == "argparse" or i == "acrobot_mj.cli" or i.startswith("acrobot_mj.cli."):
                offenders.append(f"{m} imports {i}")
    assert offenders == []


def test_the_checks_find_a_cycle_and_a_command_line_import(tmp_path, monkeypatch):
    """The two checks above can fail: a package with a cycle and an argparse import below its CLI."""
    pkg = tmp_path / "acrobot_mj"
    (pkg / "cli").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "cli" / "__init__.py").write_text("import argparse\n")
    (pkg / "a.py").write_text("def f():\n    from . import b\n")
    (pkg / "b.py").write_text("from acrobot_mj.a import f\nimport argparse\n")
    monkeypatch.setattr(__import__(__name__), "PKG", pkg)
    assert cycles(graph()) == [["acrobot_mj.a", "acrobot_mj.b"]]
    with pytest.raises(AssertionError):
        test_nothing_below_the_command_line_imports_it_or_argparse()


# --- the layers -------------------------------------------------------------------------------------------------

#: the layers, lowest first, by the folder (or module) of acrobot_mj they are in: the pictures sit below the
#: studies that draw them and the environment that renders; the modules at the top of the package (errors, files,
#: _jit, _deferred) are the base below the arm, and the package's __init__, which re-exports the arm's
#: parameters, is on the arm's layer
LAYERS: dict[str, int] = {"arm": 1, "controllers": 2, "sim": 3, "viz": 4, "studies": 5, "gym": 5, "cli": 6}

#: at most this many imports of the package's own modules inside functions, each with its reason on its line: the
#: ones that keep mujoco out of the modules that must choose MUJOCO_GL before it (the pictures, the environment)
#: and out of the modules the CLI's parsers read
MAX_LOCAL_IMPORTS = 15


def layer(module: str) -> int:
    parts = module.split(".")
    return LAYERS.get(parts[1], 0) if len(parts) > 1 else LAYERS["arm"]


def package_imports(path: Path):
    """``(line, target, names, local, source line)`` for every import of an acrobot_mj module in ``path``:
    ``target`` the module imported from (a submodule when ``from pkg import module``), ``names`` the names taken
    from it, ``local`` whether the import sits inside a function."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    files = {module_name(p) for p in PKG.rglob("*.py")}
    lines = path.read_text().splitlines()
    out = []

    def visit(node, local):
        for child in ast.iter_child_nodes(node):
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            found = []
            if isinstance(child, ast.Import):
                found = [(a.name, []) for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                mod = from_module(child, package)
                names = []
                for a in child.names:
                    sub = f"{mod}.{a.name}"
                    if sub in files:
                        found.append((sub, []))
                    else:
                        names.append(a.name)
                if names:
                    found.append((mod, names))
            for target, names in found:
                if target == PKG.name or target.startswith(PKG.name + "."):
                    source = " ".join(lines[child.lineno - 1: child.end_lineno])
                    out.append((child.lineno, target, names, local, source))
            visit(child, inner)

    visit(ast.parse(path.read_text(), str(path)), False)
    return out


def layer_offences() -> dict[str, list[str]]:
    """What breaks the rules, per rule, each as ``file:line: what``."""
    upward, private, unexplained, local = [], [], [], []
    for p in sorted(PKG.rglob("*.py")):
        m = module_name(p)
        where = p.relative_to(PKG.parent)
        for line, target, names, is_local, source in package_imports(p):
            if layer(target) > layer(m):
                upward.append(f"{where}:{line}: {m} imports {target}, a higher layer")
            if target != m:
                for n in names:
                    if n.startswith("_") and not n.startswith("__"):
                        private.append(f"{where}:{line}: {m} imports the private name {n} of {target}")
            if is_local:
                local.append(f"{where}:{line}")
                if "#" not in source:
                    unexplained.append(f"{where}:{line}: {m} imports {target} inside a function without a reason")
    return {"upward": upward, "private": private, "unexplained": unexplained, "local": local}


def test_imports_point_down_the_layers():
    assert layer_offences()["upward"] == []


def test_no_private_name_is_imported_from_another_module():
    assert layer_offences()["private"] == []


def test_imports_inside_functions_are_few_and_each_says_why():
    offences = layer_offences()
    assert offences["unexplained"] == []
    assert len(offences["local"]) <= MAX_LOCAL_IMPORTS, offences["local"]


def test_the_layer_checks_find_what_breaks_them(tmp_path, monkeypatch):
    """The three checks above can fail: an upward import, a private name, a local import without its reason."""
    pkg = tmp_path / "acrobot_mj"
    for folder in ("arm", "controllers", "sim"):
        (pkg / folder).mkdir(parents=True)
        (pkg / folder / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("from acrobot_mj.errors import Error\n")
    (pkg / "errors.py").write_text("class Error(Exception):\n    pass\n")
    (pkg / "arm" / "model.py").write_text("from acrobot_mj.errors import Error\n\n_SECRET = 1\n")
    (pkg / "sim" / "runner.py").write_text("from acrobot_mj.arm.model import _SECRET\nfrom acrobot_mj.arm import model\n")
    (pkg / "controllers" / "spec.py").write_text(
        "from acrobot_mj.arm import model\n\n\ndef f():\n    from acrobot_mj.sim.runner import x  # a reason\n\n\n"
        "def g():\n    from acrobot_mj.arm import model\n")
    monkeypatch.setattr(__import__(__name__), "PKG", pkg)
    offences = layer_offences()
    assert offences["upward"] == ["acrobot_mj/controllers/spec.py:5: acrobot_mj.controllers.spec imports"
                                  " acrobot_mj.sim.runner, a higher layer"]
    assert offences["private"] == ["acrobot_mj/sim/runner.py:1: acrobot_mj.sim.runner imports the private name"
                                   " _SECRET of acrobot_mj.arm.model"]
    assert offences["unexplained"] == ["acrobot_mj/controllers/spec.py:9: acrobot_mj.controllers.spec imports"
                                       " acrobot_mj.arm.model inside a function without a reason"]
    assert offences["local"] == ["acrobot_mj/controllers/spec.py:5", "acrobot_mj/controllers/spec.py:9"]
    for check in (test_imports_point_down_the_layers, test_no_private_name_is_imported_from_another_module,
                  test_imports_inside_functions_are_few_and_each_says_why):
        with pytest.raises(AssertionError):
            check()
    (pkg / "sim" / "runner.py").write_text("from acrobot_mj.arm import model\n")
    (pkg / "controllers" / "spec.py").write_text("from acrobot_mj.arm import model\n\n\ndef f():\n"
                                                 "    from acrobot_mj.arm import model  # a reason\n")
    for check in (test_imports_point_down_the_layers, test_no_private_name_is_imported_from_another_module,
                  test_imports_inside_functions_are_few_and_each_says_why):
        check()
