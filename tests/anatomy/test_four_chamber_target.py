"""The human four-chamber target (scaffoldmaker "3D Heart 1", Human 1), turned into our frame."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.slow
def test_four_chamber_target_is_scaled_and_in_our_frame():
    pytest.importorskip("scaffoldmaker")
    from solver_service.anatomy.scaffold_target import four_chamber_target

    tg = four_chamber_target()
    m = tg.metadata
    assert tg.names == ["epicardium", "la_endocardium", "lv_endocardium", "ra_endocardium", "rv_endocardium"]
    assert abs(m["lv_cavity_ml"] - 146.0) < 1e-9  # the scaling rule
    for c in ("rv", "la", "ra"):  # every cavity, lidded at its rims, is a positive volume
        assert m[f"{c}_cavity_ml"] > 20.0, c
    R = np.asarray(m["rotation"])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)  # a proper rotation
    assert np.linalg.det(R) > 0
    V = tg.vertices
    # the LV's long axis is +z: its apex is straight below the rims' centroid (the origin)
    apex = V["lv_endocardium"][np.argmin(V["lv_endocardium"][:, 2])]
    assert np.hypot(apex[0], apex[1]) < 0.05 * abs(apex[2]) and -100 < apex[2] < -75
    # the RV towards +x (its centroid on the +x axis), the atria above the ventricles, LA on the
    # LV side and RA on the RV side
    rv = V["rv_endocardium"].mean(axis=0)
    assert rv[0] > 20.0 and abs(rv[1]) < 1e-9 * np.linalg.norm(rv) + 1e-9
    la, ra = V["la_endocardium"].mean(axis=0), V["ra_endocardium"].mean(axis=0)
    assert la[2] > 10.0 and ra[2] > 10.0 and ra[0] > la[0] + 20.0
