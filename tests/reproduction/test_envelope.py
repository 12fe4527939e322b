"""The envelope (:mod:`solver_service.reproduction.envelope`) on the 0D path: its points hold the
healthy row, its infarct laws act as stated, and a 2-worker ``dask.distributed`` cluster gives the
same outcomes as the points run here."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from solver_service.circulation.chamber_law import ChamberLaw
from solver_service.circulation.parameters import R1Parameters
from solver_service.reproduction import envelope as env
from solver_service.reproduction.calibrate import PAPER_HEALTHY, ROW, calibrate
from solver_service.reproduction.protocol import CIRCULATION

FE_LAWS = {"lv": {"emin": 0.214, "eact": 4.85, "v0": 10.0}, "rv": {"emin": 0.122, "eact": 0.699, "v0": 20.0}}
GRID = {"c_sv": (5.0, 15.0), "c_pv": (40.0,), "lv_scale": (1.0,)}  # stiff veins: fast periodic beats
LAWS = {"Emax x0.75": (0.75, 1.0)}


@pytest.fixture(scope="module")
def base():
    return R1Parameters.from_dict({**CIRCULATION, **FE_LAWS})


@pytest.fixture(scope="module")
def start(base):
    return calibrate(base).values


def test_points_are_the_full_factorial():
    pts = env.points({"c_sv": (5.0, 15.0), "c_pv": (40.0,), "lv_scale": (1.0, 0.5)}, LAWS)
    assert len(pts) == 4 and {(p.c_sv, p.lv_scale) for p in pts} == {(5, 1), (5, 0.5), (15, 1), (15, 0.5)}
    assert len(env.points()) == 4 * 3 * 3 * len(env.LAWS)


def test_a_point_holds_the_row_and_sets_its_free_quantities(base, start):
    p = env.points(GRID, LAWS)[0]
    heart = env.heart_at(base, p)
    assert (heart.sv.compliance, heart.pv.compliance, heart.lv.eact) == (5.0, 40.0, base.lv.eact)
    o = env.run_point(base, p, start=start)
    assert o.success
    for k in ROW:
        assert o.healthy[k] == pytest.approx(PAPER_HEALTHY[k], rel=1e-7)
    # a weaker LV lowers LV work and peak pressure, in both readings
    for e in (o.acute, o.periodic):
        assert e["lv_work_pct"] < 0 and e["lv_peak_pressure_pct"] < 0 and e["total_work_pct"] < 0
    no_change = env.run_point(base, replace(p, law="none", eact_factor=1.0), start=start)
    for e in (no_change.acute, no_change.periodic):  # the healthy heart against itself
        assert max(abs(v) for v in e.values()) < 1e-5


def test_two_worker_dask_cluster_gives_the_local_outcomes(base, start, tmp_path):
    pytest.importorskip("dask.distributed")
    from dask.distributed import LocalCluster

    pts = env.points(GRID, LAWS)
    local = [env.run_point(base, p, start=start) for p in pts]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert len(cluster.workers) == 2
        remote = env.sweep(base, pts, scheduler=cluster.scheduler_address, start=start)
    for a, b in zip(local, remote, strict=True):
        assert a.point == b.point and a.success and b.success
        for k in a.acute:
            assert b.acute[k] == pytest.approx(a.acute[k], rel=1e-12, abs=1e-12)
            assert b.periodic[k] == pytest.approx(a.periodic[k], rel=1e-12, abs=1e-12)
    text = env.write_envelope(remote, tmp_path, "two points")
    rows = list(csv.DictReader((tmp_path / "envelope.csv").open()))
    assert len(rows) == 2 and float(rows[0]["c_sv"]) == 5.0
    assert float(rows[1]["healthy_lv_work_kpa_ml"]) == pytest.approx(557.0, rel=1e-7)
    assert (tmp_path / "envelope.png").stat().st_size > 0
    assert "| Emax x0.75 | 2 |" in text
    json.dumps([o.flat() for o in remote])  # plain values


def test_fe_law_is_the_surrogate_ratio(base):
    inf = replace(base, lv=replace(base.lv, eact=base.lv.eact * 0.8, emin=base.lv.emin * 1.1))
    assert env.fe_law(base, inf) == pytest.approx((0.8, 1.1), rel=1e-14)
    assert np.isfinite(env.MATCH_FRACTION)


# --- the envelope on the FE heart's fitted chamber laws with the size fit (docs/reproduction-metrics.md §3)
KLOTZ = {
    "lv": ChamberLaw(pc=6.96, pk=10.36, pb=0.2705, vref=82.42, ees=19.13, ves=32.32),
    "rv": ChamberLaw(pc=0.90, pk=7.40, pb=0.0879, vref=90.04, ees=4.035, ves=35.96),
}
# the draft FE infarct's own LV law, fitted on the same run (ees x0.81, ESPVR intercept +3.4 mL)
KLOTZ_INFARCT = ChamberLaw(pc=7.84, pk=10.78, pb=0.278, vref=83.42, ees=15.47, ves=35.67)
# near the size fit at C_sv 5, C_pv 40 (a first guess: the fit goes on from here)
SIZE_START = {"r_sys": 0.46, "c_sa": 3.1, "heart_scale": 1.11, "r_pul": 0.15}


@pytest.fixture(scope="module")
def klotz_base():
    from solver_service.reproduction.calibrate import STRESSED_VOLUME_ML, with_fitted

    return with_fitted(R1Parameters.from_dict(CIRCULATION), {"stressed_volume": STRESSED_VOLUME_ML})


def test_size_fitted_point_holds_the_row_and_uses_the_fe_infarct_law(klotz_base):
    """A point on the fitted laws holds the row through the heart scale; law "FE" is the FE
    infarct's own LV law (a weaker, right-shifted ESPVR: LV work and peak fall); the no-change
    law leaves the healthy heart unchanged (to the periodic beat's 1e-9 mL convergence)."""
    from solver_service.reproduction.calibrate import FITTED_SIZE

    p = env.Point(5.0, 40.0, 1.0, "FE", 1.0, 1.0)
    laws = {**KLOTZ, env.INFARCT_LV: KLOTZ_INFARCT}
    o = env.run_point(klotz_base, p, start=SIZE_START, laws=laws, fitted=FITTED_SIZE)
    assert o.success, o.message
    for k in ROW:
        assert o.healthy[k] == pytest.approx(PAPER_HEALTHY[k], rel=1e-7)
    assert 1.0 < o.calibration["heart_scale"] < 1.3
    for e in (o.acute, o.periodic):
        assert e["lv_work_pct"] < 0 and e["lv_peak_pressure_pct"] < 0
    none = replace(p, law="none")
    same = env.run_point(klotz_base, none, start=o.calibration, laws=KLOTZ, fitted=FITTED_SIZE)
    for e in (same.acute, same.periodic):
        assert max(abs(v) for v in e.values()) < 1e-5
    # Emax x0.75 on the fitted law: its ESPVR slope x0.75, its EDPVR unchanged
    law = env.infarct_law(KLOTZ["lv"], 0.75, 1.0)
    assert (law.ees, law.ves, law.pk) == (0.75 * KLOTZ["lv"].ees, KLOTZ["lv"].ves, KLOTZ["lv"].pk)


def test_two_worker_dask_cluster_gives_the_local_outcomes_on_fitted_laws(klotz_base):
    """The fitted laws (with the FE infarct's under INFARCT_LV) and the size fit travel to the
    workers as plain dicts and give the local outcomes to rounding."""
    pytest.importorskip("dask.distributed")
    from dask.distributed import LocalCluster

    from solver_service.reproduction.calibrate import FITTED_SIZE

    laws = {**KLOTZ, env.INFARCT_LV: KLOTZ_INFARCT}
    pts = env.points(GRID, {"FE": (1.0, 1.0)})
    local = [env.run_point(klotz_base, p, start=SIZE_START, laws=laws, fitted=FITTED_SIZE) for p in pts]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = env.sweep(klotz_base, pts, cluster.scheduler_address, start=SIZE_START, laws=laws,
                           fitted=FITTED_SIZE)  # fmt: skip
    for a, b in zip(local, remote, strict=True):
        assert a.success and b.success and a.calibration == pytest.approx(b.calibration, rel=1e-12)
        for k in a.periodic:
            assert b.periodic[k] == pytest.approx(a.periodic[k], rel=1e-12, abs=1e-12)


def test_corners_are_the_venous_extremes_with_the_nearest_calibrated_point_standing_in():
    from solver_service.reproduction.envelope_corners import corner_outcomes, corners_md

    def outcome(c_sv, c_pv, ok=True, law="FE", s=1.0):
        return env.Outcome(env.Point(c_sv, c_pv, s, law, 1.0, 1.0), ok, {"heart_scale": 1.1}, {})

    outs = [outcome(a, b, ok=(a, b) != (5.0, 5.0)) for a in (5.0, 15.0, 110.0) for b in (5.0, 40.0)]
    outs += [outcome(5.0, 5.0, law="Emax x0.75"), outcome(110.0, 40.0, s=0.5)]
    got = [(o.point.c_sv, o.point.c_pv) for o in corner_outcomes(outs)]
    assert got == [(15.0, 5.0), (5.0, 40.0), (110.0, 5.0), (110.0, 40.0)]  # (5, 5) failed: (15, 5) stands in
    assert corner_outcomes(outs, 2) == corner_outcomes(outs)[:2]
    from solver_service.reproduction.envelope_corners import EFFECT_KEYS

    three = EFFECT_KEYS[:3]
    rec = {
        "corner": 1,
        "c_sv": 5.0,
        "c_pv": 40.0,
        "heart_scale": 1.1,
        "row_error_pct": dict.fromkeys(ROW, 0.5),
        "fe_effects": dict.fromkeys(three, -8.0),
        "surrogate_effects": dict.fromkeys(three, -7.0),
        "effect_error_points": dict.fromkeys(EFFECT_KEYS, -1.0),
    }
    text = corners_md([rec])
    assert "to 0.5 %" in text and "to 1.0 percentage points" in text


def test_concurrent_corner_runs_name_the_run_that_failed(tmp_path):
    """The corners run at once, each in its own process (envelope_corners.run_concurrently): a run
    that fails (here: its reference mesh does not exist) is named with its log, not lost."""
    from pathlib import Path

    from solver_service.reproduction import jafari2019
    from solver_service.reproduction.envelope_corners import run_concurrently

    bad = jafari2019.Options(
        out=tmp_path / "corner1",
        mesh="biventricular",
        resolution="draft",
        reference=Path(tmp_path / "no_such_mesh.npz"),
        unloading_check=False,
        progress=False,
    )
    with pytest.raises(RuntimeError, match=r"corner1 failed \(exit 1\); see .*corner1\.log"):
        run_concurrently([bad])
    assert "no_such_mesh" in (tmp_path / "corner1.log").read_text()
    assert run_concurrently([]) == []


def test_the_fe_run_nearest_the_paper_is_the_calibrated_full_strength_fe_point_closest_in_effects():
    from solver_service.reproduction.envelope_corners import nearest_paper

    def outcome(c_sv, total, lv, rv, ok=True, law="FE", s=1.0):
        effects = {"total_work_pct": total, "lv_peak_pressure_pct": lv, "rv_work_pct": rv}
        return env.Outcome(env.Point(c_sv, 40.0, s, law, 1.0, 1.0), ok, {}, {}, {}, effects)

    outs = [
        outcome(5.0, -9.0, -6.0, -5.0),
        outcome(15.0, -15.0, -9.0, -7.0),  # nearest the paper's (-19.8, -13.1, -10.4) of those eligible
        outcome(40.0, -19.8, -13.1, -10.4, ok=False),  # on the paper, but not calibrated
        outcome(110.0, -19.0, -13.0, -10.0, law="Emax x0.75"),  # no FE counterpart
        outcome(110.0, -19.0, -13.0, -10.0, s=0.5),  # a weaker LV than the FE heart's
    ]
    assert nearest_paper(outs) is outs[1]
    assert nearest_paper(outs[2:]) is None
