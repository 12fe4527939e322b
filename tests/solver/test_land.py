"""Land et al. (2015) benchmark problems against the bands of verification-benchmarks.md §6b.

Slow (tens of seconds to minutes each on the 2-core machine): marked ``benchmark``. P3 is
reported against a band only (§3.2: the reference itself is unresolved to ~0.5 mm).
"""

from __future__ import annotations

import pytest

from solver_service import land
from solver_service.simulate import run_simulation

pytestmark = pytest.mark.benchmark


def test_problem1_tip():
    sol = run_simulation(land.problem1())
    assert sol.converged
    ref, band = land.BANDS[1]["tip_z"]
    assert abs(sol.probes["tip"][-1, 2] - ref) <= band


def test_problem2_apex():
    sol = run_simulation(land.problem2())
    assert sol.converged
    for name in ("endo_apex", "epi_apex"):
        ref, band = land.BANDS[2][f"{name}_z"]
        assert abs(sol.probes[name][-1, 2] - ref) <= band, name
    # the LV template's undeformed cavity approximates the exact truncated ellipsoid (§2,
    # 2492.1 mm³): −0.34 % on this 6 x 4 x 1 mesh, −0.10 % on 8 x 6 x 2 (measured)
    assert sol.reference_cavity_volumes["lv"] == pytest.approx(2492.1, rel=5e-3)


def test_problem3_reported_in_band():
    sol = run_simulation(land.problem3())
    assert sol.converged
    for name in ("endo_apex", "epi_apex"):
        ref, band = land.BANDS[3][f"{name}_z"]
        assert abs(sol.probes[name][-1, 2] - ref) <= band, name


def test_problem3_converges_on_the_refined_mesh():
    # 12x8x2 (bench land --refine 2): with the quadratic stabilisation κ/2 (J − 1)² the Gauss
    # points of the collapsed apex's outer ring fell to J ~ 6e-6 under the fibres' tension and
    # the line search (det F > 0) stalled at load 0.939; κ (J − 1 − ln J), the same curvature at
    # J = 1 but unbounded as J → 0, converges in the 10 load steps without a cut (measured
    # −12.028 / −15.576 mm; 6x4x1 −11.866 / −15.563)
    sol = run_simulation(land.problem3(12, 8, 2))
    assert sol.converged and sol.n_steps == 10
    for name in ("endo_apex", "epi_apex"):
        ref, band = land.BANDS[3][f"{name}_z"]
        assert abs(sol.probes[name][-1, 2] - ref) <= band, name
