"""``hermite-heart reproduce jafari2019 --mesh biventricular --anatomy human --quick``: one beat of
the human biventricular template (152 elements, scaled to a 49.8 mL LV at zero pressure), healthy
and infarct side by side, end to end (benchmark: 843 s wall as a test at load 4-20, 1194 s at 18-25,
docs/anatomy.md "A beat").

Checks what must hold for any correct beat, not the paper's numbers: the outputs are written, the
loops are counter-clockwise (positive work), the healthy LV ejects a physiological fraction and
builds systemic pressure above the aortic minimum, the infarct lowers LV work and LV peak
pressure, the infarct is 10-20 % of the LV wall and the provenance names the human anatomy.
"""

from __future__ import annotations

import json

import pytest

from solver_service.cli import main

pytestmark = pytest.mark.benchmark


def test_reproduce_quick_on_the_human_template(tmp_path, capsys):
    args = ["reproduce", "jafari2019", "--mesh", "biventricular", "--anatomy", "human", "--quick"]
    rc = main([*args, "--no-unloading-check", "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0
    for name in ("table3.csv", "table3.md", "pv_loops.png", "metrics.csv", "provenance.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    prov = json.loads((tmp_path / "provenance.json").read_text())
    assert prov["mesh"]["anatomy"] == "human" and prov["mesh"]["elements"] == 152
    assert "human anatomy" in (tmp_path / "table3.md").read_text()
    h, i = prov["summaries"]["healthy"], prov["summaries"]["infarct"]
    for s in (h, i):
        assert s["lv_work_kpa_ml"] > 0 and s["rv_work_kpa_ml"] > 0
        assert s["min_aortic_pressure_mmhg"] < s["lv_peak_pressure_mmhg"]
    assert 30 < h["lv_ef_pct"] < 80
    assert i["lv_work_kpa_ml"] < h["lv_work_kpa_ml"]
    assert i["lv_peak_pressure_mmhg"] < h["lv_peak_pressure_mmhg"]
    assert out["headline"]["total_work_pct"] < 0
    assert 0.10 < prov["infarct"]["fraction"] < 0.20
