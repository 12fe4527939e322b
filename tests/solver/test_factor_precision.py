"""The single-precision factor (``LinearSolver(precision="single")``, dense and MUMPS) and its use
by the beat's modified strategies (``solver.factor_precision``, ``newton_options.resolve_precision``).

A float32 LU is the exact LU of a matrix within a few float32 roundings of K (backward stable
with partial pivoting), so a back-solve differs from the double one by at most ~κ(K)·eps32
relatively; the beat's secant uses the factor only as an approximate Jacobian and tests every
iterate on the double residual, so its converged states meet the same tolerances as with a
double factor.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from solver_service.mechanics.linear_solver import LinearSolver, available_backends
from solver_service.mechanics.newton_options import resolve_precision

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lv_beat_fixture import beat_request
from test_beat_resume import _run

EPS32 = float(np.finfo(np.float32).eps)
BACKENDS = [b for b in ("dense", "mumps") if b in available_backends()]


def _system(n=300, seed=3):
    # a banded non-symmetric matrix with a known, moderate condition number (~1e3)
    rng = np.random.default_rng(seed)
    A = sp.diags([rng.uniform(1.0, 1e3, n)], [0]) + sp.random(n, n, density=0.02, random_state=seed)
    K = sp.csr_matrix(A)
    return K, rng.standard_normal((n, 3))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_single_precision_factor_back_solves_to_float32_accuracy(backend):
    K, B = _system()
    kappa = float(np.linalg.cond(K.toarray()))
    dbl, sgl = LinearSolver(backend), LinearSolver(backend, precision="single")
    dbl.factorise(K)
    sgl.factorise(K)
    assert (dbl.factor_precision, sgl.factor_precision) == ("double", "single")
    Xd, Xs = dbl.back_solve(B), sgl.back_solve(B)
    assert Xs.dtype == np.float64 and Xs.shape == B.shape
    rel = np.linalg.norm(Xs - Xd, axis=0) / np.linalg.norm(Xd, axis=0)
    # forward error of a backward-stable float32 LU: <= c κ eps32 (c = 10 covers the growth and
    # the n-dependent constant at n = 300; measured ~1e-7 here)
    assert np.all(rel <= 10.0 * kappa * EPS32)
    # and it really is float32 arithmetic: a double LU agrees to ~κ eps64 (1e-13), this one not
    assert np.all(rel > 1e-11)
    # one column and several give the same answer
    assert np.allclose(sgl.back_solve(B[:, 0]), Xs[:, 0], rtol=0, atol=1e-6 * np.abs(Xs[:, 0]).max())


def test_single_precision_falls_back_to_double_where_the_backend_has_none_and_names_are_checked():
    K, B = _system(n=60)
    s = LinearSolver("superlu", precision="single")
    s.factorise(K)
    assert s.factor_precision == "double"
    assert np.allclose(K @ s.back_solve(B), B, atol=1e-10)
    assert LinearSolver("dense").factor_precision == ""  # no factor yet
    with pytest.raises(ValueError, match="unknown factor precision 'half'"):
        LinearSolver("dense", precision="half")


def test_auto_is_single_for_the_modified_strategies_and_the_request_checks_the_name():
    assert resolve_precision("auto", "secant") == "single"
    assert resolve_precision("auto", "modified-newton") == "single"
    for strategy in ("newton", "newton-krylov", "auto"):
        assert resolve_precision("auto", strategy) == "double"
    assert resolve_precision("double", "secant") == "double"
    assert resolve_precision("single", "newton") == "single"
    doc = beat_request((4, 2, 1), beats=1, strategy="secant")
    plain = SimulationRequest.from_dict(doc)
    assert "factor_precision" not in plain.solver  # older requests keep their digest
    doc["solver"]["factor_precision"] = "single"
    chosen = SimulationRequest.from_dict(doc)
    assert chosen.solver["factor_precision"] == "single" and chosen.digest() != plain.digest()
    doc["solver"]["factor_precision"] = "float16"
    with pytest.raises(DocumentError) as err:
        SimulationRequest.from_dict(doc)
    assert err.value.path == "solver.factor_precision"


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_single_precision_secant_beat_meets_the_double_beats_states(backend, monkeypatch):
    # The small LV's secant beat through ejection (to 0.2 s, 4x2x1), the factor in single and in
    # double precision, everything else equal. Both runs converge every step to the same rtol
    # (1e-6 of the pressure load) and vtol (1e-6 of the volume); the states differ within those:
    # the volume by at most vtol · V · a few steps' accumulation (V ~ 100 mL: 1e-4 mL allowed,
    # measured 1.4e-7 mL dense, 1.7e-7 mL MUMPS), the pressure by rtol-level (1e-4 kPa allowed,
    # measured 3e-7 kPa). The iterations may grow
    # by the float32 error the memory has to learn besides the factor's age: at most 10 % + 5
    # (measured 190 against 184 / 185).
    from solver_service.protocols import beat as beat_protocol

    made = []
    original = beat_protocol.LinearSolver

    def spy(*args, **kwargs):
        s = original(*args, **kwargs)
        made.append(s)
        return s

    monkeypatch.setattr(beat_protocol, "LinearSolver", spy)
    runs = {}
    for precision in ("double", "single"):
        doc = beat_request(
            (4, 2, 1), beats=1, dt=0.002, prerun_beats=2, state_every_ms=4.0, strategy="secant"
        )
        doc["solver"].update(linear_solver=backend, factor_precision=precision)
        runs[precision], _ = _run(doc, until=0.2)
        assert made[-1].factor_precision == precision
    a, b = runs["single"], runs["double"]
    assert a.outcome == b.outcome == "cancelled"  # stopped at 0.2 s, no failure
    print(
        f"{backend}: |dV| {np.max(np.abs(a.series['lv.v_ml'] - b.series['lv.v_ml'])):.2e} mL, "
        f"|dp| {np.max(np.abs(a.series['lv.p_kpa'] - b.series['lv.p_kpa'])):.2e} kPa, iterations "
        f"{int(np.sum(a.newton_iterations))} single / {int(np.sum(b.newton_iterations))} double"
    )
    assert a.series["t"].shape == b.series["t"].shape
    assert np.array_equal(a.series["t"], b.series["t"])
    assert np.max(np.abs(a.series["lv.v_ml"] - b.series["lv.v_ml"])) <= 1e-4
    assert np.max(np.abs(a.series["lv.p_kpa"] - b.series["lv.p_kpa"])) <= 1e-4
    na, nb = int(np.sum(a.newton_iterations)), int(np.sum(b.newton_iterations))
    assert na <= 1.1 * nb + 5
