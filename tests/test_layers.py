"""The architecture's layers, as the README's folder table and docs/architecture.md draw
them, checked on the source: what each package may import.

- ``rotor`` (the rotor model, its integrators and the native kernel's binding) imports
  nothing of ``coupling`` or ``housing``;
- ``housing`` (CAD -> gmsh -> dolfinx -> SLEPc -> modes file) imports nothing of ``rotor``
  or ``coupling``, and is the only package that imports FEniCSx or gmsh;
- ``meshes`` (housing geometry sources) imports nothing of GEARS but ``meshes`` itself.

Every import statement is read from the syntax tree, including those inside functions (a
deferred import is still a dependency), so a new cross-layer import fails here.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENICSX = ("dolfinx", "petsc4py", "slepc4py", "gmsh", "ufl", "basix", "ffcx", "mpi4py")
FORBIDDEN = {"rotor": ("coupling", "housing", "meshes"),
             "housing": ("rotor", "coupling"),
             "meshes": ("rotor", "coupling", "housing")}


def imported_modules(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, top-level module) of every import in ``path``; relative imports resolve to
    the file's own package."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = path.relative_to(root).parts[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            found.append((node.lineno, package if node.level else node.module.split(".")[0]))
    return found


def sources(package: str, root: Path = ROOT) -> list[Path]:
    return sorted((root / package).rglob("*.py"))


def violations(package: str, forbidden, root: Path = ROOT) -> list[str]:
    return [f"{p.relative_to(root)}:{line} imports {mod}" for p in sources(package, root)
            for line, mod in imported_modules(p, root) if mod in forbidden]


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_lower_layers_import_nothing_from_above(package):
    assert sources(package), f"no sources under {package}/"
    assert violations(package, FORBIDDEN[package]) == []


def test_only_housing_imports_fenicsx_or_gmsh():
    bad = [v for package in ("rotor", "coupling", "meshes") for v in violations(package, FENICSX)]
    assert bad == []


def test_the_check_sees_a_cross_layer_import(tmp_path):
    """The checker itself: a rotor module that imports coupling or housing (deferred inside
    a function, as ``from coupling.x import y`` or ``import housing.x``) is reported with
    its line; a relative import stays inside its package."""
    fake = tmp_path / "rotor" / "bad.py"
    fake.parent.mkdir()
    fake.write_text("import numpy\nfrom . import gear\n\ndef f():\n"
                    "    from coupling.errors import GearsError\n    import housing.modes_file\n")
    assert violations("rotor", FORBIDDEN["rotor"], tmp_path) == [
        "rotor/bad.py:5 imports coupling", "rotor/bad.py:6 imports housing"]
