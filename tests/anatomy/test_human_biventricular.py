"""The human biventricular target (scaffoldmaker) and the anatomical template fitted to it."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.mesh_summary import mesh_summary
from shared.modelling.surface_target import surface_distances
from shared.numerics.cavity import cavity_volume
from shared.physiology.fibres import with_template_fibres
from shared.subdivision.derive import derive
from shared.templates import biventricular_control
from shared.templates.anatomical import anatomical, anatomical_control


@pytest.fixture(scope="module")
def target():
    pytest.importorskip("scaffoldmaker")
    from solver_service.anatomy.scaffold_target import biventricular_target

    return biventricular_target()


def _closed_volume(V, T):
    """Volume (mL) of a triangle surface open at z = 0, closed by a fan from its rim's centroid
    (the divergence theorem on triangles, orientation from the sign)."""
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    rim = V[np.abs(V[:, 2]) < 1e-9].mean(axis=0)
    vol = np.einsum("ij,ij->i", a - rim, np.cross(b - rim, c - rim)).sum() / 6.0
    return abs(vol) / 1000.0


def test_target_is_scaled_to_the_reference_lv_edv_in_our_frame(target):
    m = target.metadata
    # the scale is set on the scaffold's exact (Hermite) cavity ...
    assert abs(m["lv_cavity_ml"] - 146.0) < 1e-9
    # ... and the triangles hold the same volume to their chordal error (6x6 facets per scaffold
    # face: measured 0.3 % below the curved surface's volume; allow 1 %)
    assert (
        abs(_closed_volume(target.vertices["lv_endocardium"], target.triangles["lv_endocardium"]) - 146.0)
        < 1.5
    )
    # the frame: base plane z = 0, apex below, RV towards +x, LV axis at x = y = 0
    for name in target.names:
        assert target.vertices[name][:, 2].max() < 1.0
    assert -95 < target.vertices["epicardium"][:, 2].min() < -85
    assert target.vertices["rv_endocardium"][:, 0].min() > 20.0
    rim = target.vertices["lv_endocardium"][np.abs(target.vertices["lv_endocardium"][:, 2]) < 1e-9]
    assert np.abs(rim[:, :2].min(axis=0) + rim[:, :2].max(axis=0)).max() < 1e-9
    assert "Apache" in m["licence"] and "Kawel-Boehm" in m["reference"]


def test_template_derives_fast_with_valid_hexes_and_the_idealised_sets():
    control = anatomical_control("biventricular", "human")
    t0 = time.perf_counter()
    mesh, quality = derive(control)
    seconds = time.perf_counter() - t0
    assert seconds < 2.0, seconds  # the bar (measured ~0.3 s idle, ~1 s at load 14)
    assert quality.ok and float(np.min(quality.min_scaled_jacobian)) >= 0.2
    ideal = biventricular_control(insertion="regular", k=4, rows=6)
    # the fit moved nodes only: same hexes and sets as the idealised (regular, k 4) template
    np.testing.assert_array_equal(control.hexes, ideal.hexes)
    assert control.face_sets.keys() == ideal.face_sets.keys()
    assert control.element_sets.keys() == ideal.element_sets.keys()
    assert control.node_sets.keys() == ideal.node_sets.keys()
    assert control.cavities == ideal.cavities
    # the base stayed a plane (z = 0), as the valve planes need
    assert np.abs(control.nodes[control.node_sets["base"], 2]).max() == 0.0
    # fibres by the biventricular rule
    doc = with_template_fibres(mesh)
    f = doc.node_fields["fibre_frame"]
    assert f.shape == (mesh.n_nodes, 3, 3) and np.allclose(np.einsum("nij,nik->njk", f, f), np.eye(3))


def test_template_fits_its_target_within_the_reported_bounds(target):
    """The issue's goal (RMS <= 1 mm, max <= 3 mm per surface at human size), both ways; the
    stored metadata reports these distances (measured: LV 0.07/0.32, RV 0.43/1.4, epi 0.24/1.2 mm
    forward), so they must be reproduced here to 1e-3 mm."""
    mesh = anatomical("biventricular", "human")
    d = surface_distances(mesh, target, names=["lv_endocardium", "rv_endocardium", "epicardium"])
    stored = mesh.metadata["anatomy"]["distances_mm"]
    for name, v in d.items():
        assert v["rms"] <= 1.0 and v["max"] <= 3.0, (name, v)
        assert v["rms_back"] <= 1.0 and v["max_back"] <= 3.0, (name, v)
        for key in ("rms", "max", "rms_back", "max_back"):
            assert abs(v[key] - stored[name][key]) < 1e-3, (name, key)


def test_cavity_and_wall_volumes_match_the_target(target):
    """Cavities (cone-lidded at the base rim) within 2 % of the target's exact Hermite cavities;
    the wall within 3 % of the scaffold's (its base is cut by the same plane)."""
    mesh = anatomical("biventricular", "human")
    X = mesh.element_values()
    lv = cavity_volume(mesh.elements, X, mesh.face_sets["lv_endocardium"]) / 1000.0
    rv = cavity_volume(mesh.elements, X, mesh.face_sets["rv_endocardium"]) / 1000.0
    m = target.metadata
    assert abs(lv - m["lv_cavity_ml"]) < 0.02 * m["lv_cavity_ml"], lv
    assert abs(rv - m["rv_cavity_ml"]) < 0.02 * m["rv_cavity_ml"], rv
    wall = mesh_summary(mesh)["wall_volume_mm3"] / 1000.0
    assert abs(wall - m["wall_ml"]) < 0.03 * m["wall_ml"], wall


def test_unknown_anatomy_is_refused():
    with pytest.raises(DocumentError) as e:
        anatomical_control("biventricular", "pig")
    assert e.value.path == "template.anatomy" and "human" in e.value.message
    with pytest.raises(DocumentError, match="no anatomical variant"):
        anatomical_control("lv-ellipsoid", "human")


def test_stored_provenance():
    meta = anatomical_control("biventricular", "human").metadata
    assert meta["template"]["name"] == "biventricular" and meta["template"]["anatomy"] == "human"
    assert "scaffoldmaker" in meta["anatomy"]["target"]["source"]
    json.dumps(meta)


@pytest.mark.slow
def test_stored_template_is_what_the_fit_recipe_makes(target):
    """`hermite-heart anatomy fit` from a freshly generated target reproduces the stored control
    mesh (nodes rounded to 1e-4 mm there; 1e-3 mm allowed for BLAS round-off over 40 updates), so
    the data cannot drift from the code that claims to make it (about 50 s at load ~15)."""
    from solver_service.anatomy.biventricular_fit import fit_biventricular

    result = fit_biventricular(target)
    stored = anatomical_control("biventricular", "human")
    np.testing.assert_array_equal(result.control.hexes, stored.hexes)
    assert np.abs(result.control.nodes - stored.nodes).max() < 1e-3
    got, want = result.control.metadata["anatomy"]["distances_mm"], stored.metadata["anatomy"]["distances_mm"]
    for name, d in want.items():  # stored rounded to 1e-3 mm
        assert all(abs(got[name][k] - v) <= 1.5e-3 for k, v in d.items()), name
