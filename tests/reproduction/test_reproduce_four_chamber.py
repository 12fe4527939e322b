"""``hermite-heart reproduce jafari2019 --mesh four-chamber --anatomy idealised --quick``: one beat
of the coarse idealised four-chamber heart (230 elements, four FE chambers), healthy and infarct
side by side, end to end, with the four-cavity unloading check alongside (benchmark: with modified
Newton and the 3 / 6 ms step a four-chamber beat is 213 steps, ~230 s of CPU per case; 30 min of
wall time at load 11-14 on the 2-core machine, the last 6 min the unloading check alone; every
assertion below held for that run of the same command, then without ``--anatomy idealised``, the
default before, on 2026-12-15, f3cd404).

Checks what must hold for any correct run, not the paper's numbers (README "Reproducing the paper
on the four-chamber mesh" has the measured table): every output is written, the ventricular loops
have positive work, the atria contract before the ventricles, the infarct lowers LV work, the fixed
point returns the known zero-pressure reference of all four cavities.
"""

from __future__ import annotations

import json

import pytest

from solver_service.cli import main

pytestmark = pytest.mark.benchmark


def test_reproduce_four_chamber_quick(tmp_path, capsys):
    rc = main(
        [
            *("reproduce", "jafari2019", "--mesh", "four-chamber", "--anatomy", "idealised"),
            *("--out", str(tmp_path), "--quick", "--json"),
        ]
    )
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0
    for name in ("table3.md", "pv_loops.png", "atria.png", "metrics.csv", "beats.csv", "unloading.md"):
        assert (tmp_path / name).stat().st_size > 0, name
    prov = json.loads((tmp_path / "provenance.json").read_text())
    assert prov["mesh"]["elements"] == 230
    h, i = prov["summaries"]["healthy"], prov["summaries"]["infarct"]
    for s in (h, i):
        assert s["lv_work_kpa_ml"] > 0 and s["rv_work_kpa_ml"] > 0
        assert 0 < s["lv_ef_pct"] < 100 and 0 < s["rv_ef_pct"] < 100
        for a in ("la", "ra"):
            # the atria empty in the 120 ms between their onset and the ventricles' (the atrial
            # kick; README: LA 13.3 mL, RA 8.5 mL; the RA pressure still rises at the ventricular
            # onset, the LA's peaks 27 ms before it)
            assert s[f"{a}_kick_ml"] > 3.0, a
            assert s[f"{a}_min_volume_ml"] < s[f"{a}_max_volume_ml"], a
        assert 0 < s["la_before_ventricle_ms"] <= 120
    assert i["lv_work_kpa_ml"] < h["lv_work_kpa_ml"]
    assert out["headline"]["total_work_pct"] < 0
    assert 0.10 < prov["infarct"]["fraction"] < 0.20
    chk = prov["unloading_check"]["chambers"]
    assert set(chk) == {"lv", "rv", "la", "ra"}
    for c, r in chk.items():
        assert r["fixed_point_ml"] == pytest.approx(r["reference_ml"], rel=5e-3), c
        assert r["passive_edv_ml"] > r["reference_ml"], c
    assert prov["peak_rss_mb"]["together"] < 12 * 1024
