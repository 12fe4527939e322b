"""``hermite-heart solve`` and ``bench`` through the real CLI entry point."""

from __future__ import annotations

import json

from shared.documents import document_files
from shared.documents.solution_document import SolutionDocument
from solver_service import land
from solver_service.cli import main


def test_solve_json(tmp_path, capsys):
    req = land.sphere({"model": "neo_hookean", "parameters": {"mu": 10.0}}, 2.0, n=2, steps=4)
    path = document_files.save(req.to_dict(), tmp_path / "req.json")
    out = tmp_path / "sol.npz"
    assert main(["solve", str(path), "--out", str(out), "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["converged"] and summary["steps"] == 4 and summary["dofs"] > 0
    assert set(summary["probes"]) == {"inner_pole", "inner_equator"}
    assert abs(summary["probes"]["inner_pole"][2] - 7.68589) < 0.02
    assert "inner" in summary["cavity_volumes_mm3"]
    sol = SolutionDocument.from_dict(document_files.load(out))
    assert sol.converged and sol.n_steps == 4


def test_solve_bad_request_is_one_line(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(
        '{"format": "hermite-heart-simulation-request", "version": 1, "mesh_id": "x", "materials": []}'
    )
    assert main(["solve", str(path), "--out", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err
    assert "materials" in err and len(err.strip().splitlines()) == 1


def test_bench_rejects_unknown_problem(capsys):
    assert main(["bench", "land", "--problems", "4"]) == 2
    assert "--problems" in capsys.readouterr().err
