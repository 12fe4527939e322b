"""Group ``shared/``'s flat modules into subpackages and rewrite every reference (issue 27).

Usage, from the repository root on a clean git tree::

    python tools/regroup_shared.py            # git mv the files and rewrite the references
    python tools/regroup_shared.py --dry-run  # only say what it would move (and roughly which
                                              # files it would touch; relative imports need the move)

One table, :data:`MOVES`, maps each top-level module of ``shared/`` to its new place. A module
of ``shared/`` that is neither in the table nor in :data:`STAYS` is *reported* (and left where it
is), never guessed. The script is idempotent: a module already at its new place is skipped, and
a reference already rewritten no longer matches, so a second run changes nothing.

What it rewrites, in every file git tracks (plus untracked, unignored ones):

- relative imports inside ``shared/`` (AST: each import is resolved against the module's old
  place, mapped through the table and re-expressed relative to its new place);
- ``from shared import x`` / ``from .shared import x`` / ``from hermite_heart.shared import x``
  in Python files outside ``shared/`` (AST), and the single-line form in Markdown;
- dotted names ``shared.x`` (imports, mkdocstrings ``::: shared.x``, strings, docstrings; also
  ``.shared.x`` and ``hermite_heart.shared.x``, the add-on's vendored copy);
- paths ``shared/x.py`` and ``"shared" / "x.py"`` (contract tests, docs, the mutation pass).

Afterwards it sorts the imports of the Python files it changed (``ruff check --select I --fix``,
when ruff is installed) so ``ruff check .`` stays clean. What needs no rewrite: pyproject's
package list (``shared*``), the add-on build (``tools/build_extension.py`` copies ``shared/``
as a tree) and the import-layer contract (its LAYERS are package prefixes).
"""

from __future__ import annotations

import argparse
import ast
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: old module (relative to ``shared``) -> new module (relative to ``shared``).
MOVES: dict[str, str] = {
    # documents: the data exchanged between the add-on and the solver, and their files
    "errors": "documents.errors",
    "mesh_document": "documents.mesh_document",
    "solution_document": "documents.solution_document",
    "simulation_request": "documents.simulation_request",
    "beat_request": "documents.beat_request",
    "document_files": "documents.document_files",
    "validation": "documents.validation",
    "mesh_summary": "documents.mesh_summary",
    # the simulation request's pieces (issue 27's split on branch files)
    "request_beat": "documents.request_beat",
    "request_fields": "documents.request_fields",
    "request_sections": "documents.request_sections",
    # formats: other programs' file formats
    "ex_format": "formats.ex_format",
    "ex_reader": "formats.ex_reader",
    # the EX reader's pieces (issue 27's split of ex_reader on branch files)
    "ex_basis": "formats.ex_basis",
    "ex_build": "formats.ex_build",
    "ex_headers": "formats.ex_headers",
    "ex_lines": "formats.ex_lines",
    "ex_report": "formats.ex_report",
    # numerics: bases, quadrature, maps, geometry kernels
    "hermite": "numerics.hermite",
    "tricubic": "numerics.tricubic",
    "jets": "numerics.jets",
    "quadrature": "numerics.quadrature",
    "local_to_global": "numerics.local_to_global",
    "gauss_fields": "numerics.gauss_fields",
    "geometry": "numerics.geometry",
    "topology": "numerics.topology",
    "tessellation": "numerics.tessellation",
    "cavity": "numerics.cavity",
    # physiology: fibres, the cardiac cycle, regional strain and the AHA segments
    "fibres": "physiology.fibres",
    "frame_interpolation": "physiology.frame_interpolation",  # split from fibres on branch files
    "cycle_events": "physiology.cycle_events",
    "strain": "physiology.strain",
    "regional": "physiology.regional",
    "segments": "physiology.segments",
}

#: top-level names of ``shared/`` that stay where they are (the groups themselves, and the
#: client of the service's API, which fits no group and is imported by the add-on and the CLI).
STAYS = {
    "__init__",
    "documents",
    "formats",
    "numerics",
    "physiology",
    "modelling",
    "subdivision",
    "templates",
    "service_client",
}

#: docstrings of the group packages this script creates when they do not exist yet.
GROUPS = {
    "documents": "The documents the add-on and the solver exchange (mesh, request, solution), their files.",
    "formats": "Readers and writers of other programs' file formats (CMISS/OpenCMISS EX).",
    "numerics": "Cubic-Hermite bases, quadrature, local-to-global maps and geometry kernels (numpy only).",
    "physiology": "Physiological defaults and bounds, fibres, the cycle, regional strain, AHA segments.",
}

TEXT_SUFFIXES = {".py", ".md", ".yml", ".yaml", ".toml", ".txt", ".cfg", ".ini", ".sh", ".json"}
#: files whose old names are data, not references: this script and its test's small repository
SKIP_FILES = {"tools/regroup_shared.py", "tests/contract/test_regroup_shared.py"}
LINE_LENGTH = 110  # pyproject's [tool.ruff] line-length
SKIP_DIRS = {".git", ".venv", ".venv-numpy2", "site", "node_modules", "__pycache__"}


@dataclass
class Report:
    moved: list[tuple[str, str]] = field(default_factory=list)
    already: list[str] = field(default_factory=list)
    absent: list[str] = field(default_factory=list)
    unmapped: list[str] = field(default_factory=list)
    rewritten: list[str] = field(default_factory=list)
    long_lines: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------- the table
def _map_module(dotted: str) -> str:
    """``shared.a.b`` -> its new dotted name (unchanged when no table entry covers it)."""
    parts = dotted.split(".")
    if len(parts) < 2 or parts[0] != "shared" or parts[1] not in MOVES:
        return dotted
    return ".".join(["shared", *MOVES[parts[1]].split("."), *parts[2:]])


def _module_of(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


# --------------------------------------------------------------------------- moving
def _entry(shared: Path, name: str) -> Path | None:
    """``shared/name.py`` or the package ``shared/name/``, whichever exists."""
    if (shared / f"{name}.py").is_file():
        return shared / f"{name}.py"
    if (shared / name / "__init__.py").is_file():
        return shared / name
    return None


def _git(root: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True, text=True)


def survey(root: Path, report: Report) -> list[tuple[Path, Path]]:
    """The moves still to make; fills the report's already / absent / unmapped lists."""
    shared = root / "shared"
    todo: list[tuple[Path, Path]] = []
    for old, new in MOVES.items():
        src = _entry(shared, old)
        new_parts = new.split(".")
        dest_base = shared.joinpath(*new_parts[:-1])
        if src is None:
            if _entry(dest_base, new_parts[-1]) is not None:
                report.already.append(f"shared.{old} -> shared.{new}")
            else:
                report.absent.append(f"shared.{old}")
            continue
        dest = dest_base / (f"{new_parts[-1]}.py" if src.is_file() else new_parts[-1])
        if dest.exists():
            raise SystemExit(
                f"both {src.relative_to(root)} and {dest.relative_to(root)} exist: resolve by hand"
            )
        todo.append((src, dest))
    for entry in sorted(shared.iterdir()):
        name = entry.stem if entry.suffix == ".py" else entry.name
        is_module = entry.suffix == ".py" or (entry.is_dir() and (entry / "__init__.py").is_file())
        if is_module and name not in MOVES and name not in STAYS:
            report.unmapped.append(str(entry.relative_to(root)))
    return todo


def move(root: Path, todo: list[tuple[Path, Path]], report: Report, dry: bool) -> dict[Path, str]:
    """Make the moves; returns each moved file's new path -> its module name before the move.

    Only this run's moves are returned: a module moved by an earlier run has had its imports
    rewritten already, so its imports resolve against where it is now (that is what makes a
    second run a no-op).
    """
    before: dict[Path, str] = {}
    for group, doc in GROUPS.items():
        init = root / "shared" / group / "__init__.py"
        if any(dest.is_relative_to(init.parent) for _, dest in todo) and not init.exists():
            if not dry:
                init.parent.mkdir(parents=True, exist_ok=True)
                init.write_text(f'"""{doc}"""\n')
                _git(root, "add", str(init.relative_to(root)))
    for src, dest in todo:
        report.moved.append(f"{src.relative_to(root)} -> {dest.relative_to(root)}")
        files = [src] if src.is_file() else sorted(src.rglob("*.py"))
        for f in files:
            before[dest / f.relative_to(src) if src.is_dir() else dest] = _module_of(f, root)
        if not dry:
            dest.parent.mkdir(parents=True, exist_ok=True)
            _git(root, "mv", str(src.relative_to(root)), str(dest.relative_to(root)))
    return before


# --------------------------------------------------------------------------- rewriting Python
def _relative(from_package: list[str], target: list[str]) -> tuple[int, str]:
    """(level, module) of a relative import of ``target`` from inside ``from_package``."""
    common = 0
    while common < min(len(from_package), len(target)) and from_package[common] == target[common]:
        common += 1
    return len(from_package) - common + 1, ".".join(target[common:])


def _format_from(indent: str, level: int, module: str, names: list[str], width: int = 110) -> str:
    head = f"{indent}from {'.' * level}{module} import "
    line = head + ", ".join(names)
    if len(line) <= width:
        return line
    inner = "".join(f"{indent}    {n},\n" for n in names)
    return f"{head}(\n{inner}{indent})"


def _alias(a: ast.alias) -> str:
    return a.name if a.asname is None else f"{a.name} as {a.asname}"


def _rewrite_relative(
    node: ast.ImportFrom, old_pkg: list[str], new_pkg: list[str]
) -> list[tuple[int, str, list[str]]] | None:
    """New (level, module, names) statements for a relative import in shared/, or None if unchanged.

    Each name is resolved as ``<module>.<name>`` against the old place and mapped through the
    table; the statement imports it from the mapped parent. That is the mapped module itself
    when ``name`` is an attribute, and the new group when ``name`` is a moved module
    (``from .. import geometry`` -> ``from ..numerics import geometry``).
    """
    base = old_pkg[: len(old_pkg) - (node.level - 1)]
    module = base + (node.module.split(".") if node.module else [])
    groups: dict[tuple[int, str], list[str]] = {}
    changed = False
    for a in node.names:
        target = _map_module(".".join([*module, a.name])).split(".")[:-1]
        level, mod = _relative(new_pkg, target)
        if (level, mod) != (node.level, node.module or ""):
            changed = True
        groups.setdefault((level, mod), []).append(_alias(a))
    if not changed:
        return None
    return [(lvl, mod, names) for (lvl, mod), names in groups.items()]


def _rewrite_from_shared(node: ast.ImportFrom) -> list[tuple[int, str, list[str]]] | None:
    """``from [pkg.]shared import x, y`` outside shared/: the moved names from their group."""
    groups: dict[str, list[str]] = {}
    changed = False
    for a in node.names:
        if a.name in MOVES:
            parent = MOVES[a.name].rpartition(".")[0]
            mod = f"{node.module}.{parent}"
            changed = True
        else:
            mod = node.module or ""
        groups.setdefault(mod, []).append(_alias(a))
    if not changed:
        return None
    return [(node.level, mod, names) for mod, names in groups.items()]


def rewrite_python(text: str, path: Path, root: Path, old_module: str | None) -> str:
    """AST pass: relative imports inside shared/ (``old_module`` given) or ``from …shared import``."""
    try:
        tree = ast.parse(text, filename=str(path))
    except SyntaxError:
        return text
    lines = text.splitlines(keepends=True)
    edits: list[tuple[int, int, str]] = []
    if old_module is not None:
        is_pkg = path.name == "__init__.py"
        old_pkg = old_module.split(".") if is_pkg else old_module.split(".")[:-1]
        new_module = _module_of(path, root)
        new_pkg = new_module.split(".") if is_pkg else new_module.split(".")[:-1]
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        if old_module is not None:
            if node.level == 0:
                continue
            stmts = _rewrite_relative(node, old_pkg, new_pkg)
        else:
            mod = node.module or ""
            if not (mod == "shared" or mod.endswith(".shared")):
                continue
            stmts = _rewrite_from_shared(node)
        if stmts is None:
            continue
        first, last = node.lineno - 1, (node.end_lineno or node.lineno) - 1
        indent = lines[first][: node.col_offset]
        tail = lines[last][node.end_col_offset or 0 :]
        head_rest = lines[first][: node.col_offset]
        if head_rest.strip():  # an import after other code on its line: leave it alone
            continue
        new = "\n".join(_format_from(indent, lvl, mod, names) for lvl, mod, names in stmts)
        edits.append((first, last, new + (tail if tail.strip() else "\n")))
    for first, last, new in sorted(edits, reverse=True):
        lines[first : last + 1] = [new]
    return "".join(lines)


# --------------------------------------------------------------------------- rewriting text
def _alternation() -> str:
    return "|".join(sorted(map(re.escape, MOVES), key=len, reverse=True))


def rewrite_text(text: str, markdown: bool) -> str:
    alt = _alternation()

    def dotted(m: re.Match[str]) -> str:
        return f"shared.{MOVES[m.group(1)]}"

    text = re.sub(rf"(?<![\w])shared\.({alt})(?![\w])", dotted, text)
    text = re.sub(
        rf"(?<![\w])shared/({alt})(?=\.py\b|/)",
        lambda m: "shared/" + MOVES[m.group(1)].replace(".", "/"),
        text,
    )

    def joined(m: re.Match[str]) -> str:
        q, sep, q2, name = m.group(1), m.group(2), m.group(3), m.group(4)
        parts = MOVES[name].split(".")
        return (
            q
            + "shared"
            + q
            + "".join(f"{sep}{q2}{p}{q2}" for p in parts[:-1])
            + f"{sep}{q2}{parts[-1]}.py{q2}"
        )

    text = re.sub(rf"([\"'])shared\1(\s*/\s*)([\"'])({alt})\.py\3", joined, text)
    if markdown:

        def md_from(m: re.Match[str]) -> str:
            indent, pkg, names = m.group(1), m.group(2), [n.strip() for n in m.group(3).split(",")]
            groups: dict[str, list[str]] = {}
            for n in names:
                base = n.split(" as ")[0].strip()
                mod = f"{pkg}.{MOVES[base].rpartition('.')[0]}" if base in MOVES else pkg
                groups.setdefault(mod, []).append(n)
            return "\n".join(f"{indent}from {mod} import {', '.join(ns)}" for mod, ns in groups.items())

        text = re.sub(r"(?m)^([ \t]*)from ([\w.]*shared) import ([\w ,]+)$", md_from, text)
    return text


def _files(root: Path) -> list[Path]:
    out = subprocess.run(
        ["git", "-C", str(root), "ls-files", "--cached", "--others", "--exclude-standard"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split("\n")
    files = []
    for rel in out:
        if not rel or rel in SKIP_FILES or any(part in SKIP_DIRS for part in Path(rel).parts):
            continue
        p = root / rel
        if p.is_file() and (p.suffix in TEXT_SUFFIXES or p.name.startswith("Dockerfile")):
            files.append(p)
    return files


def rewrite(root: Path, report: Report, dry: bool, before: dict[Path, str]) -> None:
    shared = root / "shared"
    changed_py: list[Path] = []
    for p in _files(root):
        try:
            text = p.read_text(encoding="utf-8")
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        new = text
        if p.suffix == ".py":
            if p.is_relative_to(shared):
                old_module = before.get(p.resolve(), _module_of(p, root))
                new = rewrite_python(new, p, root, old_module)
            else:
                new = rewrite_python(new, p, root, None)
        new = rewrite_text(new, markdown=p.suffix == ".md")
        if new != text:
            report.rewritten.append(str(p.relative_to(root)))
            if p.suffix == ".py":
                was = set(text.splitlines())
                for i, line in enumerate(new.splitlines(), 1):
                    if len(line) > LINE_LENGTH and line not in was:
                        report.long_lines.append(f"{p.relative_to(root)}:{i}")
            if not dry:
                p.write_text(new, encoding="utf-8")
                if p.suffix == ".py":
                    changed_py.append(p)
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if changed_py and not dry and Path(ruff).exists():
        subprocess.run(
            [ruff, "check", "--quiet", "--select", "I", "--fix", *map(str, changed_py)], cwd=root, check=False
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dry-run", action="store_true", help="say what would change; change nothing")
    ap.add_argument("--root", type=Path, default=ROOT, help="repository root (default: this checkout)")
    args = ap.parse_args(argv)
    root = args.root.resolve()
    report = Report()
    todo = survey(root, report)
    before = move(root, todo, report, args.dry_run)
    # after the moves, files are at their new places; the rewrite resolves each against its old one
    rewrite(root, report, args.dry_run, {k.resolve(): v for k, v in before.items()})
    verb = "would move" if args.dry_run else "moved"
    print(f"{verb} {len(report.moved)} modules:")
    for line in report.moved:
        print(f"  {line}")
    if report.already:
        print(f"already in place: {len(report.already)}")
    for name in report.absent:
        print(f"in the table but absent (not in this tree, nothing to move): {name}")
    for name in report.unmapped:
        print(f"NOT IN THE TABLE, left where it is: {name} (add it to MOVES or STAYS)")
    print(f"{'would rewrite' if args.dry_run else 'rewrote'} references in {len(report.rewritten)} files")
    if report.long_lines:
        print(
            f"{len(report.long_lines)} rewritten lines are longer than {LINE_LENGTH} characters: "
            "`ruff format .` wraps the code; wrap the docstrings and comments among them by hand:"
        )
        for where in report.long_lines:
            print(f"  {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
