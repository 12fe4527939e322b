"""``hermite-heart circulation``: JSON, CSV and PNG outputs and one-line errors."""

from __future__ import annotations

import csv
import json

import pytest

from solver_service.cli import main


def test_json_per_beat_metrics(capsys):
    assert main(["circulation", "--beats", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [b["beat"] for b in out["beats"]] == [1, 2]
    lv = out["beats"][1]["lv"]
    assert lv["sv"] == pytest.approx(lv["edv"] - lv["esv"])
    assert lv["work_kpa_ml"] > 0 and out["max_relative_volume_error"] < 1e-10
    assert out["last_beat"]["lv_edv"] == lv["edv"]
    assert out["parameters"]["heart_rate"] == 75.0


def test_csv_png_and_table(tmp_path, capsys):
    path_csv, path_png = tmp_path / "trace.csv", tmp_path / "pv.png"
    args = ["circulation", "--beats", "1", "--hr", "60", "--csv", str(path_csv), "--png", str(path_png)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "60 bpm" in text and "cardiac output" in text
    rows = list(csv.reader(path_csv.open()))
    assert rows[0][:3] == ["t", "V_la", "V_lv"] and rows[0][-1] == "open_pvv"
    assert len(rows) == 1 + 1001  # 1 s at 1 ms, both ends
    assert float(rows[-1][0]) == pytest.approx(1.0)
    total = sum(float(x) for x in rows[-1][1:9])
    assert total == pytest.approx(5000.0, rel=1e-9)
    assert path_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    params = tmp_path / "p.json"
    params.write_text(json.dumps({"lv": {"emax": 3}}))
    assert main(["circulation", "--params", str(params)]) == 2
    assert "circulation.lv.emax" in capsys.readouterr().err
    assert main(["circulation", "--beats", "0"]) == 2
    assert main(["circulation", "--dt", "0.0007"]) == 2  # does not divide the 0.8 s cycle
    assert "must divide" in capsys.readouterr().err
