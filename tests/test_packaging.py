"""Packaging: every import is declared in pyproject.toml and every declared package is used; the venv holds the
exact versions of constraints.txt; README, docs and package describe the software, not how it was built."""

import ast
import importlib.metadata as md
import re
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
#: import names the distribution metadata of the venv cannot map (packages of extras the suite does not install)
IMPORT_TO_DIST: dict[str, str] = {"pydrake": "drake"}  # the drake extra: not installed by the suite


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _canon(name: str) -> str:
    """PEP 503 normalized distribution name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _req_name(requirement: str) -> str:
    return _canon(re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement).group(1))


def _imports(files) -> dict[str, set[str]]:
    """Top-level names of every absolute import (also those inside functions) -> the files importing them."""
    found: dict[str, set[str]] = {}
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], set()).add(_rel(path))
    return found


def _third_party(imports: dict[str, set[str]], local=()) -> dict[str, set[str]]:
    """Distributions (normalized names) providing the imports that are neither stdlib nor ``local``."""
    mapping = md.packages_distributions()
    dists: dict[str, set[str]] = {}
    for name, where in imports.items():
        if name in sys.stdlib_module_names or name in ("__future__", "acrobot_mj", *local):
            continue
        provided = mapping.get(name) or ([IMPORT_TO_DIST[name]] if name in IMPORT_TO_DIST else [])
        assert provided, f"{name!r} (imported by {sorted(where)}) is installed by no distribution of the venv"
        dists.setdefault(" | ".join(sorted({_canon(d) for d in provided})), set()).update(where)
    return dists


def _undeclared(dists: dict[str, set[str]], declared: set[str]) -> dict[str, list[str]]:
    return {d: sorted(w) for d, w in dists.items() if not set(d.split(" | ")) & declared}


DEPENDENCIES = {_req_name(r) for r in PYPROJECT["project"]["dependencies"]}
EXTRAS = PYPROJECT["project"]["optional-dependencies"]
TEST_EXTRA = {_req_name(r) for r in EXTRAS["test"]}
#: package modules that may also import the packages of an optional extra (module file -> extra)
EXTRA_MODULES = {"acrobot_mj/gym.py": "gym", "acrobot_mj/controllers/trajopt.py": "plan"}
#: extras that the suite does not install (too large; the code that imports them says so and runs without them):
#: their packages may be imported anywhere, as long as pyproject declares them in that extra
UNINSTALLED_EXTRAS = ("drake",)
OPTIONAL = {_req_name(r) for extra in UNINSTALLED_EXTRAS for r in EXTRAS[extra]}


def _package_files():
    return sorted((ROOT / "acrobot_mj").rglob("*.py"))


def test_every_third_party_import_of_the_package_is_declared_and_every_dependency_is_imported():
    used = _third_party(_imports([p for p in _package_files() if _rel(p) not in EXTRA_MODULES]))
    assert _undeclared(used, DEPENDENCIES | OPTIONAL) == {}, "imported but not in pyproject's dependencies"
    provided = set().union(*(d.split(" | ") for d in used))
    assert sorted(DEPENDENCIES - provided) == [], "declared in pyproject but never imported by acrobot_mj"
    assert sorted(OPTIONAL - provided) == [], "an uninstalled extra's package that acrobot_mj never imports"


@pytest.mark.parametrize("module, extra", EXTRA_MODULES.items())
def test_a_module_of_an_extra_imports_only_it_and_the_dependencies_and_the_suite_installs_it(module, extra):
    used = _third_party(_imports([ROOT / module]))
    declared = {_req_name(r) for r in EXTRAS[extra]}
    assert _undeclared(used, DEPENDENCIES | declared) == {}
    provided = set().union(*(d.split(" | ") for d in used))
    assert declared <= provided, f"the {extra!r} extra declares packages that {module} never imports"
    assert set(EXTRAS[extra]) <= set(EXTRAS["test"]), f"the test extra must install the {extra!r} extra's packages"


def test_tests_and_scripts_import_only_declared_packages():
    files = sorted([*(ROOT / "tests").glob("*.py"), *(ROOT / "scripts").glob("*.py")])
    local = {p.stem for p in files}  # conftest, scripts imported by tests
    used = _third_party(_imports(files), local=local)
    assert _undeclared(used, DEPENDENCIES | TEST_EXTRA | OPTIONAL) == {}


def test_the_import_walk_sees_lazy_imports_and_maps_them_to_distributions(tmp_path):
    """The checks above can fail: an undeclared lazy import is found and named."""
    src = tmp_path / "m.py"
    src.write_text("import os\n\ndef f():\n    from PIL import Image\n    import mujoco.viewer\n    from . import x\n")
    used = _third_party(_imports([src]))
    assert set(used) == {"pillow", "mujoco | mujoco-core | mujoco-studio"}
    assert set(_undeclared(used, {"mujoco"})) == {"pillow"}


def _constraints() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"constraints.txt: {line!r} is not NAME==VERSION"
            pins[_canon(name)] = version.strip()
    return pins


def test_the_venv_has_exactly_the_versions_of_constraints_txt():
    pins = _constraints()
    installed = {_canon(d.metadata["Name"]): d.version for d in md.distributions()}
    wrong = {n: (v, installed.get(n, "not installed")) for n, v in pins.items() if installed.get(n) != v}
    assert wrong == {}, "(constraints.txt, venv); run bash scripts/setup.sh"


def test_constraints_txt_pins_every_package_the_project_pulls_in():
    """The closure of acrobot-mj[test]'s requirements over the venv (markers other than extras taken as met when
    the package is installed) is pinned, and MuJoCo stays at 4.2.x."""
    pins = _constraints()
    installed = {_canon(d.metadata["Name"]) for d in md.distributions()}
    todo, seen = list(DEPENDENCIES | TEST_EXTRA), set()
    while todo:
        name = todo.pop()
        if name in seen or name not in installed:
            continue
        seen.add(name)
        for req in md.requires(name) or []:
            if "extra ==" not in req.partition(";")[2]:
                todo.append(_req_name(req))
    assert sorted(seen - set(pins)) == []
    assert DEPENDENCIES | TEST_EXTRA <= seen
    assert re.fullmatch(r"4\.2\.\d+", pins["mujoco"])
    mujoco = next(r for r in PYPROJECT["project"]["dependencies"] if _req_name(r) == "mujoco")
    assert mujoco.replace(" ", "") == "mujoco>=4.2.0,<4.3"


# --- what the project says about itself -------------------------------------------------------------------

#: words of a development history: the record of what was tried goes to docs/research/log.md, by version or date
HISTORY = re.compile(r"\bsessions?\b|\bthe issues?\b|\bissues? \d+|\bthis round\b", re.IGNORECASE)


def _history_hits(paths) -> list[str]:
    hits = []
    for path in paths:
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if HISTORY.search(line):
                hits.append(f"{_rel(path)}:{i}: {line.strip()}")
    return hits


def _described_files():
    docs = [p for p in (ROOT / "docs").rglob("*") if p.suffix in (".md", ".txt", ".json", ".csv")]
    return [ROOT / "README.md", *sorted(docs), *sorted((ROOT / "acrobot_mj").rglob("*.py"))]


def test_readme_docs_and_package_do_not_speak_of_their_development_history():
    assert _history_hits(_described_files()) == []


@pytest.mark.parametrize("line", ["the robust2 of the third session", "the issue's target of 0.9",
                                  "(issue 5, item 2)", "tried and dropped this round"])
def test_the_history_check_finds_such_words(tmp_path, line):
    probe = tmp_path / "probe.md"
    probe.write_text(f"A line.\n{line}\n")
    assert _history_hits([probe]) == [f"{probe}:2: {line}"]


def test_the_metadata_names_the_authors_the_licence_and_only_real_urls():
    """pyproject names the authors and the MIT licence of LICENSE, and the installed metadata carries them; its
    URLs are the paper's DOI (a repository URL is added only once one exists)."""
    project = PYPROJECT["project"]
    licence = (ROOT / "LICENSE").read_text()
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert licence.startswith("MIT License") and "Copyright (c) 2026 the acrobot-mj authors" in licence
    assert project["authors"] == [{"name": "the acrobot-mj authors"}]
    assert project["urls"] == {"Paper": "https://doi.org/10.3390/act10120308"}
    meta = md.metadata("acrobot-mj")
    assert meta["License-Expression"] == "MIT" and meta.get_all("Project-URL") == [
        "Paper, https://doi.org/10.3390/act10120308"]
