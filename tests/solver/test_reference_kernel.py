"""The numpy reference kernel (fem/assembly.py) against hand-derived homogeneous states.

The compiled kernels are pinned to this reference (test_compiled_kernels.py), so the
reference needs checks of its own. For an affine displacement u = (F − I) X (exactly
representable: the element map is linear, so every nodal parameter, derivative or value, is
mapped by F − I) the first Piola–Kirchhoff stress P = F S is uniform, and for any affine
virtual field v = W X the discrete weak form gives exactly

    R_u · v = Σ_q dV P : W = V P : W,         R_p · 1 = −Σ_q dV (J − 1) = −V (J − 1)

with V = Σ_q dV (the pressure basis sums to one), and for the tangent, with δu = W₂ X,

    v · K_uu δu = V dP[W₂] : W,   dP[W₂] = W₂ S + F dS[W₂],   v · K_up 1 = −V J F⁻ᵀ : W.

P and dP are written out here from the energies (neo-Hookean S = μ I; Mooney–Rivlin
S = 2c1 I + 2c2 (I1 I − C); the mixed term −p J C⁻¹; the penalty (κ J (J − 1) − s0) C⁻¹),
not taken from the solver. The mesh is the curved LV template with its collapsed apex, so
the basis gradients G are those of a genuinely curved element map. All of this is
round-off exact: tolerance 1e-10 relative to the largest term.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.simulation_request import SimulationRequest
from shared.templates import lv_ellipsoid
from solver_service.mechanics.problem import evaluate
from solver_service.simulate import build

MU, C1, C2, KAPPA = 3.0, 1.5, 0.7, 40.0
F0 = np.array([[1.06, 0.04, -0.03], [0.02, 0.97, 0.05], [-0.01, 0.03, 1.02]])
W1 = np.array([[0.3, -0.2, 0.1], [0.5, 0.2, -0.4], [0.1, 0.6, -0.3]])
W2 = np.array([[-0.1, 0.4, 0.2], [0.3, -0.5, 0.1], [0.2, 0.1, 0.4]])
TOL = 1e-10


def _problem(material: dict, incompressibility: dict):
    mesh = lv_ellipsoid(circumferential=4, longitudinal=2, transmural=1)
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"element_set": None, **material}],
            "incompressibility": incompressibility,
            "quadrature": {"order": 3},
        }
    )
    pr = build(req).problem
    pr.kernel = "reference"
    return mesh, pr


def _affine(mesh, pr, A: np.ndarray) -> np.ndarray:
    """Global dofs (n_u,) of the affine field u = A X."""
    return (mesh.parameters @ A.T).reshape(-1)[: pr.dofmap.n_u]


def _S_closed(model: str, C: np.ndarray) -> np.ndarray:
    if model == "neo_hookean":
        return MU * np.eye(3)
    return 2 * C1 * np.eye(3) + 2 * C2 * (np.trace(C) * np.eye(3) - C)


def _dS_closed(model: str, F: np.ndarray, dF: np.ndarray) -> np.ndarray:
    """Directional derivative of the material S along dF (dC = dFᵀF + FᵀdF)."""
    if model == "neo_hookean":
        return np.zeros((3, 3))
    dC = dF.T @ F + F.T @ dF
    return 2 * C2 * (np.trace(dC) * np.eye(3) - dC)


CASES = [
    ("neo_hookean", {"mu": MU}, {"method": "mixed", "pressure": "continuous"}),
    ("mooney_rivlin", {"c1": C1, "c2": C2}, {"method": "mixed", "pressure": "discontinuous"}),
    ("neo_hookean", {"mu": MU}, {"method": "penalty", "bulk_modulus": KAPPA}),
    (
        "mooney_rivlin",
        {"c1": C1, "c2": C2},
        {"method": "mixed", "pressure": "continuous", "stabilisation": KAPPA},
    ),
]


@pytest.mark.parametrize(("model", "params", "inc"), CASES, ids=lambda c: str(c))
def test_reference_kernel_on_a_homogeneous_state(model, params, inc):
    mesh, pr = _problem({"model": model, "parameters": params}, inc)
    dm = pr.dofmap
    assert np.all(dm.free)  # no constraints: every dof is in the reduced tangent
    p0 = 0.8  # kPa, uniform pressure field (mixed only)
    x = np.zeros(pr.n_dofs)
    x[: dm.n_u] = _affine(mesh, pr, F0 - np.eye(3))
    mixed = inc["method"] == "mixed"
    if mixed:
        x[dm.n_u :] = p0
    ev = evaluate(pr, x, 1.0)
    V = float(pr.space.dV.sum())
    F, J = F0, np.linalg.det(F0)
    C = F.T @ F
    Ci, FiT = np.linalg.inv(C), np.linalg.inv(F).T
    S = _S_closed(model, C)
    if mixed:
        kst = inc.get("stabilisation", 0.0)
        hyd = -p0 * J + kst * (J - 1)  # multiplier plus the stabilisation κ (J − 1 − ln J): J U' = κ (J − 1)
    else:
        s0 = _S_closed(model, np.eye(3))[0, 0]  # reference pressure cancelled by −s0 ln J
        hyd = KAPPA * J * (J - 1) - s0
    S = S + hyd * Ci
    P = F @ S
    v1 = _affine(mesh, pr, W1)
    scale = V * np.abs(P).max()
    assert ev.residual[: dm.n_u] @ v1 == pytest.approx(V * np.sum(P * W1), abs=TOL * scale)
    if mixed:
        assert ev.residual[dm.n_u :].sum() == pytest.approx(-V * (J - 1), abs=TOL * V)
    # tangent along affine directions: d/dε of R(F + ε W2) · v1
    dJ = J * np.trace(np.linalg.inv(F) @ W2)
    dCi = -Ci @ (W2.T @ F + F.T @ W2) @ Ci
    if mixed:
        dhyd = -p0 * dJ + kst * dJ
    else:
        dhyd = KAPPA * (2 * J - 1) * dJ
    dS = _dS_closed(model, F, W2) + dhyd * Ci + hyd * dCi
    dP = W2 @ S + F @ dS
    K = ev.tangent
    v2 = _affine(mesh, pr, W2)
    Kuu = K[: dm.n_u, : dm.n_u]
    assert v1 @ (Kuu @ v2) == pytest.approx(V * np.sum(dP * W1), abs=TOL * V * np.abs(dP).max() * 10)
    if mixed:
        ones = np.ones(dm.n_p)
        Kup = K[: dm.n_u, dm.n_u :]
        assert v1 @ (Kup @ ones) == pytest.approx(-V * J * np.sum(FiT * W1), abs=TOL * V * 10)
        # symmetric saddle point: K_pu = K_upᵀ
        assert abs(K[dm.n_u :, : dm.n_u] - Kup.T).max() <= 1e-14 * abs(Kup).max()


def test_reference_tangent_is_the_derivative_of_its_residual():
    """Central differences along a random (non-affine) direction from a random state:
    h = 1e-6 gives truncation ~h² and round-off ~1e-16/h of the residual scale."""
    mesh, pr = _problem({"model": "mooney_rivlin", "parameters": {"c1": C1, "c2": C2}}, CASES[1][2])
    rng = np.random.default_rng(5)
    x = np.zeros(pr.n_dofs)
    x[: pr.dofmap.n_u] = _affine(mesh, pr, F0 - np.eye(3)) + 0.02 * rng.normal(size=pr.dofmap.n_u)
    x[pr.dofmap.n_u :] = rng.normal(size=pr.dofmap.n_p)
    d = rng.normal(size=pr.n_dofs)
    K = evaluate(pr, x, 1.0).tangent
    h = 1e-6
    fd = (
        evaluate(pr, x + h * d, 1.0, with_tangent=False).residual
        - evaluate(pr, x - h * d, 1.0, with_tangent=False).residual
    ) / (2 * h)
    Kd = K @ d
    assert np.abs(Kd - fd).max() <= 1e-6 * np.abs(Kd).max()


def test_volume_chunk_direct_call_without_volumetric_term_and_with_fibres():
    """The kernel called as the compiled kernels' tests call it: default ``with_tangent``
    (True), no volumetric term (``("none", None)``) and a fibre frame (Holzapfel–Ogden with
    the fibre along a generic direction, stretched: I4 > 1). R_u · v = V P : W with the
    closed-form P = F S, S = a e^{b(I1−3)} I + 2 af (I4 − 1) e^{bf (I4−1)²} f⊗f
    (physiology.md §1.3)."""
    from solver_service.fem.assembly import volume_chunk
    from solver_service.mechanics.materials import HolzapfelOgden

    _mesh, pr = _problem(
        {"model": "neo_hookean", "parameters": {"mu": MU}}, {"method": "penalty", "bulk_modulus": 1.0}
    )
    sp_ = pr.space
    A = F0 - np.eye(3)
    ue = sp_.X @ A.T  # element values of u = A X (the map is linear)
    f = np.array([0.6, 0.0, 0.8])
    s = np.array([0.0, 1.0, 0.0])
    frame = np.stack([f, s, np.cross(f, s)], axis=1)
    E, q = sp_.dV.shape
    frames = np.broadcast_to(frame, (E, q, 3, 3)).copy()
    ho = HolzapfelOgden(0.684, 9.726, 0.51, 15.779)
    out = volume_chunk(sp_.G, sp_.dV, sp_.psi, ue, None, ho, frames, None, ("none", None), 0.0)
    assert out.K is not None and out.K.shape == (E, 192, 192)
    C = F0.T @ F0
    i1, i4 = np.trace(C), f @ C @ f
    assert i4 > 1
    S = 0.684 * np.exp(9.726 * (i1 - 3)) * np.eye(3)
    S += 2 * 0.51 * (i4 - 1) * np.exp(15.779 * (i4 - 1) ** 2) * np.outer(f, f)
    P = F0 @ S
    ve = sp_.X @ W1.T
    V = float(sp_.dV.sum())
    assert np.einsum("ea,ea->", out.R, ve.reshape(E, 192)) == pytest.approx(V * np.sum(P * W1), rel=TOL)
    assert out.R.shape == (E, 192)  # no pressure rows without a mixed form
