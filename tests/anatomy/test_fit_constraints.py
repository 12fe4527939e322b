"""fit_to_surfaces' constraints: axis-wise fixed dofs (a base kept planar) and the quality floor."""

from __future__ import annotations

import numpy as np
import pytest
from ellipsoid_target import triangulated_ellipsoid

from shared.documents.errors import DocumentError
from shared.modelling.surface_fit import fit_to_surfaces
from shared.subdivision.derive import derive
from shared.templates import template_control_mesh


def test_fixed_dofs_keep_the_base_plane_while_the_rim_slides_in_it():
    c = template_control_mesh("lv-ellipsoid")  # Land LV, base plane z = 5
    V, T = triangulated_ellipsoid(8.5, 19.0)
    base = c.node_sets["base"]
    fd = np.stack([base, np.full(base.size, 2)], 1)
    r = fit_to_surfaces(c, [("endocardium", V, T)], iterations=4, fixed_dofs=fd)
    np.testing.assert_array_equal(r.control.nodes[base, 2], c.nodes[base, 2])  # exactly in plane
    moved = np.linalg.norm(r.control.nodes[base, :2] - c.nodes[base, :2], axis=1)
    assert moved.max() > 0.5  # ... and free in it: the endocardial rim widens towards r_s 8.5
    assert r.rms[-1] < 0.25 * r.rms[0], r.summary()
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", V, T)], fixed_dofs=[[c.n_nodes, 0]])
    assert e.value.path == "fixed_dofs"
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", V, T)], fixed_dofs=[[0, 3]])
    assert e.value.path == "fixed_dofs"


def test_quality_floor_is_never_crossed():
    """With the floor at 1 (unreachable) no accepted update may lower the minimum scaled Jacobian
    below the start's: every iterate's quality is at least the start's (or the fit stops)."""
    c = template_control_mesh("lv-ellipsoid")
    _, q0 = derive(c)
    start = float(np.min(q0.min_scaled_jacobian))
    V, T = triangulated_ellipsoid(9.5, 15.0)  # a squat target, which lowers the quality if left free
    free = fit_to_surfaces(c, [("endocardium", V, T)], iterations=3)
    floored = fit_to_surfaces(c, [("endocardium", V, T)], iterations=3, min_scaled_jacobian=1.0)
    assert float(np.min(floored.quality.min_scaled_jacobian)) >= start - 1e-12
    assert float(np.min(free.quality.min_scaled_jacobian)) < start  # the floor did something
