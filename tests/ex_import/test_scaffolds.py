"""EX import of real scaffoldmaker meshes (its heart scaffolds among them), generated inside the
test, written by zinc and compared with zinc's own evaluation and integration
(:mod:`shared.formats.ex_reader`; ``../shared/docs/verification-benchmarks.md`` §5)."""

import numpy as np
import pytest
from ex_meshes import scaffold_text, zinc_region, zinc_volume

from shared.formats.ex_reader import import_ex
from shared.numerics.geometry import at_points, jacobian_determinants
from shared.numerics.quadrature import gauss_tensor

pytest.importorskip("cmlibs.zinc")

HERMITE3 = "c.Hermite*c.Hermite*c.Hermite"
SCAFFOLDS = [  # (module, class, parameter set, expected elements per basis or None, expected groups)
    ("meshtype_3d_box1", "MeshType_3d_box1", "Default", {HERMITE3: 1}, ()),
    ("meshtype_3d_solidsphere1", "MeshType_3d_solidsphere1", "Default", None, ()),
    ("meshtype_3d_tubeseptum1", "MeshType_3d_tubeseptum1", "Default", None, ()),
    # tricubic Hermite serendipity (no cross derivatives, not zero ones): mapped exactly
    (
        "meshtype_3d_tubenetwork1",
        "MeshType_3d_tubenetwork1",
        "Default",
        {"c.HermiteSerendipity(2;3)*c.HermiteSerendipity*c.HermiteSerendipity": 32},
        (),
    ),
    (
        "meshtype_3d_heartventricles1",
        "MeshType_3d_heartventricles1",
        "Human 1",
        {HERMITE3: 103},
        ("left ventricle myocardium", "endocardium of left ventricle", "epicardium"),
    ),
    pytest.param(
        "meshtype_3d_heart1",
        "MeshType_3d_heart1",
        "Human 1",
        {HERMITE3: 355, "c.Hermite*c.Hermite*l.Lagrange": 18, "c.Hermite*l.Lagrange*c.Hermite": 19},
        (
            "left atrium myocardium",
            "left atrium endocardium",
            "left fibrous ring",
            "left ventricle myocardium",
        ),
        marks=pytest.mark.slow,
    ),
]


@pytest.mark.parametrize("module,cls,pset,per_basis,groups", SCAFFOLDS)
def test_scaffold_imports_with_zincs_volume_and_geometry(tmp_path, module, cls, pset, per_basis, groups):
    text = scaffold_text(tmp_path, module, cls, pset)
    doc, report = import_ex(text)
    _context, region = zinc_region(text, tmp_path)
    fm = region.getFieldmodule()
    mesh = fm.findMeshByDimension(3)
    assert doc.n_elements == mesh.getSize()
    assert sum(report.elements_per_basis.values()) == doc.n_elements
    if per_basis is not None:
        assert report.elements_per_basis == per_basis
    # volume: sum over elements and Gauss points of |det J| w, zinc's convention, same 4-point rule;
    # the two are the same sum in a different order, so 1e-6 (the bound) is loose (measured
    # 1e-15 .. 4e-15 relative on all five scaffolds)
    for n in (3, 4):
        q = gauss_tensor(n)
        ours = float((np.abs(jacobian_determinants(doc.element_values(), q)) @ q.weights).sum())
        ref = zinc_volume(region, n)
        assert abs(ours - ref) <= 1e-6 * ref, (n, ours, ref)
    # and pointwise: the coordinates at random xi in every element (measured <= 3e-15)
    coords = fm.findFieldByName("coordinates")
    cache = fm.createFieldcache()
    xi = np.random.default_rng(3).random((3, 3))
    X = doc.element_values()
    scale = np.abs(doc.node_positions).max()
    for e, eid in enumerate(doc.metadata["element_ids"]):
        ours, _ = at_points(X, np.full(len(xi), e), xi)
        element = mesh.findElementByIdentifier(eid)
        for k in range(len(xi)):
            cache.setMeshLocation(element, list(xi[k]))
            _, v = coords.evaluateReal(cache, 3)
            assert np.abs(np.array(v) - ours[k]).max() <= 1e-12 * scale
    # groups became sets of the same name; faces are (element, local face) pairs whose centroid is
    # zinc's centroid of the 2-D face element (through the parent: the face numbering agrees)
    for name in groups:
        assert name in doc.element_sets or name in doc.face_sets, name
    mesh2 = fm.findMeshByDimension(2)
    faces_checked = 0
    for name, pairs in list(doc.face_sets.items())[:8]:
        mg = fm.findFieldByName(name).castGroup().getMeshGroup(mesh2)
        assert mg.isValid() and mg.getSize() >= 1
        centroids = []  # zinc's centroids of the group's 2-D elements (evaluated through a parent)
        it = mg.createElementiterator()
        el = it.next()
        while el.isValid():
            cache.setMeshLocation(el, [0.5, 0.5])
            centroids.append(coords.evaluateReal(cache, 3)[1])
            el = it.next()
        centre = np.full((len(pairs), 3), 0.5)
        centre[np.arange(len(pairs)), pairs[:, 1] // 2] = pairs[:, 1] % 2
        ours, _ = at_points(X, pairs[:, 0], centre)
        gap = np.abs(ours[:, None, :] - np.array(centroids)[None]).max(axis=2).min(axis=1)
        assert gap.max() <= 1e-12 * scale, name  # every face pair is one of the group's faces
        faces_checked += len(pairs)
    assert faces_checked or not groups
    # elements inverted somewhere are imported and reported, not refused
    det = jacobian_determinants(X, gauss_tensor(4))
    ids = doc.metadata["element_ids"]
    assert report.inverted == [ids[e] for e in np.flatnonzero(det.min(axis=1) <= 0)]


def test_heart_scaffold_has_inverted_elements_reported_by_info(tmp_path, capsys):
    """The four-chamber 'Human 1' heart of scaffoldmaker has a few elements with det J < 0 at a Gauss
    point (it does; zinc's integral takes |det J|): info flags them instead of refusing the file."""
    from solver_service.cli import main

    text = scaffold_text(
        tmp_path, "meshtype_3d_heartventriclesbase1", "MeshType_3d_heartventriclesbase1", "Human 1"
    )
    path = tmp_path / "hvb.exf"
    path.write_text(text)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "c.Hermite*c.Hermite*c.Hermite" in out and "inverted element(s)" in out
    assert main(["import", str(path), "--out", str(tmp_path / "hvb.json"), "--scale", "40"]) == 0
    out = capsys.readouterr().out
    assert "152 elements  c.Hermite*c.Hermite*c.Hermite" in out and "WARNING" in out
    assert main(["info", str(tmp_path / "hvb.json")]) == 0
    assert "inverted element(s)" in capsys.readouterr().out


@pytest.mark.slow
def test_an_imported_biventricular_scaffold_inflates_with_its_base_in_plane(tmp_path):
    """End to end: scaffoldmaker's 'Human 1' ventricles imported (mm), LV 1 kPa / RV 0.5 kPa on the
    imported endocardial face sets, the base ring as an in-plane valve plane and the apex fixed:
    converges, and every ring parameter's displacement stays in the ring's best-fit plane."""
    from dataclasses import replace

    from shared.documents.simulation_request import SimulationRequest
    from solver_service.simulate import run_simulation

    text = scaffold_text(tmp_path, "meshtype_3d_heartventricles1", "MeshType_3d_heartventricles1", "Human 1")
    doc, report = import_ex(text)
    assert not report.inverted
    doc = doc.with_parameters(doc.parameters * 40.0)  # scaffold units -> mm (apex at z = -40)
    z = doc.node_positions[:, 2]
    base, apex = np.flatnonzero(z > -0.4), np.flatnonzero(z < -36.4)
    doc = replace(doc, node_sets={**doc.node_sets, "base": base, "apex": apex})
    request = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": doc.to_dict(),
            "materials": [{"element_set": None, "model": "neo_hookean", "parameters": {"mu": 10.0}}],
            "incompressibility": {"method": "mixed", "pressure": "continuous"},
            "loads": [
                {"type": "pressure", "face_set": "endocardium of left ventricle", "value": 1.0},
                {"type": "pressure", "face_set": "endocardium of right ventricle", "value": 0.5},
            ],
            "constraints": [
                {"type": "valve_plane", "node_set": "base", "motion": "in_plane"},
                {"node_set": "apex", "components": [0, 1, 2], "labels": "all"},
            ],
            "load_steps": {"count": 2, "max_cuts": 4},
        }
    )
    sol = run_simulation(request)
    assert sol.converged
    u = sol.parameters[-1] - doc.parameters
    X = doc.node_positions[base]
    normal = np.linalg.svd(X - X.mean(axis=0))[2][2]
    ring = np.isin(doc.parameter_node, base)
    assert np.abs(u[ring] @ normal).max() <= 1e-12 * np.abs(u).max()  # exactly in plane (round-off)
    assert np.abs(u).max() > 0.5  # the wall did inflate (measured 2.1 mm)
