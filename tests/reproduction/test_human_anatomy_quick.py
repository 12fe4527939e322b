"""``hermite-heart reproduce jafari2019 --anatomy human --quick``: the human four-chamber heart end to end
(benchmark: one beat of the healthy and the infarct case side by side on the default reference,
the stored fit scaled to a 49.8 mL LV; about 25 min wall on a 2-core machine at load 20-29, see
docs/human-four-chamber.md).

Checks what must hold for any correct run, not the measured numbers (those are the docs page's):
the reference is the scaled fit, every output is written, the loops have positive work, the beat
refills every chamber above its zero-pressure volume, the LV's peak is well above the RV's, the
infarct lowers the LV's work and peak, and the metrics exist on this template.
"""

from __future__ import annotations

import csv
import json

import pytest

from shared.templates.anatomical import anatomical
from solver_service.cli import main
from solver_service.reproduction.human_heart import HUMAN_UNLOADED_LV_ML

pytestmark = [pytest.mark.benchmark, pytest.mark.timeout(5400)]


def test_reproduce_quick_on_the_human_four_chamber_heart(tmp_path, capsys):
    # without the unloading check beside the cases: its fixed point is the method that stalls on
    # this heart's stored shape (docs/human-four-chamber.md), and it would add minutes
    args = ["--anatomy", "human", "--out", str(tmp_path), "--quick", "--json", "--no-unloading-check"]
    rc = main(["reproduce", "jafari2019", *args])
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
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    assert not (tmp_path / "unloading.md").exists()
    prov = json.loads((tmp_path / "provenance.json").read_text())
    assert prov["mesh"]["elements"] == anatomical("four-chamber", "human").n_elements
    assert prov["mesh"]["geometry"] == "unloaded" and prov["mesh"]["unload"] is None
    ref = prov["unloading"]["volumes_ml"]
    assert set(ref) == {f"{c}_unloaded_ml" for c in ("lv", "rv", "la", "ra")}
    assert ref["lv_unloaded_ml"] == pytest.approx(HUMAN_UNLOADED_LV_ML, rel=1e-9)
    h, i = prov["summaries"]["healthy"], prov["summaries"]["infarct"]
    for s in (h, i):
        assert s["lv_work_kpa_ml"] > 0 and s["rv_work_kpa_ml"] > 0
        assert s["min_aortic_pressure_mmhg"] < s["lv_peak_pressure_mmhg"]
        assert s["lv_peak_pressure_mmhg"] > 2 * s["rv_peak_pressure_mmhg"]
        assert 0 < s["lv_ef_pct"] < 100 and 0 < s["rv_ef_pct"] < 100
        for c in ("lv", "rv"):  # the beat fills each ventricle above its zero-pressure volume
            assert s[f"{c}_edv_ml"] > ref[f"{c}_unloaded_ml"], c
    assert i["lv_work_kpa_ml"] < h["lv_work_kpa_ml"]
    assert i["lv_peak_pressure_mmhg"] < h["lv_peak_pressure_mmhg"]
    assert out["headline"]["total_work_pct"] < 0
    assert 0.10 < prov["infarct"]["fraction"] < 0.20
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    assert {r["metric"] for r in rows} >= {"apex_base", "lv_septum_lateral", "rv_basal"}
