"""``hermite-heart bench land`` exits non-zero, naming the problem, when a problem fails or
leaves its band (real solves on a 2x1x1 beam, with the band or the iteration limit changed)."""

from __future__ import annotations

import json

import pytest

from solver_service import land
from solver_service.cli import main
from solver_service.commands import bench


@pytest.fixture
def tiny_p1(monkeypatch):
    """P1 on a 2x1x1 beam (about a second). Its tip is not the 8x2x2 value, so each test sets
    the band itself (around or away from the measured tip)."""
    monkeypatch.setattr(bench, "meshes", lambda refine: {1: {"nx": 2, "ny": 1, "nz": 1}})


def _tip(capsys) -> float:
    return json.loads(capsys.readouterr().out)["results"][0]["quantities"]["tip_z"]["value"]


def test_inside_band_exits_zero_and_outside_exits_one(tiny_p1, monkeypatch, capsys):
    monkeypatch.setitem(land.BANDS, 1, {"tip_z": (0.0, 100.0)})
    assert main(["bench", "land", "--problems", "1", "--json"]) == 0
    tip = _tip(capsys)
    monkeypatch.setitem(land.BANDS, 1, {"tip_z": (tip + 1.0, 0.5)})
    assert main(["bench", "land", "--problems", "1"]) == 1
    err = capsys.readouterr().err
    assert "problem 1: tip_z" in err and "outside" in err
    assert main(["bench", "land", "--problems", "1", "--json"]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["ok"] is False and "problem 1: tip_z" in captured.err


def test_failed_problem_exits_one(tiny_p1, monkeypatch, capsys):
    real = land.problem1

    def one_iteration(**kw):
        d = real(**kw).to_dict()
        d["solver"] = {"max_iterations": 1}
        d["load_steps"] = {"count": 1, "max_cuts": 0}
        return type(real(**kw)).from_dict(d)

    monkeypatch.setattr(land, "problem1", one_iteration)
    monkeypatch.setitem(land.BANDS, 1, {"tip_z": (0.0, 100.0)})
    assert main(["bench", "land", "--problems", "1"]) == 1
    err = capsys.readouterr().err
    assert "problem 1: did not converge" in err
