"""Broyden-updated space mapping (:mod:`solver_service.reproduction.space_mapping`) on 0D hearts.

The "fine model" is a 0D heart made different from its surrogate: weaker and stiffer LV (eact
× 0.7, emin × 1.4), a weaker RV (eact × 0.8) and stiffer systemic veins (C_sv 40 → 20
mL/mmHg); the surrogate is the heart of tests/reproduction/test_calibrate.py. The goal is the fine
heart's own row at known circulation parameters, so the mapping must land on them. Each step
solves the corrected surrogate with the 0D calibration (``calibrate(..., shift=correction)``),
whose residuals are ~1e-12, so the fine residual 1e-6 (log units) is limited by the mapping's
convergence alone. The plain output space mapping (no Broyden update) is run beside it: it is
what the calibration did before, and it converges only linearly.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver_service.circulation.parameters import R1Parameters
from solver_service.reproduction.calibrate import FITTED, ROW, calibrate, periodic_row, with_fitted
from solver_service.reproduction.protocol import CIRCULATION
from solver_service.reproduction.space_mapping import Correction, SpaceMapping, broyden_update, space_mapping

SURROGATE = {
    "lv": {"emin": 0.214, "eact": 4.85, "v0": 10.0},
    "rv": {"emin": 0.122, "eact": 0.699, "v0": 20.0},
}
FINE = {
    "lv": {"emin": 0.214 * 1.4, "eact": 4.85 * 0.7, "v0": 10.0},
    "rv": {"emin": 0.122, "eact": 0.699 * 0.8, "v0": 20.0},
    "sv": {"compliance": 20.0},
}
TRUE = {"r_sys": 0.9, "c_sa": 1.1, "stressed_volume": 2000.0, "r_pul": 0.3}


@pytest.fixture(scope="module")
def models():
    coarse_p = R1Parameters.from_dict({**CIRCULATION, **SURROGATE})
    fine_p = R1Parameters.from_dict({**CIRCULATION, **FINE})

    def log_row(p, z):
        row, _ = periodic_row(with_fitted(p, dict(zip(FITTED, np.exp(z), strict=True))))
        return np.log([row[k] for k in ROW])

    goal_row, _ = periodic_row(with_fitted(fine_p, TRUE))
    goal = {k: goal_row[k] for k in ROW}

    def solve(corr: Correction):
        cal = calibrate(coarse_p, goal, start=dict(zip(FITTED, np.exp(corr.anchor), strict=True)), shift=corr)
        assert cal.success, cal.message
        return np.log([cal.values[k] for k in FITTED])

    return {
        "fine": lambda z: log_row(fine_p, z),
        "coarse": lambda z: log_row(coarse_p, z),
        "solve": solve,
        "goal": np.log([goal[k] for k in ROW]),
        "z0": np.log([CIRCULATION_VALUES[k] for k in FITTED]),
    }


CIRCULATION_VALUES = {"r_sys": 1.85, "c_sa": 0.71, "stressed_volume": 1500.0, "r_pul": 0.08}


def test_broyden_space_mapping_reaches_the_fine_goal(models):
    m = models
    res = space_mapping(m["fine"], m["coarse"], m["solve"], m["z0"], m["goal"], tol=1e-6, max_fine=8)
    assert res.converged, res.history
    assert res.fine_runs <= 6, res.history
    # the fine model's parameters: condition number ~20 times the residual 1e-6
    for k, v in zip(FITTED, np.exp(res.z), strict=True):
        assert v == pytest.approx(TRUE[k], rel=1e-4), k
    # the plain output space mapping has not got there in the same number of fine runs
    args = (m["fine"], m["coarse"], m["solve"], m["z0"], m["goal"])
    plain = space_mapping(*args, tol=1e-6, max_fine=res.fine_runs, broyden=False)
    assert not plain.converged and plain.residual > 10 * res.residual, (plain.history, res.history)


def test_broyden_update_meets_the_secant_condition():
    rng = np.random.default_rng(3)
    e, s, dd = rng.normal(size=(4, 4)), rng.normal(size=4), rng.normal(size=4)
    e1 = broyden_update(e, s, dd)
    assert np.allclose(e1 @ s, dd, atol=1e-12)
    w = rng.normal(size=4)
    w -= (w @ s) / (s @ s) * s  # directions orthogonal to s are unchanged
    assert np.allclose(e1 @ w, e @ w, atol=1e-12)


def test_the_correction_matches_the_fine_run_at_its_point():
    sm = SpaceMapping()
    z0, f0, c0 = np.zeros(2), np.array([1.0, 2.0]), np.array([0.5, 1.0])
    corr = sm.add(z0, f0, c0)
    assert np.allclose(c0 + corr(z0), f0) and np.allclose(corr.matrix, 0.0)
    z1, f1, c1 = np.array([1.0, 0.0]), np.array([3.0, 2.0]), np.array([1.0, 1.5])
    corr = sm.add(z1, f1, c1)
    assert np.allclose(c1 + corr(z1), f1)
    # the secant of the misfit d = f − c along z1 − z0
    assert np.allclose(corr.matrix @ (z1 - z0), (f1 - c1) - (f0 - c0))


def test_calibration_stages_converge_on_a_0d_fine_heart():
    """The calibration's own rounds (:func:`~solver_service.reproduction.calibrate.calibration_stage`
    with the first run's surrogate and one mapping kept), where each "FE run" is the fine 0D heart's
    periodic beat under the round's circulation and the surrogate is the Klotz-type law fitted to
    the first one (not exact: the fine chambers' EDPVR is linear). The fifth run meets the goal
    to 1e-6 relative (measured per-cent misses 71, 16, 0.24, 0.0022, then below 1e-4 %)."""
    from solver_service.reproduction.calibrate import calibration_stage, coarse_models
    from solver_service.reproduction.space_mapping import SpaceMapping

    from .test_calibrate import _beat_solution

    fine_inf = {**FINE, "lv": {**FINE["lv"], "eact": FINE["lv"]["eact"] * 0.75}}
    goal_row, _ = periodic_row(with_fitted(R1Parameters.from_dict({**CIRCULATION, **FINE}), TRUE))
    goal = {k: goal_row[k] for k in ROW}
    circ, mapping, coarse, misses = dict(CIRCULATION), SpaceMapping(), None, []
    for _ in range(5):
        runs = {c: _beat_solution(R1Parameters.from_dict({**circ, **laws})) for c, laws in
                (("healthy", FINE), ("infarct", fine_inf))}  # fmt: skip
        fe, sols = {c: r[1] for c, r in runs.items()}, {c: r[0] for c, r in runs.items()}
        coarse = coarse or coarse_models(sols, circ)
        stage, _ = calibration_stage(fe, sols, circ, goal, True, "klotz", coarse, mapping)
        misses.append(max(abs(v) for v in stage["fe_residuals_pct"].values()))
        circ = stage["next_circulation"]
    assert misses[0] > 10.0 and misses[-1] < 1e-4, misses
