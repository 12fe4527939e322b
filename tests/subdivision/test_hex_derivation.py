"""Derived tricubic hex meshes: C0 (T9), affine patch test (T16), invariance (T17), Jacobians (T18),
round trip (T20), and the LV template figures of issue 3."""

import json

import numpy as np
import pytest
from derivations import ellipsoid_distance, face_gap, lv, shell
from numpy.testing import assert_allclose, assert_array_equal

from shared.documents import document_files
from shared.documents.mesh_document import PARAMETER_LABELS, MeshDocument
from shared.numerics.cavity import cavity_volume
from shared.numerics.geometry import at_points
from shared.subdivision import derive, derive_hermite
from shared.subdivision.quality import surface_points
from shared.templates import control_meshes as cm
from shared.templates import template_control_mesh
from shared.templates.lv_ellipsoid import ENDO_RL, ENDO_RS, EPI_RL, EPI_RS, exact_cavity_volume, lv_ellipsoid

WALL = 3.0  # mm, LV wall thickness (10 - 7 and 20 - 17)


@pytest.mark.parametrize(
    "make",
    [
        lambda: shell(2, 2, "auto"),
        lambda: shell(2, 3, "linear"),
        lambda: lv(),
        lambda: derive_hermite(cm.cube_ball(2)),
    ],
    ids=["shell-v2", "shell3-v1", "lv", "ball"],
)
def test_t9_c0_across_shared_faces(make):
    d = make()
    P = d.control.nodes
    e = d.lines.edges
    h = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1).mean()
    assert face_gap(d) <= 1e-12 * h  # measured 0 (to rounding)


def test_t16_affine_patch_test_of_the_local_to_global_map(any_derivation):
    d = any_derivation
    rng = np.random.default_rng(16)
    A = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
    c = rng.normal(size=3)
    par = d.parameters @ A.T
    par[d.parameter_label == 0] += c
    X, Xa = d.element_values(), d.element_values(par)
    expected = X @ A.T
    nv = X.shape[1]
    slot0 = (np.arange(nv) % (8 if nv == 64 else 4)) == 0
    expected[:, slot0] += c
    scale = np.abs(X).max()
    # ordinary and extraordinary (ensemble) parameters alike: the map reproduces every linear field
    assert np.abs(Xa - expected).max() <= 1e-12 * scale


def _corner_bits(c):
    return np.array([(c >> i) & 1 for i in range(3)])


def _xi_map(ref_nodes, new_nodes):
    """Affine xi -> xi' taking the reference element's corners to the same nodes of the new element."""
    where = {int(n): k for k, n in enumerate(new_nodes)}
    t = _corner_bits(where[int(ref_nodes[0])])
    M = np.stack([_corner_bits(where[int(ref_nodes[1 << i])]) - t for i in range(3)], axis=1)
    return M, t


SYMMETRIES = [
    (p, f)
    for p in ((0, 1, 2), (1, 2, 0), (2, 0, 1), (0, 2, 1), (2, 1, 0), (1, 0, 2))
    for f in np.ndindex(2, 2, 2)
]  # the 48 symmetries of the cube (24 rotations + reflections)


def _renumber(hexes, rng):
    out = hexes.copy()
    for e in range(hexes.shape[0]):
        p, f = SYMMETRIES[rng.integers(len(SYMMETRIES))]
        for c in range(8):
            b = _corner_bits(c)
            nb = [b[p[i]] ^ f[i] for i in range(3)]
            out[e, nb[0] + 2 * nb[1] + 4 * nb[2]] = hexes[e, c]
    return out


@pytest.mark.parametrize("name", ["lv", "shell3", "ball"])
def test_t17_invariance_under_renumbering_reordering_and_rigid_motion(name):
    from dataclasses import replace

    control = {
        "lv": lambda: template_control_mesh("lv-ellipsoid", longitudinal=6),
        "shell3": lambda: cm.thick_shell(2, 3),
        "ball": lambda: cm.cube_ball(2),
    }[name]()
    rng = np.random.default_rng(17)
    ref = derive_hermite(control)
    g = np.array([0.0, 0.37, 1.0])
    xi = np.stack([a.reshape(-1) for a in np.meshgrid(g, g, g, indexing="ij")], 1)
    E = control.n_elements
    x_ref, _ = at_points(ref.element_values(), np.repeat(np.arange(E), len(xi)), np.tile(xi, (E, 1)))
    scale = np.abs(x_ref).max()

    # 1. every element's local numbering moved by one of the 48 cube symmetries (half reflect:
    #    derive re-orients those), and 2. the element order shuffled
    order = rng.permutation(E)
    moved = replace(
        control, hexes=_renumber(control.hexes, rng)[order], face_sets={}, element_sets={}, cavities={}
    )
    d = derive_hermite(moved)
    Xd = d.element_values()
    pts = []
    for e in range(E):
        e_new = int(np.flatnonzero(order == e)[0])
        M, t = _xi_map(ref.control.hexes[e], d.control.hexes[e_new])
        p, _ = at_points(Xd, np.full(len(xi), e_new), xi @ M.T + t)
        pts.append(p)
    assert np.abs(np.vstack(pts) - x_ref).max() <= 1e-12 * scale

    # 3. a rigid motion of the control mesh moves the derived geometry rigidly
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))
    shift = rng.normal(size=3) * scale
    d = derive_hermite(replace(control, nodes=control.nodes @ R.T + shift))
    x, _ = at_points(d.element_values(), np.repeat(np.arange(E), len(xi)), np.tile(xi, (E, 1)))
    assert np.abs(x - (x_ref @ R.T + shift)).max() <= 1e-12 * (scale + np.abs(shift).max())


@pytest.mark.parametrize(
    "N,layers,scheme",
    [
        (2, 2, "layered"),
        (2, 2, "linear"),
        (2, 3, "layered"),
        (2, 3, "linear"),
        (4, 3, "layered"),
        (4, 3, "linear"),
    ],
)
def test_t18_jacobian_positive_on_thick_shells(N, layers, scheme):
    _, report = derive(cm.thick_shell(N, layers), scheme=scheme)
    assert not report.inverted
    # measured min scaled Jacobian: V2 0.95 (N=2), 0.90 (N=4); V1 0.89 (2 layers), 0.94 / 0.86 (3 layers;
    # 0.38 at N=2 before the regularisation of V1 step 4, see test_regularise.py)
    assert report.min_scaled_jacobian.min() > 0.1


def test_t18_jacobian_positive_on_lv_and_ball():
    for control in (
        template_control_mesh("lv-ellipsoid"),
        template_control_mesh("lv-ellipsoid", transmural=2),
        cm.cube_ball(2),
        cm.cube_ball(3),
    ):
        _, report = derive(control)
        assert report.ok and report.min_scaled_jacobian.min() > 0.1


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_t20_round_trip_of_the_derived_mesh(tmp_path, suffix):
    doc, _ = derive(template_control_mesh("lv-ellipsoid"))
    path = document_files.save(doc.to_dict(), tmp_path / f"lv{suffix}")
    back = MeshDocument.from_dict(document_files.load(path))
    assert_array_equal(back.parameters, doc.parameters)  # JSON floats round-trip exactly
    assert_array_equal(back.parameter_label, doc.parameter_label)
    for f in ("rows", "params", "weights"):
        assert_array_equal(getattr(back.element_map, f), getattr(doc.element_map, f))
    assert_allclose(back.element_values(), doc.element_values(), rtol=0, atol=1e-14)
    assert back.digest() == doc.digest()
    assert sorted(back.face_sets) == ["base", "endocardium", "epicardium"]
    assert back.cavities == {"lv": "endocardium"}
    if suffix == ".json":
        labels = set(json.loads(path.read_text())["parameter_label"])
        # labels by name: ordinary nodes carry x..d123, extraordinary ones x, g1..g3
        assert labels == set(PARAMETER_LABELS)


def _lv_figures(**options):
    d = lv(**options)
    doc, _ = derive(d.control)
    X = doc.element_values()
    template = lv_ellipsoid(**{"longitudinal": 12, **options})
    vol = cavity_volume(doc.elements, X, doc.face_sets["endocardium"])
    vol_t = cavity_volume(template.elements, template.element_values(), template.face_sets["endocardium"])
    ext = d.exterior
    p = surface_points(X, ext)
    out = {"volume": vol, "template_volume": vol_t}
    for name, (rs, rl) in (("endocardium", (ENDO_RS, ENDO_RL)), ("epicardium", (EPI_RS, EPI_RL))):
        faces = {tuple(f) for f in doc.face_sets[name].tolist()}
        sel = np.array([tuple(f) in faces for f in ext.faces.tolist()])
        dist = ellipsoid_distance(p[sel].reshape(-1, 3), rs, rl)
        out[name] = (np.abs(dist).max(), np.sqrt(np.mean(dist**2)))
    return out


def test_lv_template_control_mesh_reproduces_volume_and_surface():
    f = _lv_figures()
    # cavity volume within 0.5 % of the template's and of the exact truncated ellipsoid
    # (measured +0.001 % and -0.024 %)
    assert abs(f["volume"] / f["template_volume"] - 1) <= 0.005
    assert abs(f["volume"] / exact_cavity_volume() - 1) <= 0.005
    # surfaces within 1 % of the wall thickness of the analytic ellipsoids (measured max 0.020 mm
    # endocardium, 0.022 mm epicardium, i.e. 0.74 % of the 3 mm wall)
    for name in ("endocardium", "epicardium"):
        assert f[name][0] <= 0.01 * WALL


def test_lv_coarse_control_mesh_figures():
    # The template's solver resolution (12 x 6): the volume still matches (measured -0.045 %), and the
    # RMS surface error is 0.017 / 0.020 mm (0.6 % of the wall); the maximum (0.075 / 0.086 mm, at
    # the grid-capped apex) is why the control mesh defaults to 12 elements apex to base.
    f = _lv_figures(longitudinal=6)
    assert abs(f["volume"] / f["template_volume"] - 1) <= 0.005
    for name in ("endocardium", "epicardium"):
        assert f[name][1] <= 0.01 * WALL
        assert f[name][0] <= 0.035 * WALL
