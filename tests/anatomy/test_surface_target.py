"""Surface targets (shared.modelling.surface_target): the document and the distances it measures."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents import document_files
from shared.documents.errors import DocumentError
from shared.modelling.surface_target import SurfaceTarget, face_grid_points, surface_distances
from shared.templates import sphere_shell


def _sphere(radius: float, n: int = 64):
    """A fine UV-sphere triangulation (chordal error ~ radius (pi / n)^2 / 2: 0.03 mm at r 8)."""
    u = np.linspace(0, np.pi, n + 1)[1:-1]
    v = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    pts = np.stack([np.sin(U) * np.cos(W), np.sin(U) * np.sin(W), np.cos(U)], -1).reshape(-1, 3)
    pts = radius * np.vstack([pts, [[0, 0, 1], [0, 0, -1]]])
    m, nv = n - 1, 2 * n
    i, j = np.meshgrid(np.arange(m - 1), np.arange(nv), indexing="ij")
    a, b = i * nv + j, i * nv + (j + 1) % nv
    tris = [np.stack([a, a + nv, b], -1).reshape(-1, 3), np.stack([b, a + nv, b + nv], -1).reshape(-1, 3)]
    jj = np.arange(nv)
    tris.append(np.stack([np.full(nv, m * nv), jj, (jj + 1) % nv], 1))
    tris.append(np.stack([np.full(nv, m * nv + 1), (m - 1) * nv + (jj + 1) % nv, (m - 1) * nv + jj], 1))
    return pts, np.vstack(tris)


def test_distances_to_a_concentric_sphere_are_the_radial_gap():
    """Exact solution: from a sphere of radius r (the Hermite shell's inner surface, itself within
    its own interpolation error of r = 7) the distance to a concentric sphere of radius 9 is
    |9 - |p||. Both directions must agree with that to the target's chordal error (0.04 mm at
    r 9) plus the Hermite surface's radial error (measured per point, so it cancels forward)."""
    mesh = sphere_shell(inner=7.0, outer=10.0, circumferential=8, meridional=4)
    V, T = _sphere(9.0)
    target = SurfaceTarget(vertices={"inner": V}, triangles={"inner": T})
    d = surface_distances(mesh, target)["inner"]
    p = face_grid_points(mesh, mesh.face_sets["inner"], 6)
    exact = np.abs(9.0 - np.linalg.norm(p, axis=1))
    assert abs(d["rms"] - np.sqrt(np.mean(exact**2))) < 0.045
    assert abs(d["max"] - exact.max()) < 0.045
    # back: every target vertex to the (tessellated) shell, about 2 mm
    assert 1.9 < d["rms_back"] < 2.1 and d["max_back"] < 2.2
    assert d["points"] == p.shape[0]


def test_a_partial_surface_shows_in_the_back_distance_only():
    """A mesh covering half its target is close forward but far back: why both are reported."""
    mesh = sphere_shell(inner=7.0, outer=10.0, circumferential=8, meridional=4)
    V, T = _sphere(7.0)
    top = np.flatnonzero(V[:, 2] > -1e-9)
    keep = np.all(np.isin(T, top), axis=1)
    full = surface_distances(mesh, SurfaceTarget({"inner": V}, {"inner": T}))["inner"]
    assert full["max"] < 0.2 and full["max_back"] < 0.2
    # the mesh (the whole sphere) against the upper half: forward distances reach the half's rim
    half = surface_distances(mesh, SurfaceTarget({"inner": V}, {"inner": T[keep]}))["inner"]
    assert half["max"] > 5.0 and half["max_back"] < 0.2


def test_target_document_round_trip_and_errors(tmp_path):
    V, T = _sphere(8.0, 8)
    target = SurfaceTarget({"inner": V}, {"inner": T}, {"source": "test", "scale_mm": 1.0})
    path = document_files.save(target.to_dict(), tmp_path / "t.npz")
    back = SurfaceTarget.from_dict(document_files.load(path))
    np.testing.assert_array_equal(back.vertices["inner"], V)
    np.testing.assert_array_equal(back.triangles["inner"], T)
    assert back.metadata == {"source": "test", "scale_mm": 1.0}
    bad = target.to_dict()
    bad["triangles"] = {"inner": T + V.shape[0]}
    with pytest.raises(DocumentError) as e:
        SurfaceTarget.from_dict(bad)
    assert e.value.path == "triangles.inner"
    bad = target.to_dict()
    bad["triangles"] = {"outer": T}
    with pytest.raises(DocumentError) as e:
        SurfaceTarget.from_dict(bad)
    assert e.value.path == "triangles"
    with pytest.raises(DocumentError) as e:
        SurfaceTarget.from_dict({**target.to_dict(), "format": "x"})
    assert e.value.path == "format"
    mesh = sphere_shell(inner=7.0, outer=10.0, circumferential=8, meridional=4)
    with pytest.raises(DocumentError, match="no face set 'lv_endocardium'"):
        surface_distances(mesh, SurfaceTarget({"lv_endocardium": V}, {"lv_endocardium": T}))
