"""Every reproduction prints the paper's validation metrics: one beat of the draft biventricular heart
(63 elements, healthy and infarct side by side; ~190 s wall at load 2-5, benchmark), end to end.

What must hold for any correct beat, not the paper's numbers: the printed table carries the paper's
and the normal-adult figures; the LV and RV cavities narrow in systole (LV–septum and RV–septum
distances ES < ED) and the RV basal dimension ratio ED/ES exceeds 1; the long axis shortens
(apex–base ES/ED < 1); the infarct shortens the LV less (fractional shortening below the healthy
one's).
"""

from __future__ import annotations

import csv

import pytest

from solver_service.cli import main

pytestmark = pytest.mark.benchmark


def test_reproduce_prints_the_validation_metrics(tmp_path, capsys):
    rc = main(
        [
            *("reproduce", "jafari2019", "--mesh", "biventricular", "--resolution", "draft", "--quick"),
            *("--no-unloading-check", "--out", str(tmp_path)),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "The paper's validation metrics" in out and "| RV basal ED/ES |" in out
    assert "1.62" in out and "1.45 +- 0.13" in out and "0.837" in out
    for name in ("validation.md", "metric_histories.csv", "validation_metrics.png", "metrics.csv"):
        assert (tmp_path / name).stat().st_size > 0, name
    rows = {(r["case"], r["metric"]): r for r in csv.DictReader((tmp_path / "metrics.csv").open())}
    for case in ("healthy", "infarct"):
        for k in ("lv_septum_lateral", "rv_septum_freewall"):
            assert float(rows[(case, k)]["es_mm"]) < float(rows[(case, k)]["ed_mm"]), (case, k)
        assert float(rows[(case, "rv_basal")]["ratio"]) > 1.0
        assert rows[(case, "rv_basal")]["paper"] == "ED/ES 1.62"
        assert float(rows[(case, "apex_base")]["ratio"]) < 1.0
        assert 0 <= float(rows[(case, "apex_base")]["rms_vs_reference_pct"]) < 20
    fs = {c: 1 - float(rows[(c, "lv_septum_lateral")]["ratio"]) for c in ("healthy", "infarct")}
    assert fs["infarct"] < fs["healthy"]
    hist = list(csv.DictReader((tmp_path / "metric_histories.csv").open()))
    assert {r["case"] for r in hist} == {"healthy", "infarct"} and len(hist) > 40
