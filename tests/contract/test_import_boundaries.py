"""Import boundaries (house-style §4.2): an AST scan of every import in each package."""

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STDLIB = set(sys.stdlib_module_names)


def _imports(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, 0
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, node.module or "", node.level


def _files(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def test_shared_imports_only_numpy_and_stdlib_with_relative_internal_imports():
    bad = []
    for f in _files("shared"):
        for line, name, level in _imports(f):
            top = name.split(".")[0]
            if level > 0:
                continue
            if top == "shared":
                bad.append(f"{f.relative_to(ROOT)}:{line}: absolute import of {name} (use a relative import)")
            elif top not in STDLIB and top != "numpy":
                bad.append(f"{f.relative_to(ROOT)}:{line}: imports {name}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("package", ["solver_service/fem", "solver_service/mechanics"])
def test_numerics_do_not_import_the_web_layer(package):
    bad = []
    for f in _files(package):
        for line, name, _ in _imports(f):
            if name.split(".")[0] in {"fastapi", "pydantic", "starlette", "uvicorn"} or name.startswith(
                "solver_service.api"
            ):
                bad.append(f"{f.relative_to(ROOT)}:{line}: imports {name}")
    assert not bad, "\n".join(bad)


def test_circulation_imports_only_numpy_scipy_stdlib_and_shared_errors():
    # The 0D circulation (issue 10) is its own package: no FE code, no web layer. numba compiles
    # the surrogate's periodic beats (a kernel, as in fem/), with a pure-Python fallback.
    bad = []
    for f in _files("solver_service/circulation"):
        for line, name, level in _imports(f):
            top = name.split(".")[0]
            if level > 0 or top in STDLIB or top in {"numpy", "scipy", "numba"} or name == "shared.errors":
                continue
            bad.append(f"{f.relative_to(ROOT)}:{line}: imports {name}")
    assert _files("solver_service/circulation"), "solver_service/circulation is missing"
    assert not bad, "\n".join(bad)


def test_fem_layer_never_imports_mechanics():
    """One direction (issue 9 item 5): fem/ (spaces, DOF maps, quadrature, tensor algebra,
    compiled kernels) sits below mechanics/ (materials, loads, problem, Newton)."""
    bad = []
    for f in _files("solver_service/fem"):
        for line, name, level in _imports(f):
            absolute = name.startswith("solver_service.mechanics") or name.startswith(
                "solver_service.simulate"
            )
            # from .. import mechanics / from ..mechanics.x import y (level 2 from solver_service/fem)
            relative = level >= 2 and (name.split(".")[0] in {"mechanics", "simulate"} or name == "")
            if absolute or relative:
                bad.append(f"{f.relative_to(ROOT)}:{line}: imports {'.' * level}{name}")
    assert not bad, "\n".join(bad)


def test_blender_addon_imports_only_bpy_numpy_stdlib_and_shared():
    allowed = {
        "bpy",
        "bpy_extras",
        "numpy",
        "mathutils",
        "bmesh",
        "gpu",
        "gpu_extras",
        "blf",  # Blender's text drawing (the index overlay's element labels)
        "bl_ui",
        "addon_utils",
        "rna_prop_ui",
    }
    bad = []
    for f in _files("blender_addon"):
        for line, name, level in _imports(f):
            top = name.split(".")[0]
            if level > 0 or top in allowed or top in STDLIB:
                continue
            bad.append(f"{f.relative_to(ROOT)}:{line}: imports {name}")
    assert not bad, "\n".join(bad)
