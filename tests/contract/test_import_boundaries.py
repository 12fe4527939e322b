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
            if (
                level > 0
                or top in STDLIB
                or top in {"numpy", "scipy", "numba"}
                or name == "shared.documents.errors"
            ):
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


# --------------------------------------------------------------------------- the module graph
# Every import of our own modules, module-level and inside functions alike (a function-level
# import is still an arrow: it runs on the first call). Imports under ``if TYPE_CHECKING:`` are
# left out: they never run, they only name types for the annotations.
PACKAGES = ("shared", "solver_service", "blender_addon")

# The layers, lowest first: a module may import its own layer and the layers below, never above.
# Within solver_service the order is the order of dependence: the FE kernels and the 0D loop know
# nothing of mechanics; mechanics (materials, loads, Newton, the FE setup of a request) knows
# nothing of protocols; the protocols (static, beat) know nothing of the dispatcher
# (solver_service.simulate), which knows nothing of the workflows built on it (unloading,
# reproduction) or of the service and the CLI on top (jobs < api < main < commands < cli).
# A module is placed by its longest listed prefix.
LAYERS: list[tuple[str, ...]] = [
    ("shared",),
    (
        "solver_service",  # the package root: __version__ only
        "solver_service.fem",
        "solver_service.circulation",
        "solver_service.limits",  # the service's document limits (denial of service), read by settings
        "solver_service.json_text",  # JSON text parsed within those limits
        "solver_service.settings",  # the service's settings (env), read by api, jobs and serve
        "solver_service.export",  # meshio export of meshes and states
        "solver_service.land",  # the Land 2015 benchmark requests
        "solver_service.exact_sphere",  # the exact inflated sphere (verification)
        "solver_service.cycle_files",  # the beat's CSV table and PV figure
        "solver_service.progress",  # the progress display of long runs (issue 22; stdlib + tqdm)
        "solver_service.interrupt",  # Ctrl-C: stop after the step (issue 22; stdlib)
    ),
    ("solver_service.mechanics",),
    (
        "solver_service.protocols",
        "solver_service.regional",  # regional strain of a solution (issue 24)
        "solver_service.regional_figures",  # its CSV and pictures
        "solver_service.anatomy",  # scaffold targets for the modelling tools
    ),
    ("solver_service.simulate",),
    ("solver_service.unloading",),
    ("solver_service.reproduction",),
    ("solver_service.jobs",),
    ("solver_service.api",),
    ("solver_service.main",),
    ("solver_service.commands",),
    ("solver_service.cli",),
    ("solver_service.__main__",),
    ("blender_addon",),  # imports only shared (test above); nothing imports it
]

# Known upward arrows, each with the issue that removes it. Nothing else may be added here.
ALLOWED_UPWARD: set[tuple[str, str]] = set()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(f): f for p in PACKAGES for f in _files(p)}


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            t = node.test
            name = t.id if isinstance(t, ast.Name) else t.attr if isinstance(t, ast.Attribute) else None
            if name == "TYPE_CHECKING":
                skip.update(id(n) for sub in node.body for n in ast.walk(sub))
    return skip


def _graph(mods: dict[str, Path]) -> dict[str, list[tuple[int, str]]]:
    """module -> [(line, imported module)]: our modules only, resolved to the innermost module."""
    out: dict[str, list[tuple[int, str]]] = {m: [] for m in mods}
    for m, f in mods.items():
        tree = ast.parse(f.read_text(), filename=str(f))
        skip = _type_checking_nodes(tree)
        package = m.split(".") if f.name == "__init__.py" else m.split(".")[:-1]
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                # from pkg import name: the submodule pkg.name if there is one, else pkg itself
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in node.names]
            else:
                continue
            for t in targets:
                if t == "blender_addon.shared" or t.startswith("blender_addon.shared."):
                    t = "shared" + t[len("blender_addon.shared") :]  # the add-on's vendored copy
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != m and (node.lineno, t) not in out[m]:
                    out[m].append((node.lineno, t))
    return out


def _cycles(graph: dict[str, list[tuple[int, str]]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            for _, w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(graph[w])))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
    return found


def _chain(graph: dict[str, list[tuple[int, str]]], component: list[str]) -> str:
    """One circle through the component's first module, as 'a:line -> b:line -> ... -> a'."""
    inside = set(component)
    start = component[0]
    path: list[tuple[str, int]] = []
    seen: set[str] = set()

    def walk(v: str) -> bool:
        seen.add(v)
        for line, w in graph[v]:
            if w not in inside:
                continue
            path.append((v, line))
            if w == start or (w not in seen and walk(w)):
                return True
            path.pop()
        return False

    walk(start)
    return " -> ".join(f"{v}:{line}" for v, line in path) + f" -> {start}"


def _layer(module: str) -> int:
    best, rank = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), i
    assert rank is not None, f"{module} has no layer: add it to LAYERS in {Path(__file__).name}"
    return rank


@pytest.fixture(scope="module")
def graph() -> dict[str, list[tuple[int, str]]]:
    return _graph(_modules())


def test_the_graph_sees_function_level_and_relative_imports(graph):
    # the checks below are only as good as the graph: it must see the arrows that matter
    beat = {t for _, t in graph["solver_service.protocols.beat_model"]}
    # mechanics.setup is imported in a function
    assert {"solver_service.mechanics.setup", "solver_service.circulation.parameters"} <= beat
    assert "shared.documents.simulation_request" in {
        t for _, t in graph["blender_addon.request_builder"]
    }  # vendored
    circle = {"a": [(3, "b")], "b": [(5, "c")], "c": [(7, "a")], "d": [(1, "a")]}
    assert _cycles(circle) == [["a", "b", "c"]]
    assert _chain(circle, ["a", "b", "c"]) == "a:3 -> b:5 -> c:7 -> a"


def test_no_import_cycles(graph):
    chains = [_chain(graph, c) for c in _cycles(graph)]
    assert not chains, "import cycles:\n" + "\n".join(chains)


def test_no_upward_imports(graph):
    bad = []
    for m, edges in sorted(graph.items()):
        for line, t in edges:
            if _layer(t) > _layer(m) and (m, t) not in ALLOWED_UPWARD:
                bad.append(f"{m}:{line} imports {t}, a higher layer ({_layer(m)} < {_layer(t)} in LAYERS)")
    assert not bad, "upward imports:\n" + "\n".join(bad)
    present = {(m, t) for m, edges in graph.items() for _, t in edges}
    stale = ALLOWED_UPWARD - present
    assert not stale, f"allowed upward arrows that no longer exist (remove them): {sorted(stale)}"
