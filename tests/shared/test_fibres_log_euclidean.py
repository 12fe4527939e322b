"""Nodal fibre frames and their log-Euclidean interpolation (shared/physiology/fibres.py;
physiology.md §1.6)."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.numerics.geometry import at_points, at_reference_points
from shared.numerics.quadrature import gauss_tensor
from shared.physiology import fibres as F
from shared.physiology import frame_interpolation as FI
from shared.templates import lv_ellipsoid


def _random_rotations(rng, n, max_angle=np.pi * 0.95):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ang = rng.uniform(0, max_angle, n)
    K = np.zeros((n, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K -= np.swapaxes(K, 1, 2)
    return FI.so3_exp(ang[:, None, None] * K), ang


def _axes(R):
    """f f^T, s s^T, n n^T: the frame as axes, shape (..., 3, 3, 3)."""
    return np.einsum("...ia,...ja->...aij", R, R)


@pytest.fixture(scope="module")
def lv():
    return F.with_template_fibres(lv_ellipsoid())


def test_exp_log_round_trip():
    rng = np.random.default_rng(1)
    R, ang = _random_rotations(rng, 500, np.pi * 0.999)
    # exact to round-off up to pi (near pi the axis comes from the symmetric part)
    assert np.abs(FI.so3_exp(FI.so3_log(R)) - R).max() < 1e-12
    W = FI.so3_log(R)
    assert np.allclose(np.linalg.norm(W, axis=(1, 2)) / np.sqrt(2), ang, atol=1e-12)
    tiny, _ = _random_rotations(rng, 50, 1e-8)  # the series branches
    assert np.abs(FI.so3_exp(FI.so3_log(tiny)) - tiny).max() < 1e-15


@pytest.mark.parametrize("axis", [None, (0.0, 0.0, 1.0)])
def test_interpolated_frames_are_orthonormal_and_reproduce_the_nodes(lv, axis):
    rng = np.random.default_rng(2)
    nodal, _ = _random_rotations(rng, lv.n_nodes, np.pi)
    for R in (nodal, lv.node_fields["fibre_frame"]):
        Rq = FI.interpolate_frames(R, lv.elements, gauss_tensor(4).points, axis)
        assert np.abs(np.einsum("eqji,eqjk->eqik", Rq, Rq) - np.eye(3)).max() < 1e-12
        assert np.linalg.det(Rq).min() > 1 - 1e-12
        at_corners = FI.interpolate_frames(R, lv.elements, FI.CORNERS, axis)
        # the nodal axes come back at each element's corners (sign variants allowed: axes)
        assert np.abs(_axes(at_corners) - _axes(R[lv.elements])).max() < 1e-12


@pytest.mark.parametrize("axis", [None, (0.0, 0.0, 1.0)])
def test_invariant_to_the_sign_of_nodal_fibres(lv, axis):
    R = lv.node_fields["fibre_frame"]
    rng = np.random.default_rng(3)
    flipped = R * FI.SIGN_VARIANTS[rng.integers(0, 4, lv.n_nodes)][:, None, :]
    xi = gauss_tensor(3).points
    # the apex fan is left out: at the apex node the helix rule's circumferential direction is
    # undefined and its stand-in frame is exactly 90 deg from its neighbours, a tie between two
    # sign variants that only the stored sign breaks (documented in shared/physiology/fibres.py)
    els = lv.elements[~np.any(np.isin(lv.elements, lv.node_sets["apex"]), axis=1)]
    a = FI.interpolate_frames(R, els, xi, axis)
    b = FI.interpolate_frames(flipped, els, xi, axis)
    assert np.abs(_axes(a) - _axes(b)).max() < 1e-12
    # random frames: no ties, every element
    nodal, _ = _random_rotations(rng, lv.n_nodes, np.pi)
    flipped = nodal * FI.SIGN_VARIANTS[rng.integers(0, 4, lv.n_nodes)][:, None, :]
    a = FI.interpolate_frames(nodal, lv.elements, xi, axis)
    b = FI.interpolate_frames(flipped, lv.elements, xi, axis)
    assert np.abs(_axes(a) - _axes(b)).max() < 1e-10  # relative rotations up to pi in axis mode


@pytest.mark.parametrize("axis", [None, (0.0, 0.0, 1.0)])
def test_interpolation_is_objective_at_the_apex_too(lv, axis):
    """Rotating the nodal frames and the alignment axis rotates the interpolated axes, in every
    element: at the apex ``axis x n`` vanishes, and the sign test used to follow the round-off
    of ~1e-17 products (12 of the 72 apex-fan elements turned by up to 90 deg under a rotation).
    Tolerance 1e-12: products of unit vectors and one exp/log, all at round-off."""
    R = lv.node_fields["fibre_frame"]
    rng = np.random.default_rng(4)
    xi = gauss_tensor(3).points
    a = FI.interpolate_frames(R, lv.elements, xi, axis)
    for Q in _random_rotations(rng, 5, np.pi)[0]:
        b = FI.interpolate_frames(
            np.einsum("ij,njk->nik", Q, R), lv.elements, xi, None if axis is None else Q @ np.asarray(axis)
        )
        assert np.abs(_axes(np.einsum("ij,eqjk->eqik", Q, a)) - _axes(b)).max() < 1e-12


def test_helix_angle_is_monotonic_across_the_wall(lv):
    R = lv.node_fields["fibre_frame"]
    t = np.linspace(0, 1, 21)
    els = np.arange(12, lv.n_elements - 12)  # away from the apex fan and the base row
    xi = np.stack([np.full(t.size, 0.5), np.full(t.size, 0.5), t], 1)
    Rq = FI.interpolate_frames(R, lv.elements[els], xi, (0, 0, 1))
    _, G = at_reference_points(lv.element_values()[els], xi)
    # the wall's own tangent plane (xi1, xi2 of the Hermite geometry), independent of the rule
    n_w = np.cross(G[..., 0], G[..., 1])
    n_w /= np.linalg.norm(n_w, axis=-1, keepdims=True)
    e_c = np.cross([0.0, 0.0, 1.0], n_w)
    e_c /= np.linalg.norm(e_c, axis=-1, keepdims=True)
    e_l = np.cross(n_w, e_c)
    f = Rq[..., 0]
    helix = np.degrees(np.arctan2(np.einsum("eki,eki->ek", f, e_l), np.einsum("eki,eki->ek", f, e_c)))
    helix = (helix + 90.0) % 180.0 - 90.0  # fibres are axes
    assert np.all(np.diff(helix, axis=1) < 0)
    # ends: the rule's +60 / -60 deg up to the difference between the nodal normal (face
    # normals) and this point's tangent plane, a fraction of a degree: 1 deg
    assert np.abs(helix[:, 0] - 60).max() < 1 and np.abs(helix[:, -1] + 60).max() < 1
    # and linear in between to 1 deg (exactly linear if the endo and epi normals were equal)
    assert np.abs(helix - (60 - 120 * t)).max() < 1


def test_nodal_rule_matches_land_helix_at_gauss_points(lv):
    from solver_service.mechanics.fibres import land_helix_frames

    q = gauss_tensor(4)
    Rq = FI.interpolate_frames(lv.node_fields["fibre_frame"], lv.elements, q.points, F.recorded_axis(lv))
    Xq, _ = at_reference_points(lv.element_values(), q.points)
    L = land_helix_frames(Xq, endo_deg=60.0, epi_deg=-60.0)
    ang = np.degrees(np.arccos(np.clip(np.abs(np.einsum("eqi,eqi->eq", Rq[..., 0], L[..., 0])), 0, 1)))
    apex = np.any(np.isin(lv.elements, lv.node_sets["apex"]), axis=1)
    # away from the apex the two rules differ only by the interpolation (frames turn 30 deg
    # per element round the LV) and the wall normal (face normals vs the ellipsoid family):
    # measured 2.54 deg max on the 12x6x1 template; on the apex fan the circumferential
    # direction is undefined at the apex node, so neither rule is meaningful there
    assert ang[~apex].max() < 3.0
    assert np.median(ang[~apex]) < 1.0


def test_atrial_rule_is_circumferential_round_the_orifice():
    doc = lv_ellipsoid()
    nodes = np.unique(doc.elements)
    R = F.atrial_frames(doc, ["base"], nodes, ["epicardium"])
    f = R[:, :, 0]
    P = doc.node_positions[nodes]
    c = doc.node_positions[doc.node_sets["base"]].mean(axis=0)
    radial = P - c
    radial[:, 2] = 0
    keep = np.linalg.norm(radial, axis=1) > 1.0  # the axis itself has no circumferential direction
    # f is horizontal and normal to the radial direction (the rim plane is z = 5, its axis z)
    assert np.abs(f[keep, 2]).max() < 1e-9 + 0.35  # tilted only by the projection into the wall
    assert np.abs(np.einsum("ki,ki->k", f[keep], radial[keep])).max() < 1e-9
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-12


def test_solver_nodal_rule_and_errors(lv):
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.mechanics.fibres import nodal_frames, nodal_frames_at

    xi = gauss_tensor(2).points
    a = nodal_frames(lv, xi)
    assert np.array_equal(a, FI.interpolate_frames(lv.node_fields["fibre_frame"], lv.elements, xi, (0, 0, 1)))
    b = nodal_frames_at(lv, [3], xi[1:2])
    assert np.abs(b[0] - a[3, 1]).max() < 1e-14
    with pytest.raises(DocumentError, match=r"fibres\.field"):
        nodal_frames(lv_ellipsoid(), xi)
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": lv.to_dict(),
            "materials": [{"element_set": "LV", "model": "neo_hookean", "parameters": {"mu": 1.0}}],
            "fibres": {"rule": "nodal", "axis": [0, 0, 2]},
            "loads": [{"type": "pressure", "face_set": "endocardium", "value": 0.1}],
            "constraints": [{"node_set": "base", "components": [0, 1, 2]}],
        }
    )
    assert req.fibres == {"rule": "nodal", "field": "fibre_frame", "axis": [0.0, 0.0, 2.0]}
    with pytest.raises(DocumentError, match=r"fibres\.rule"):
        SimulationRequest.from_dict({**req.to_dict(), "fibres": {"rule": "nodes"}})


def test_vtu_export_carries_fibres(lv, tmp_path):
    import meshio

    from solver_service.export import export_mesh, sample_volume

    p = export_mesh(lv, tmp_path / "lv.vtu", resolution=1)
    m = meshio.read(p)
    f = m.point_data["fibre"]
    assert f.shape == (m.points.shape[0], 3)
    assert np.allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-12)
    s = sample_volume(lv, 1)
    want = FI.interpolate_frames_at(lv.node_fields["fibre_frame"], lv.elements, s.element, s.xi, (0, 0, 1))
    assert np.abs(f - want[:, :, 0]).max() < 1e-6  # VTU float precision as written
    pts, _ = at_points(lv.element_values(), s.element, s.xi)
    assert np.abs(m.points - pts).max() < 1e-6
