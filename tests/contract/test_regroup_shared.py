"""tools/regroup_shared.py on a small git repository: moves, every kind of reference, idempotence."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _tool():
    spec = importlib.util.spec_from_file_location("regroup_shared", ROOT / "tools" / "regroup_shared.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


FILES = {
    "shared/__init__.py": "from .errors import DocumentError\nfrom .mesh_document import MeshDocument\n",
    "shared/errors.py": "class DocumentError(ValueError):\n    pass\n",
    "shared/mesh_document.py": (
        "from .errors import DocumentError\nfrom . import geometry\n\n\nclass MeshDocument:\n"
        "    def volume(self):\n        from .geometry import volume\n\n"
        "        return volume(DocumentError)\n"
    ),
    "shared/geometry.py": "def volume(x):\n    return 1.0\n",
    "shared/stray.py": "from .geometry import volume  # not in the table: reported, left in place\n",
    "shared/templates/__init__.py": "",
    "shared/templates/box.py": (
        "from .. import geometry, templates\nfrom ..errors import DocumentError\n"
        "from ..mesh_document import MeshDocument  # the document\n"
    ),
    "shared/physiology/__init__.py": "",
    "shared/physiology/defaults.py": "from ..errors import DocumentError\n",
    "addon/ops.py": "from .shared import geometry, templates\nfrom .shared.errors import DocumentError\n",
    "tests/test_x.py": (
        "import shared.geometry as g\nfrom shared import errors, mesh_document\n"
        "from shared.templates import box\n\nPATH = 'shared/geometry.py'\n"
        'P2 = ROOT / "shared" / "errors.py"\nNAME = "shared.errors"\n'
        'OTHER = "tests/shared/geometry_test.py"\n'
    ),
    "docs/api.md": "::: shared.mesh_document\n\n```python\nfrom shared import geometry, templates\n```\n"
    "See `shared/errors.py` and ../shared/docs/house.md.\n",
}

MOVES = {
    "errors": "documents.errors",
    "mesh_document": "documents.mesh_document",
    "geometry": "numerics.geometry",
}


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    for rel, text in FILES.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    subprocess.run(["git", "-C", str(tmp_path), "add", "-A"], check=True)
    return tmp_path


def _run(tool, repo: Path, capsys) -> str:
    tool.main(["--root", str(repo)])
    return capsys.readouterr().out


def test_moves_rewrite_every_reference_and_a_second_run_changes_nothing(repo, capsys, monkeypatch):
    tool = _tool()
    monkeypatch.setattr(tool, "MOVES", MOVES)
    out = _run(tool, repo, capsys)
    assert "moved 3 modules" in out
    assert "NOT IN THE TABLE, left where it is: shared/stray.py" in out
    assert (repo / "shared/documents/errors.py").is_file() and not (repo / "shared/errors.py").exists()
    assert (repo / "shared/numerics/geometry.py").is_file()
    assert (repo / "shared/documents/__init__.py").read_text().startswith('"""')
    read = {rel: (repo / rel).read_text() for rel in ("shared/__init__.py", "tests/test_x.py", "docs/api.md")}
    # relative imports recomputed from each module's new place, aliases and comments kept
    assert read["shared/__init__.py"] == (
        "from .documents.errors import DocumentError\nfrom .documents.mesh_document import MeshDocument\n"
    )
    doc = (repo / "shared/documents/mesh_document.py").read_text()
    assert "from .errors import DocumentError" in doc  # same package now: unchanged form, same target
    assert "from ..numerics import geometry" in doc
    assert "        from ..numerics.geometry import volume\n" in doc  # a function-level import
    box = (repo / "shared/templates/box.py").read_text()
    assert "from .. import templates" in box and "from ..numerics import geometry" in box
    assert "from ..documents.errors import DocumentError" in box
    assert "from ..documents.mesh_document import MeshDocument  # the document" in box
    assert (
        repo / "shared/physiology/defaults.py"
    ).read_text() == "from ..documents.errors import DocumentError\n"
    assert (repo / "shared/stray.py").read_text().startswith("from .numerics.geometry import volume")
    # the add-on's vendored copy, absolute imports, dotted names, paths
    ops = (repo / "addon/ops.py").read_text()
    assert "from .shared.numerics import geometry" in ops and "from .shared import templates" in ops
    assert "from .shared.documents.errors import DocumentError" in ops
    t = read["tests/test_x.py"]
    assert "import shared.numerics.geometry as g" in t
    assert "from shared.documents import errors, mesh_document" in t
    assert "from shared.templates import box" in t
    assert "'shared/numerics/geometry.py'" in t and '"shared" / "documents" / "errors.py"' in t
    assert '"shared.documents.errors"' in t and "tests/shared/geometry_test.py" in t
    md = read["docs/api.md"]
    assert "::: shared.documents.mesh_document" in md
    assert "from shared.numerics import geometry\nfrom shared import templates" in md
    assert "`shared/documents/errors.py`" in md and "../shared/docs/house.md" in md
    # every rewritten Python file still compiles
    for p in repo.rglob("*.py"):
        compile(p.read_text(), str(p), "exec")
    subprocess.run(["git", "-C", str(repo), "add", "-A"], check=True)
    before = {p: p.read_text() for p in repo.rglob("*") if p.suffix in (".py", ".md")}
    again = _run(tool, repo, capsys)
    assert "moved 0 modules" in again and "already in place: 3" in again
    assert "rewrote references in 0 files" in again
    after = {p: p.read_text() for p in repo.rglob("*") if p.suffix in (".py", ".md")}
    assert after == before


def test_the_regrouped_package_imports(repo, capsys, monkeypatch):
    tool = _tool()
    monkeypatch.setattr(tool, "MOVES", MOVES)
    _run(tool, repo, capsys)
    code = (
        "import shared, shared.templates.box, shared.physiology.defaults, shared.stray\n"
        "from shared.documents.mesh_document import MeshDocument\n"
        "assert MeshDocument().volume() == 1.0\n"
        "assert shared.DocumentError is shared.documents.errors.DocumentError\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=repo, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_the_real_table_covers_every_flat_module_of_shared():
    # on this tree every top-level module of shared/ is in the table or stays: none is unmapped.
    # (The table may name modules this tree lacks: other branches' new modules, "absent".)
    tool = _tool()
    report = tool.Report()
    todo = tool.survey(ROOT, report)
    assert not report.unmapped, report.unmapped
    assert len(todo) + len(report.already) + len(report.absent) == len(tool.MOVES)
    assert len(todo) + len(report.already) >= 25  # the flat modules of this tree are all there
