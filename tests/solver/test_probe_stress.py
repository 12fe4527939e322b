"""Stress at probes, and the Holzapfel–Ogden law in a whole simulation.

A cube under uniaxial stretch λ along x (value of u_x prescribed on x = L, symmetry planes
x0, y0, z0, the faces y = W and z = H traction-free) deforms homogeneously, so every probe
must report the closed-form stress of the material for F = diag(λ, λ_t, λ_t): the lateral
Cauchy stress vanishes (traction-free) only if the hydrostatic pressure of the mixed form
(or the penalty term) is part of the reported stress. Closed forms:

* neo-Hookean, incompressible: σ = μ B − p I, σ_xx = μ(λ² − 1/λ) (verification-benchmarks.md §6);
* neo-Hookean by penalty κ/2 (J − 1)² with the −μ ln J correction (solver_service/fem/assembly.py):
  σ = (μ B + (κ J (J − 1) − μ) I) / J, λ_t from σ_yy = 0;
* reduced Holzapfel–Ogden, incompressible (``../shared/docs/physiology.md`` §1.3–1.4):
  σ = 2ψ1(λ² − 1/λ) + 2ψ4 λ² along f0 (table of §1.4: 0.7905 kPa at λ = 1.10), and with the
  fibres compressed (stretch across them, or compression along them) the fibre term is off
  (§1.6): σ = 2ψ1(λ² − 1/λ) (0.2707 kPa at 1.10 across fibres).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from shared.documents import document_files
from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument
from shared.templates import beam
from solver_service.simulate import run_simulation

L = 2.0  # cube edge (mm); two elements along x so there is an interior face
PROBES = {"inside": [0.7, 0.4, 0.6], "corner": [L, L, L], "origin": [0.0, 0.0, 0.0]}


def stretch(lam, material, incompressibility, fibre=(1.0, 0.0, 0.0), steps=2) -> SolutionDocument:
    mesh = beam(length=L, width=L, height=L, nx=2, ny=1, nz=1)
    sheet = [0.0, 0.0, 1.0] if abs(fibre[2]) < 0.5 else [1.0, 0.0, 0.0]
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [material],
            "incompressibility": incompressibility,
            "fibres": {"rule": "uniform", "fibre": list(fibre), "sheet": sheet},
            "constraints": [
                {"face_set": "x0", "components": [0], "labels": "face"},
                {"face_set": "y0", "components": [1], "labels": "face"},
                {"face_set": "z0", "components": [2], "labels": "face"},
                {
                    "face_set": "x1",
                    "components": [0],
                    "labels": "face",
                    "displacement": [(lam - 1) * L, 0, 0],
                },
            ],
            "load_steps": {"count": steps, "max_cuts": 4},
            "solver": {"rtol": 1e-11},
            "probes": [{"name": k, "point": v} for k, v in PROBES.items()],
        }
    )
    sol = run_simulation(req)
    assert sol.converged, sol.failure
    return sol


def check_uniaxial(sol, lam, lam_t, sigma_xx, tol):
    F = np.diag([lam, lam_t, lam_t])
    S_exact = np.diag([sigma_xx * np.linalg.det(F) / lam**2, 0.0, 0.0])
    for name in PROBES:
        E = sol.probe_strain[name][-1]
        np.testing.assert_allclose(E, 0.5 * (F.T @ F - np.eye(3)), atol=1e-9)
        sigma = sol.probe_stress[name][-1]
        np.testing.assert_allclose(sigma, np.diag([sigma_xx, 0.0, 0.0]), atol=tol, err_msg=name)
        np.testing.assert_allclose(sol.probe_pk2[name][-1], S_exact, atol=tol, err_msg=name)


def test_neo_hookean_mixed_probe_stress_is_the_closed_form():
    lam, mu = 1.1, 10.0
    sol = stretch(lam, {"model": "neo_hookean", "parameters": {"mu": mu}}, {"method": "mixed"})
    # round-off of a homogeneous solve: ~1e-9 relative in F, times stresses of ~10 kPa
    check_uniaxial(sol, lam, lam**-0.5, mu * (lam**2 - 1 / lam), tol=1e-7)
    # the stress is there at every step, not just the last: step 1 is λ = 1.05
    l1 = 1 + 0.5 * (lam - 1)
    assert sol.probe_stress["inside"][0][0, 0] == pytest.approx(mu * (l1**2 - 1 / l1), rel=1e-8)


def test_neo_hookean_penalty_probe_stress_is_the_closed_form():
    lam, mu, kappa = 1.1, 10.0, 100.0

    def lateral(t):  # σ_yy J of the penalty law with the −μ ln J correction
        J = lam * t * t
        return mu * t * t + kappa * J * (J - 1.0) - mu

    lam_t = brentq(lateral, 0.5, 1.0)
    J = lam * lam_t**2
    sigma_xx = mu * (lam**2 - lam_t**2) / J
    sol = stretch(
        lam, {"model": "neo_hookean", "parameters": {"mu": mu}}, {"method": "penalty", "bulk_modulus": kappa}
    )
    check_uniaxial(sol, lam, lam_t, sigma_xx, tol=1e-7)


def ho_uniaxial(lam, along_fibre=True, a=0.684, b=9.726, af=0.51, bf=15.779):
    """physiology.md §1.4: σ = 2ψ1(λ² − 1/λ) + 2ψ4 λ² (ψ4 = 0 unless the fibres are stretched)."""
    i1 = lam**2 + 2 / lam
    psi1 = 0.5 * a * np.exp(b * (i1 - 3))
    i4 = lam**2 if along_fibre else 1 / lam
    psi4 = af * (i4 - 1) * np.exp(bf * (i4 - 1) ** 2) if i4 > 1 else 0.0
    return 2 * psi1 * (lam**2 - 1 / lam) + (2 * psi4 * lam**2 if along_fibre else 0.0)


VENTRICLE = {"a": 0.684, "b": 9.726, "af": 0.51, "bf": 15.779}  # physiology.md §1.2
HO = {"model": "holzapfel_ogden", "parameters": VENTRICLE}


@pytest.mark.parametrize(
    "lam, fibre, table",
    [
        (1.10, (1.0, 0.0, 0.0), 0.7905),  # along f0: fibre term on
        (1.10, (0.0, 1.0, 0.0), 0.2707),  # across: fibres shortened to λ^-1/2, term off
        (0.90, (1.0, 0.0, 0.0), None),  # compression along f0: term off
    ],
)
def test_holzapfel_ogden_uniaxial_simulation(lam, fibre, table):
    sol = stretch(lam, HO, {"method": "mixed"}, fibre=fibre, steps=3)
    along = fibre[0] == 1.0
    sigma = ho_uniaxial(lam, along_fibre=along)
    if table is not None:
        assert sigma == pytest.approx(table, abs=5e-5)  # the closed form is the document's table
    check_uniaxial(sol, lam, lam**-0.5, sigma, tol=1e-8)
    if not along or lam < 1:
        # fibre term off: the same state as the isotropic part alone (af = 0)
        iso = stretch(
            lam,
            {"model": "holzapfel_ogden", "parameters": {**VENTRICLE, "af": 0.0}},
            {"method": "mixed"},
            fibre,
            3,
        )
        np.testing.assert_allclose(sol.probe_stress["inside"], iso.probe_stress["inside"], atol=1e-9)
        # the same equations, but not the same iterates: auto = Newton-Krylov, and the first
        # tangent (at I4 = 1, the switch) differs, so the preconditioners differ; both states are
        # converged to rtol 1e-11 and agree to ~1e-9 mm (the probe stresses above, to 1e-9 kPa,
        # are what catches a fibre term wrongly on: its stress would be ~0.05 kPa here)
        np.testing.assert_allclose(sol.parameters, iso.parameters, atol=5e-9)
    else:
        # and on in tension: the fibre part is most of the stress at λ = 1.1 (0.79 vs 0.27 kPa)
        assert sigma > 2.5 * ho_uniaxial(lam, along_fibre=False)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_probe_stress_round_trip(tmp_path, suffix):
    sol = stretch(1.05, {"model": "neo_hookean", "parameters": {"mu": 10.0}}, {"method": "mixed"}, steps=1)
    back = SolutionDocument.from_dict(
        document_files.load(document_files.save(sol.to_dict(), tmp_path / f"s{suffix}"))
    )
    for name in PROBES:
        np.testing.assert_array_equal(back.probe_stress[name], sol.probe_stress[name])
        np.testing.assert_array_equal(back.probe_pk2[name], sol.probe_pk2[name])
