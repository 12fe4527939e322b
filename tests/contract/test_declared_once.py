"""Each physiological default is declared once: in shared/physiology/defaults.py (issue 22, issue 27).

A grep over the code (``shared``, ``solver_service``, ``blender_addon``, ``examples``, ``tools``,
``benchmarks``; not the tests, which may state a value to check it): the paper's Holzapfel–Ogden
numbers as literals, and each named default bound to a literal (``SIGMA_SCALE = 0.6``,
``default=75.0`` beside a heart rate, ``ATRIAL_ONSET_S = -0.120``, …) appear in the defaults
module only. The literal patterns were checked to find the declarations that were repeated in 8
files before (e.g. the add-on's ``SIGMA_SCALE = 0.6`` and ``heart_rate_bpm: float = 75.0``).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HOME = "shared/physiology/defaults.py"
PACKAGES = ("shared", "solver_service", "blender_addon", "examples", "tools", "benchmarks")
# The published parameter tables of the 0D and sarcomere models (R1 §3.1, Regazzoni 2022,
# Lumens 2009): their own defaults, which the beat's defaults override in the request.
MODEL_TABLES = {
    "solver_service/circulation/parameters.py",
    "solver_service/circulation/regazzoni.py",
    "solver_service/mechanics/lumens.py",
}
HO_VALUES = (0.684, 9.726, 15.779)

# (what, pattern on one source line); a line matching is a declaration of that default
NAMED = [
    ("heart rate 75 bpm", r"(heart_rate\w*|bpm)\W[^#\n]{0,40}\b75(\.0)?\b"),
    ("heart rate 75 bpm", r"^\s*HEART_RATE\w*\s*=\s*75"),
    ("cycle 0.8 s", r"(cycle\w*)\W[^#\n]{0,40}\belse 0\.8\b"),
    ("sigma scale", r"^\s*SIGMA_SCALE\s*=\s*\d"),
    ("sigma scale", r"sigma_scale\s*(:\s*float\s*)?=\s*(0\.6|1\.3)\b"),
    ("C_rest", r"^\s*C_REST\s*=\s*\d"),
    ("atrial onset", r"ONSET_S\s*=\s*-?0\.12"),
    ("atrial onset", r"\"onset_s\":\s*-0\.12"),
    ("atrial stiffening", r"^\s*ATRIAL_STIFFENING\s*=\s*\d"),
    ("infarct scale", r"^\s*INFARCT_SCALE\s*=\s*\d"),
    ("infarct scale", r"infarct_scale\s*(:\s*float\s*)?=\s*0\.1\b"),
    ("infarct scale", r"(infarct_scale|\"Infarct contractility\").*default=0\.1\b"),
    ("R1 overrides", r"\"sys\":\s*1\.85"),
    ("R1 overrides", r"\"compliance\":\s*0\.71"),
    ("transverse fraction", r"\"transverse_fraction\",?\s*:?\s*0\.3\b"),
    ("dt bound", r"\bdt\w*\s*>\s*0\.01\b"),
    ("dt_max bound", r"dt_max\w*\s*>\s*0\.02\b"),
]


def _code_files():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel not in MODEL_TABLES:
                yield rel, path


def _numbers(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Constant) and isinstance(node.value, float):
            yield node.lineno, node.value


def test_the_papers_holzapfel_ogden_numbers_are_written_once():
    found = {v: [] for v in HO_VALUES}
    for rel, path in _code_files():
        for line, value in _numbers(path):
            if value in found:
                found[value].append(f"{rel}:{line}")
    for value, where in found.items():
        assert where and all(w.startswith(HOME + ":") for w in where), (value, where)
        assert len(where) == 1, (value, where)


@pytest.mark.parametrize(("what", "pattern"), NAMED)
def test_each_named_default_is_declared_in_the_defaults_module_only(what, pattern):
    rx = re.compile(pattern)
    hits = []
    for rel, path in _code_files():
        if rel == HOME:
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0] if not line.lstrip().startswith(("'", '"')) else ""
            if rx.search(code):
                hits.append(f"{rel}:{i}: {line.strip()}")
    assert not hits, f"{what} declared outside {HOME}:\n" + "\n".join(hits)


def test_the_patterns_find_a_declaration():
    # the grep is not blind: each pattern finds the kind of line it forbids
    samples = {
        "heart rate 75 bpm": 'heart_rate: FloatProperty(name="Heart rate (bpm)", default=75.0)',
        "sigma scale": "SIGMA_SCALE = 0.6",
        "C_rest": "C_REST = 0.0",
        "atrial onset": "ATRIAL_ONSET_S = -0.120",
        "atrial stiffening": "ATRIAL_STIFFENING = 2.0",
        "infarct scale": "INFARCT_SCALE = 0.1",
        "R1 overrides": 'CIRCULATION = {"resistances": {"sys": 1.85}}',
        "cycle 0.8 s": "cycle = 60.0 / rate if rate and rate > 0 else 0.8",
        "dt bound": "if dt > 0.01:",
        "dt_max bound": "if dt_max < dt or dt_max > 0.02:",
    }
    for what, line in samples.items():
        assert any(re.search(p, line) for w, p in NAMED if w == what), what


def test_unloading_does_not_import_the_reproduction():
    # issue 27: unloading took its material and valve plane from reproduction.protocol (an arrow up)
    bad = []
    for path in sorted((ROOT / "solver_service/unloading").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                name = ("." * node.level) + (node.module or "")
                if "reproduction" in name:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {name}")
    assert not bad, "\n".join(bad)
