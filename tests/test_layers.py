"""The three layers (docs/design.md): apps -> systems -> algorithms, imports pointing down.

import-linter's contracts (pyproject.toml, [tool.importlinter]) check the layers, which name
every module of v2c_drake, and which algorithm packages stay independent; the algorithms also
never import Drake's system framework, its simulator or its diagram builders (no ports and no
diagrams below `systems/`: the renderers of the data sets are apps), which import-linter cannot
see inside the external pydrake package.
"""

from __future__ import annotations

import ast
import pathlib
import shutil
import subprocess
import sys
import tomllib

REPO = pathlib.Path(__file__).resolve().parent.parent
ALGORITHMS = REPO / "v2c_drake"


def test_import_contracts_are_kept():
    lint = shutil.which("lint-imports") or str(pathlib.Path(sys.executable).with_name("lint-imports"))
    result = subprocess.run([lint], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_every_module_is_in_a_layer():
    contracts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    (layers,) = [c["layers"] for c in contracts if c["name"] == "apps -> systems -> algorithms"]
    listed = {name.strip() for layer in layers for name in layer.replace("|", ":").split(":")}
    modules = {f"v2c_drake.{p.stem}" for p in ALGORITHMS.glob("*.py") if p.name != "__init__.py"}
    packages = {f"v2c_drake.{p.parent.name}" for p in ALGORITHMS.glob("*/__init__.py")}
    assert modules | packages <= listed, sorted(modules | packages - listed)


def _imported_modules(path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_algorithms_build_no_diagram_and_know_nothing_of_ports():
    offenders = []
    for path in ALGORITHMS.rglob("*.py"):
        if ALGORITHMS / "apps" in path.parents or path.name == "__main__.py":
            continue
        for module in _imported_modules(path):
            if module.startswith(("pydrake.systems.framework", "pydrake.systems.analysis", "pydrake.planning",
                                  "systems")):
                offenders.append(f"{path.relative_to(REPO)}: {module}")
    assert not offenders, offenders


def test_every_module_of_the_kit_is_in_its_order():
    contracts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    (layers,) = [c["layers"] for c in contracts if c.get("containers") == ["v2c_drake.kit"]]
    listed = {name.strip() for layer in layers for name in layer.replace("|", ":").split(":")}
    assert {p.stem for p in (ALGORITHMS / "kit").glob("*.py") if p.name != "__init__.py"} == listed


def test_every_algorithm_package_is_in_the_packages_order():
    contracts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    (layers,) = [c["layers"] for c in contracts if c["name"].startswith("the algorithm packages in their order")]
    listed = {name.strip() for layer in layers for name in layer.replace("|", ":").split(":")}
    packages = {f"v2c_drake.{p.parent.name}" for p in ALGORITHMS.glob("*/__init__.py")} - {"v2c_drake.apps"}
    assert packages <= listed, sorted(packages - listed)
