"""``hermite-heart reproduce jafari2019 --anatomy human --quick``: the human four-chamber heart end to end
(benchmark: the fixed-point unloading of the stored end-diastolic shape, then one beat of the
healthy and the infarct case side by side; tens of minutes on a loaded 2-core machine, see
docs/human-four-chamber.md).

Checks what must hold for any correct run, not the measured numbers (those are the docs page's):
the unloading reached its tolerance and shrank every chamber, the reference the beat ran on is
the unloaded one, every output is written, the loops have positive work, the beat refills the
ventricles above their unloaded volumes, the LV's peak is well above the RV's, the infarct lowers
the LV's work and peak, and the metrics exist on this template.
"""

from __future__ import annotations

import csv
import json

import pytest

from shared.templates.anatomical import anatomical
from solver_service.cli import main

pytestmark = [pytest.mark.benchmark, pytest.mark.timeout(5400)]


def test_reproduce_quick_on_the_human_four_chamber_heart(tmp_path, capsys):
    rc = main(["reproduce", "jafari2019", "--anatomy", "human", "--out", str(tmp_path), "--quick", "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0
    for name in (
        "table3.csv",
        "table3.md",
        "pv_loops.png",
        "atria.png",
        "metrics.csv",
        "validation.md",
        "provenance.json",
        "healthy.npz",
        "infarct.npz",
        "unloaded_fixed-point_coarse.npz",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    assert not (tmp_path / "unloading.md").exists()  # no check: this run unloads for real
    prov = json.loads((tmp_path / "provenance.json").read_text())
    assert prov["mesh"]["elements"] == anatomical("four-chamber", "human").n_elements
    assert prov["mesh"]["geometry"] == "ed" and prov["mesh"]["unload"] == "fixed-point"
    un = prov["unloading"]
    # the fixed point's own criterion (1e-4 of the parameters' norm), met; each chamber's reference
    # smaller than its stored (end-diastolic) cavity, and the wall volume kept (mixed u-p: within 2 %)
    assert un["converged"] and un["errors"][-1] < un["tol"]
    assert set(un["target_ml"]) == {"lv", "rv", "la", "ra"}
    for c, v in un["target_ml"].items():
        assert 0.2 * v < un["volumes_ml"][f"{c}_unloaded_ml"] < v, c
    assert abs(un["wall_volume_change"]) < 0.02
    h, i = prov["summaries"]["healthy"], prov["summaries"]["infarct"]
    for s in (h, i):
        assert s["lv_work_kpa_ml"] > 0 and s["rv_work_kpa_ml"] > 0
        assert s["min_aortic_pressure_mmhg"] < s["lv_peak_pressure_mmhg"]
        assert s["lv_peak_pressure_mmhg"] > 2 * s["rv_peak_pressure_mmhg"]
        assert 0 < s["lv_ef_pct"] < 100 and 0 < s["rv_ef_pct"] < 100
        for c in ("lv", "rv"):  # the beat fills each ventricle above its zero-pressure volume
            assert s[f"{c}_edv_ml"] > un["volumes_ml"][f"{c}_unloaded_ml"], c
    assert i["lv_work_kpa_ml"] < h["lv_work_kpa_ml"]
    assert i["lv_peak_pressure_mmhg"] < h["lv_peak_pressure_mmhg"]
    assert out["headline"]["total_work_pct"] < 0
    assert 0.10 < prov["infarct"]["fraction"] < 0.20
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    assert {r["metric"] for r in rows} >= {"apex_base", "lv_septum_lateral", "rv_basal"}
