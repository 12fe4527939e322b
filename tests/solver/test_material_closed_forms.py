"""Every material law against stresses derived by hand for homogeneous deformations.

test_materials.py checks each law's stress against its own energy, so a coefficient that
is wrong in both (e.g. b_t and b_fs swapped in the Guccione sheet–normal term) passes
there. Here the expected values are written out from the energies of
``../shared/docs/physiology.md`` §1.2–§1.4 (Holzapfel–Ogden) and
``../shared/docs/verification-benchmarks.md`` §1 (Guccione) — closed forms in this file,
never a call into the material — for uniaxial stretch along f, s and n, equibiaxial
stretch and simple shear in every ordered pair of the (f, s, n) frame. Deformations are
given in the local frame and rotated into a random global frame, so the frame handling is
checked too. Everything is evaluated in double precision from the same few exponentials,
so agreement to 1e-12 relative is round-off, and any wrong coefficient, factor or index
is off by O(1e-2) or more.

Cauchy stresses use incompressibility (J = 1): σ = F S Fᵀ − p I, where p only enters the
diagonal; off-diagonal components and normal-stress differences are p-free.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver_service.mechanics.materials import Guccione, HolzapfelOgden, MooneyRivlin, NeoHookean

RTOL = 1e-12  # round-off of a few exp() and products (see the module docstring)
MU = 3.0
C1, C2 = 3.0, 2.0
# Land 2015 P1 (verification-benchmarks.md §1): b_t != b_fs, so the sheet–normal coefficient matters
GUC = {"C": 2.0, "bf": 8.0, "bt": 2.0, "bfs": 4.0}
HO = {"a": 0.684, "b": 9.726, "af": 0.51, "bf": 15.779}  # physiology.md §1.2 ventricles


def _rotation(seed: int) -> np.ndarray:
    R, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return R if np.linalg.det(R) > 0 else -R


def uniaxial(axis: int, lam: float) -> np.ndarray:
    d = np.full(3, lam**-0.5)
    d[axis] = lam
    return np.diag(d)


def equibiaxial(normal: int, lam: float) -> np.ndarray:
    d = np.full(3, lam)
    d[normal] = lam**-2
    return np.diag(d)


def shear(i: int, j: int, gamma: float) -> np.ndarray:
    """F = I + γ e_i ⊗ e_j (x_i += γ X_j)."""
    F = np.eye(3)
    F[i, j] = gamma
    return F


DEFORMATIONS = (
    [("uniaxial", a, 1.15) for a in range(3)]
    + [("uniaxial", a, 0.9) for a in range(3)]
    + [("equibiaxial", n, 1.1) for n in range(3)]
    + [("shear", (i, j), 0.3) for i in range(3) for j in range(3) if i != j]
)


def deformation(kind, arg, value) -> np.ndarray:
    if kind == "uniaxial":
        return uniaxial(arg, value)
    if kind == "equibiaxial":
        return equibiaxial(arg, value)
    return shear(*arg, value)


# ---------------------------------------------------------------- hand-derived S (local frame)
def S_neo_hookean(C: np.ndarray) -> np.ndarray:
    """W = μ/2 (I1 − 3): ∂I1/∂C = I, so S = 2 ∂W/∂C = μ I."""
    return MU * np.eye(3)


def S_mooney_rivlin(C: np.ndarray) -> np.ndarray:
    """W = c1 (I1 − 3) + c2 (I2 − 3), I2 = ½(I1² − tr C²): ∂I2/∂C = I1 I − C."""
    return 2 * C1 * np.eye(3) + 2 * C2 * (np.trace(C) * np.eye(3) - C)


def S_guccione(C: np.ndarray) -> np.ndarray:
    """W = C/2 (e^Q − 1), Q = bf E11² + bt (E22² + E33² + 2 E23²) + bfs (2 E12² + 2 E13²),
    indices 1, 2, 3 = f, s, n; S_ij = ∂W/∂E_ij = C/2 e^Q ∂Q/∂E_ij, counting E_ij and E_ji
    separately (2 E23² = E23² + E32²)."""
    E = 0.5 * (C - np.eye(3))
    c, bf, bt, bfs = GUC["C"], GUC["bf"], GUC["bt"], GUC["bfs"]
    Q = bf * E[0, 0] ** 2 + bt * (E[1, 1] ** 2 + E[2, 2] ** 2 + 2 * E[1, 2] ** 2)
    Q += bfs * (2 * E[0, 1] ** 2 + 2 * E[0, 2] ** 2)
    k = c * np.exp(Q)
    return k * np.array(
        [
            [bf * E[0, 0], bfs * E[0, 1], bfs * E[0, 2]],
            [bfs * E[1, 0], bt * E[1, 1], bt * E[1, 2]],
            [bfs * E[2, 0], bt * E[2, 1], bt * E[2, 2]],
        ]
    )


def S_holzapfel_ogden(C: np.ndarray) -> np.ndarray:
    """physiology.md §1.3: S = a e^{b(I1−3)} I + 2 af (I4 − 1) e^{bf (I4−1)²} H(I4 − 1) f⊗f, f = e1."""
    i1, i4 = np.trace(C), C[0, 0]
    S = HO["a"] * np.exp(HO["b"] * (i1 - 3)) * np.eye(3)
    if i4 > 1:
        S[0, 0] += 2 * HO["af"] * (i4 - 1) * np.exp(HO["bf"] * (i4 - 1) ** 2)
    return S


LAWS = {
    "neo_hookean": (NeoHookean(MU), S_neo_hookean),
    "mooney_rivlin": (MooneyRivlin(C1, C2), S_mooney_rivlin),
    "guccione": (Guccione(**GUC), S_guccione),
    "holzapfel_ogden": (HolzapfelOgden(**HO), S_holzapfel_ogden),
}


def material_S_local(material, F_local: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The material's S for F_local rotated into the frame R (columns f, s, n), back in local axes."""
    C_global = R @ (F_local.T @ F_local) @ R.T
    S, _ = material.stress_tangent(C_global[None], R[None])
    return R.T @ S[0] @ R


@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize("case", DEFORMATIONS, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}")
def test_second_piola_kirchhoff_matches_hand_derivation(law, case):
    material, hand = LAWS[law]
    F = deformation(*case)
    for seed in (0, 1):
        S = material_S_local(material, F, _rotation(seed))
        S_ref = hand(F.T @ F)
        assert np.abs(S - S_ref).max() <= RTOL * max(1.0, np.abs(S_ref).max())


# ----------------------------------------------- scalar Cauchy closed forms (p eliminated)
def cauchy_tilde(material, F: np.ndarray) -> np.ndarray:
    """F S Fᵀ (J = 1), local axes: the Cauchy stress up to the hydrostatic −p I."""
    return F @ material_S_local(material, F, _rotation(3)) @ F.T


@pytest.mark.parametrize("lam", [0.9, 1.1, 1.2])
def test_isotropic_uniaxial_and_shear(lam):
    """Traction-free lateral faces: σ = σ̃11 − σ̃22. Textbook forms: neo-Hookean
    σ = μ(λ² − 1/λ), σ12 = μγ, N1 = μγ²; Mooney–Rivlin σ = 2(λ² − 1/λ)(c1 + c2/λ),
    σ12 = 2(c1 + c2)γ, equibiaxial σ11 − σ33 = 2(λ² − λ⁻⁴)(c1 + c2 λ²)."""
    nh, mr = LAWS["neo_hookean"][0], LAWS["mooney_rivlin"][0]
    s = cauchy_tilde(nh, uniaxial(0, lam))
    assert s[0, 0] - s[1, 1] == pytest.approx(MU * (lam**2 - 1 / lam), rel=RTOL, abs=RTOL)
    s = cauchy_tilde(mr, uniaxial(0, lam))
    assert s[0, 0] - s[1, 1] == pytest.approx(2 * (lam**2 - 1 / lam) * (C1 + C2 / lam), rel=RTOL)
    s = cauchy_tilde(mr, equibiaxial(2, lam))
    assert s[0, 0] - s[2, 2] == pytest.approx(2 * (lam**2 - lam**-4) * (C1 + C2 * lam**2), rel=RTOL)
    g = lam - 1.0
    s = cauchy_tilde(nh, shear(0, 1, g))
    assert s[0, 1] == pytest.approx(MU * g, rel=RTOL) and s[0, 0] - s[1, 1] == pytest.approx(
        MU * g * g, rel=RTOL
    )
    s = cauchy_tilde(mr, shear(0, 1, g))
    assert s[0, 1] == pytest.approx(2 * (C1 + C2) * g, rel=RTOL)


@pytest.mark.parametrize("gamma", [0.1, 0.3])
def test_guccione_simple_shear_in_every_plane(gamma):
    """F = I + γ e_i⊗e_j gives E_ij = γ/2, E_jj = γ²/2, so σ_ij = S_ij + γ S_jj =
    C e^Q (B_ij γ/2 + B_jj γ³/2) with Q = B_jj γ⁴/4 + B_ij γ²/2 (B from the Guccione Q).
    The s–n plane has B_sn = b_t (not b_fs): σ_sn = (C b_t / 2) γ (1 + γ²) e^{b_t(γ⁴/4 + γ²/2)}."""
    c, bf, bt, bfs = GUC["C"], GUC["bf"], GUC["bt"], GUC["bfs"]
    B_diag = {0: bf, 1: bt, 2: bt}
    B_off = {(0, 1): bfs, (0, 2): bfs, (1, 2): bt}
    gu = LAWS["guccione"][0]
    for i in range(3):
        for j in range(3):
            if i == j:
                continue
            bij, bjj = B_off[tuple(sorted((i, j)))], B_diag[j]
            Q = bjj * gamma**4 / 4 + bij * gamma**2 / 2
            expected = c * np.exp(Q) * (bij * gamma / 2 + bjj * gamma**3 / 2)
            assert cauchy_tilde(gu, shear(i, j, gamma))[i, j] == pytest.approx(expected, rel=RTOL)
    # the sheet–normal term on its own, with b_t written out (a b_t <-> b_fs swap moves it by 2x)
    s = cauchy_tilde(gu, shear(1, 2, gamma))[1, 2]
    assert s == pytest.approx(
        0.5 * c * bt * gamma * (1 + gamma**2) * np.exp(bt * (gamma**4 / 4 + gamma**2 / 2)), rel=RTOL
    )


@pytest.mark.parametrize("lam", [0.9, 1.1])
def test_guccione_uniaxial_along_each_axis(lam):
    """Uniaxial along axis a (lateral faces free): E_aa = (λ² − 1)/2, lateral E = (1/λ − 1)/2,
    σ = C e^Q (B_aa λ² E_aa − B_ll E_ll / λ), Q = B_aa E_aa² + Σ_lateral B E², where the lateral
    pair is (s, n) for a = f (both b_t) and (f, n) or (f, s) otherwise."""
    c, bf, bt = GUC["C"], GUC["bf"], GUC["bt"]
    gu = LAWS["guccione"][0]
    Ea, El = (lam**2 - 1) / 2, (1 / lam - 1) / 2
    B = {0: bf, 1: bt, 2: bt}
    for a in range(3):
        lat = [k for k in range(3) if k != a]
        Q = B[a] * Ea**2 + sum(B[k] * El**2 for k in lat)
        s = cauchy_tilde(gu, uniaxial(a, lam))
        for k in lat:  # traction-free face k fixes p = σ̃_kk
            expected = c * np.exp(Q) * (B[a] * lam**2 * Ea - B[k] * El / lam)
            assert s[a, a] - s[k, k] == pytest.approx(expected, rel=RTOL)


@pytest.mark.parametrize(
    ("lam", "along", "across", "equi"),
    [
        (1.05, 0.2462, 0.1102, 0.3866),
        (1.10, 0.7905, 0.2707, 1.5015),
        (1.15, 2.8094, 0.5642, 6.4729),
        (1.20, 14.8831, 1.1710, 35.9168),
    ],
)
def test_holzapfel_ogden_reference_table(lam, along, across, equi):
    """physiology.md §1.4 table (ventricular parameters, Cauchy, traction-free lateral faces) and
    its formulas: along f σ = 2ψ1(λ² − 1/λ) + 2ψ4 λ²; across (fibres slack) σ = 2ψ1(λ² − 1/λ);
    equibiaxial in (f, s) σ_ff = 2ψ1(λ² − λ⁻⁴) + 2ψ4 λ², ψ1 = a/2 e^{b(I1−3)}, ψ4 = af (I4 − 1) e^{bf(I4−1)²}.
    The table has 4 decimals (tolerance 5e-5); the formulas hold to round-off."""
    ho = LAWS["holzapfel_ogden"][0]
    a, b, af, bf = HO["a"], HO["b"], HO["af"], HO["bf"]

    def psi1(i1):
        return a / 2 * np.exp(b * (i1 - 3))

    def psi4(i4):
        return af * (i4 - 1) * np.exp(bf * (i4 - 1) ** 2) if i4 > 1 else 0.0

    s = cauchy_tilde(ho, uniaxial(0, lam))
    f_along = 2 * psi1(lam**2 + 2 / lam) * (lam**2 - 1 / lam) + 2 * psi4(lam**2) * lam**2
    assert s[0, 0] - s[1, 1] == pytest.approx(f_along, rel=RTOL)
    assert f_along == pytest.approx(along, abs=5e-5)
    s = cauchy_tilde(ho, uniaxial(1, lam))  # stretch along s: the fibres shorten (slack)
    f_across = 2 * psi1(lam**2 + 2 / lam) * (lam**2 - 1 / lam)
    assert s[1, 1] - s[0, 0] == pytest.approx(f_across, rel=RTOL)
    assert s[1, 1] - s[2, 2] == pytest.approx(f_across, rel=RTOL)
    assert f_across == pytest.approx(across, abs=5e-5)
    s = cauchy_tilde(ho, equibiaxial(2, lam))
    f_equi = 2 * psi1(2 * lam**2 + lam**-4) * (lam**2 - lam**-4) + 2 * psi4(lam**2) * lam**2
    assert s[0, 0] - s[2, 2] == pytest.approx(f_equi, rel=RTOL)
    assert f_equi == pytest.approx(equi, abs=5e-5)


@pytest.mark.parametrize("gamma", [0.1, 0.3])
def test_holzapfel_ogden_shear_stretches_fibres_only_one_way(gamma):
    """F = I + γ e_s⊗e_f moves the fibre (I4 = 1 + γ²): σ_sf = 2ψ1 γ + 2ψ4 γ. F = I + γ e_f⊗e_s
    leaves f unstretched (I4 = 1): σ_fs = 2ψ1 γ. I1 = 3 + γ² in both."""
    ho = LAWS["holzapfel_ogden"][0]
    a, b, af, bf = HO["a"], HO["b"], HO["af"], HO["bf"]
    two_psi1 = a * np.exp(b * gamma**2)
    two_psi4 = 2 * af * gamma**2 * np.exp(bf * gamma**4)
    assert cauchy_tilde(ho, shear(1, 0, gamma))[1, 0] == pytest.approx(
        (two_psi1 + two_psi4) * gamma, rel=RTOL
    )
    assert cauchy_tilde(ho, shear(0, 1, gamma))[0, 1] == pytest.approx(two_psi1 * gamma, rel=RTOL)
    assert cauchy_tilde(ho, shear(2, 0, gamma))[2, 0] == pytest.approx(
        (two_psi1 + two_psi4) * gamma, rel=RTOL
    )


# ------------------------------------------------- energies, batching, immutability (pins
# found by the mutation pass, benchmarks/mutation_pass.py)
def W_closed(law: str, C: np.ndarray) -> float:
    """The strain energies as written in physiology.md §1.2 / verification-benchmarks.md §1."""
    i1 = np.trace(C)
    if law == "neo_hookean":
        return MU / 2 * (i1 - 3)
    if law == "mooney_rivlin":
        i2 = 0.5 * (i1**2 - np.trace(C @ C))
        return C1 * (i1 - 3) + C2 * (i2 - 3)
    if law == "guccione":
        E = 0.5 * (C - np.eye(3))
        Q = GUC["bf"] * E[0, 0] ** 2 + GUC["bt"] * (E[1, 1] ** 2 + E[2, 2] ** 2 + 2 * E[1, 2] ** 2)
        Q += GUC["bfs"] * (2 * E[0, 1] ** 2 + 2 * E[0, 2] ** 2)
        return GUC["C"] / 2 * (np.exp(Q) - 1)
    i4 = C[0, 0]
    w = HO["a"] / (2 * HO["b"]) * (np.exp(HO["b"] * (i1 - 3)) - 1)
    if i4 > 1:
        w += HO["af"] / (2 * HO["bf"]) * (np.exp(HO["bf"] * (i4 - 1) ** 2) - 1)
    return w


@pytest.mark.parametrize("law", list(LAWS))
def test_energy_matches_closed_form_and_vanishes_at_rest(law):
    material = LAWS[law][0]
    R = _rotation(4)
    assert material.energy(np.eye(3)[None], R[None])[0] == pytest.approx(0.0, abs=1e-15)
    for case in DEFORMATIONS:
        F = deformation(*case)
        C_local = F.T @ F
        w = material.energy((R @ C_local @ R.T)[None], R[None])[0]
        assert w == pytest.approx(W_closed(law, C_local), rel=RTOL, abs=1e-15)


@pytest.mark.parametrize("law", list(LAWS))
def test_stacked_points_give_per_point_results(law):
    """(n, 3, 3) in, (n, 3, 3) S and (n, 6, 6) D out, each row the single-point answer, for
    n = 5 (not 1 or 3, so a wrong axis cannot pass by coincidence)."""
    material = LAWS[law][0]
    Fs = [deformation(*c) for c in DEFORMATIONS[:5]]
    Rs = [_rotation(s) for s in range(5)]
    C = np.array([R @ F.T @ F @ R.T for F, R in zip(Fs, Rs, strict=True)])
    S, D = material.stress_tangent(C, np.array(Rs))
    W = material.energy(C, np.array(Rs))
    assert S.shape == (5, 3, 3) and D.shape == (5, 6, 6) and W.shape == (5,)
    for k in range(5):
        S1, D1 = material.stress_tangent(C[k : k + 1], Rs[k][None])
        np.testing.assert_allclose(S[k], S1[0], rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(D[k], D1[0], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("law", list(LAWS))
def test_materials_are_frozen(law):
    """House style: parameters are small frozen dataclasses (a shared instance cannot drift)."""
    import dataclasses

    material = LAWS[law][0]
    field = dataclasses.fields(material)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(material, field, 1.0)


@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize("case", DEFORMATIONS[::3], ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}")
def test_tangent_is_the_derivative_of_the_hand_stress(law, case):
    """D (Voigt, engineering shear: PAIRS order of solver_service/fem/voigt.py) against central
    differences of the hand-derived S above, not of the material's own S: h = 1e-6 leaves
    truncation ~h² S''' and round-off ~1e-16 S/h, so 1e-7 of the largest entry is a real bar.
    D must also be finite (an inf entry would make a relative comparison vacuous)."""
    from solver_service.mechanics.voigt import PAIRS

    material, hand = LAWS[law]
    R = _rotation(6)
    F = deformation(*case)
    if law == "holzapfel_ogden" and abs((F.T @ F)[0, 0] - 1.0) < 1e-6:
        pytest.skip("I4 = 1 is the fibre switch: S is not differentiable there (physiology.md §1.6)")
    C = R @ F.T @ F @ R.T

    def S_hand_global(Cg):
        return R @ hand(R.T @ Cg @ R) @ R.T

    _, D = material.stress_tangent(C[None], R[None])
    assert np.all(np.isfinite(D))
    h = 1e-6
    D_fd = np.zeros((6, 6))
    for b, (k, m) in enumerate(PAIRS):
        dE = np.zeros((3, 3))
        dE[k, m] = dE[m, k] = h if k == m else h / 2  # engineering shear strain h
        dS = (S_hand_global(C + 2 * dE) - S_hand_global(C - 2 * dE)) / (2 * h)
        D_fd[:, b] = [dS[i, j] for i, j in PAIRS]
    assert np.abs(D[0] - D_fd).max() <= 1e-7 * max(1.0, np.abs(D_fd).max())


def test_guccione_isotropy_flag_and_frame_requirement():
    """b_f = b_t = b_fs is isotropic (no frame needed, S = C e^Q b E with Q = b E:E); any
    unequal pair is anisotropic and refuses to run without a frame."""
    assert Guccione(2.0, 5.0, 5.0, 5.0).isotropic
    for bf, bt, bfs in ((8.0, 8.0, 4.0), (8.0, 2.0, 2.0), (2.0, 2.0, 4.0), (8.0, 2.0, 4.0)):
        assert not Guccione(2.0, bf, bt, bfs).isotropic
    iso = Guccione(2.0, 5.0, 5.0, 5.0)
    F = shear(0, 1, 0.2) @ uniaxial(2, 1.1)
    C = F.T @ F
    E = 0.5 * (C - np.eye(3))
    Q = 5.0 * np.sum(E * E)
    S, _ = iso.stress_tangent(C[None], None)
    np.testing.assert_allclose(S[0], 2.0 * np.exp(Q) * 5.0 * E, rtol=RTOL, atol=1e-14)
    assert iso.energy(C[None])[0] == pytest.approx(1.0 * (np.exp(Q) - 1), rel=RTOL)
    with pytest.raises(ValueError, match=r"^an anisotropic Guccione material needs a fibre frame$"):
        Guccione(**GUC).stress_tangent(C[None], None)


def test_exponential_guards_clip_at_200():
    """physiology.md §1.6 'exponential overflow': the exponents are clipped at 200 so a wild
    Newton iterate gives a huge finite energy (the line search rejects it), W = C/2 (e^200 − 1)
    for Guccione and a/(2b)(e^200 − 1) for the isotropic HO term."""
    C = np.diag([40.0, 40.0, 40.0])  # E = 19.5 I: Q far above 200, b (I1 − 3) = 1138
    w = Guccione(**GUC).energy(C[None], np.eye(3)[None])[0]
    assert w == pytest.approx(GUC["C"] / 2 * (np.exp(200.0) - 1), rel=1e-12)
    ho = HolzapfelOgden(HO["a"], HO["b"], 0.0, HO["bf"])
    assert ho.energy(C[None], np.eye(3)[None])[0] == pytest.approx(
        HO["a"] / (2 * HO["b"]) * np.expm1(200.0), rel=1e-12
    )


def test_holzapfel_ogden_needs_a_frame():
    C = np.eye(3)[None]
    with pytest.raises(ValueError, match=r"^the Holzapfel–Ogden material needs a fibre frame$"):
        HolzapfelOgden(**HO).stress_tangent(C, None)
    with pytest.raises(ValueError, match=r"^the Holzapfel–Ogden material needs a fibre frame$"):
        HolzapfelOgden(**HO).energy(C, None)


def test_holzapfel_ogden_fibre_switch_is_off_at_i4_equal_one():
    """H(I4 − 1) with H(0) = 0 (physiology.md §1.2, §1.6 "fibre switch"): at I4 = 1 exactly —
    the reference state, where every Newton solve starts — neither the stress nor the tangent
    has a fibre part: D = 4 ψ11 1⊗1 = 2 a b e^{b(I1−3)} 1⊗1 with ψ11 = a b/2 e^{b(I1−3)}."""
    ho = LAWS["holzapfel_ogden"][0]
    R = np.eye(3)  # unrotated, so that I4 = C_ff is exactly 1 (a rotation leaves 1 ± eps)
    for F in (np.eye(3), shear(0, 1, 0.2)):  # both keep the fibre length: I4 = 1
        C = F.T @ F
        assert C[0, 0] == 1.0
        _, D = ho.stress_tangent(C[None], R[None])
        i1 = np.trace(C)
        one = np.array([1.0, 1, 1, 0, 0, 0])
        expected = 2 * HO["a"] * HO["b"] * np.exp(HO["b"] * (i1 - 3)) * np.outer(one, one)
        np.testing.assert_allclose(D[0], expected, rtol=RTOL, atol=1e-14)
