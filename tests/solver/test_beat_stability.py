"""Why a heartbeat needs the stabilised mixed form (issue 10: the 12x6x1 LV failed in ejection).

At the failing state (t = 0.195 s) the coupled tangent was exact (central differences to
3e-10), no Lumens switch was near (Lsc ≥ 1.64 > Lsc0, Ls − Lsc ≥ 0.02 µm) and no valve moved;
the displacement tangent restricted to the discrete divergence-free space (the null space of
K_pu) had negative eigenvalues. Its most negative mode was volumetric (∫δJ² ≈ ∫|δF|²) though
∫ψ δJ = 0 for every trilinear pressure ψ, driven by the wall's hydrostatic pressure field
(4.8–30 kPa) and the stiff Lumens tangent. κ/2 (J − 1)² gives such modes κ ∫δJ² while leaving
J = 1 solutions unchanged. The element test below isolates the pressure part of the mechanism.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from shared.documents.simulation_request import BEAT_STABILISATION_KPA, SimulationRequest
from shared.templates.beam import beam
from solver_service.fem.kinematics import deformation_gradient
from solver_service.mechanics.problem import evaluate
from solver_service.simulate import build

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "solver"))
from lv_beat_fixture import HO_JAFARI, beat_request

HEX = beam(length=10.0, width=10.0, height=10.0, nx=1, ny=1, nz=1)  # one 10 mm element (mm)


def _parsed_beat_stabilisation() -> float:
    """κ a beat request gets when it does not name one (what the service and the add-on send)."""
    d = beat_request((4, 2, 1), beats=1)
    d["incompressibility"] = {"method": "mixed", "pressure": "continuous"}
    return SimulationRequest.from_dict(d).incompressibility["stabilisation"]


def test_beat_requests_default_to_the_stabilised_mixed_form():
    assert _parsed_beat_stabilisation() == BEAT_STABILISATION_KPA > 0
    d = beat_request((4, 2, 1), beats=1, stabilisation=0.0)  # an explicit value is kept
    assert SimulationRequest.from_dict(d).incompressibility["stabilisation"] == 0.0
    static = copy.deepcopy(d)
    for key in ("protocol", "beat"):
        static.pop(key)
    static["incompressibility"] = {"method": "mixed"}  # static requests stay as they were
    assert SimulationRequest.from_dict(static).incompressibility["stabilisation"] == 0.0


def _constrained_stiffness(kappa: float, gradient: float):
    """Lowest eigenpair of K_uu on null(K_pu) for the clamped element at F = I, with the
    hydrostatic pressure p = 5 kPa + gradient·z (kPa/mm) on its trilinear nodes."""
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": HEX.to_dict(),
            "materials": [{"element_set": None, "model": "holzapfel_ogden", "parameters": HO_JAFARI}],
            "incompressibility": {"method": "mixed", "pressure": "continuous", "stabilisation": kappa},
            "fibres": {"rule": "uniform", "fibre": [1, 0, 0], "sheet": [0, 1, 0]},
            # every face clamped: only the eight d123 cross-derivatives stay free, so the modes
            # are interior and rigid/boundary effects are excluded
            "constraints": [
                {"face_set": f, "components": [0, 1, 2], "labels": "face"}
                for f in ("x0", "x1", "y0", "y1", "z0", "z1")
            ],
        }
    )
    problem = build(req).problem
    dm = problem.dofmap
    vertex = np.flatnonzero(HEX.parameter_label == 0)
    z = np.zeros(HEX.n_nodes)
    z[HEX.parameter_node[vertex]] = HEX.parameters[vertex, 2]
    assert dm.n_p == HEX.n_nodes  # trilinear pressure on the element's vertices
    x = np.zeros(dm.n_dofs)
    x[dm.n_u : dm.n_u + dm.n_p] = 5.0 + gradient * z
    K = evaluate(problem, x, 1.0, True).tangent.toarray()
    free = np.flatnonzero(dm.free)
    u = free < dm.n_u
    N = sla.null_space(K[np.ix_(~u, u)])  # displacements that no trilinear pressure sees
    w, V = np.linalg.eig(N.T @ K[np.ix_(u, u)] @ N)
    i = int(np.argmin(w.real))
    mode = np.zeros(dm.n_dofs)
    mode[free[u]] = N @ V[:, i].real
    return float(w[i].real), problem, mode


def _volumetric_fraction(problem, mode) -> float:
    """∫ δJ² / ∫ |δF|² of a displacement mode at F = I (δJ = tr δF): 0 for isochoric modes."""
    E = problem.space.n_elements
    du = problem.dofmap.gather(mode)[:, :192].reshape(E, 64, 3)
    dF = deformation_gradient(problem.space.G, du) - np.eye(3)
    dV = problem.space.dV
    return float((dV * np.trace(dF, axis1=-2, axis2=-1) ** 2).sum() / (dV * (dF**2).sum(axis=(-2, -1))).sum())


def test_pressure_gradient_destabilises_volumetric_modes_only_the_stabilisation_controls():
    # Measured: lowest eigenvalue 87.1 at zero gradient, -67.9 at 10 kPa/mm without κ (a mode
    # with ∫δJ² / ∫|δF|² = O(1) although ∫ψ δJ = 0); κ 10 / 30 kPa give +57.7 / +134.8.
    stable, _, _ = _constrained_stiffness(0.0, 0.0)
    assert stable > 50.0
    lowest, problem, mode = _constrained_stiffness(0.0, 10.0)
    assert lowest < -30.0
    assert _volumetric_fraction(problem, mode) > 0.1
    kappa = _parsed_beat_stabilisation()  # 0 before the fix: the beat request default
    fixed, _, _ = _constrained_stiffness(kappa, 10.0)
    assert fixed > 50.0
    # the penalty adds κ ∫δJ² only: zero at J = 1, so it leaves the unstressed state's
    # isochoric modes alone and raises the volumetric one by O(κ)
    assert fixed - lowest == pytest.approx(kappa * 6.75, rel=0.5)
