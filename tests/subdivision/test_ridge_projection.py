"""The ridge projection at extraordinary nodes when two patches share one tangent plane.

A spoke between two patches is projected onto their ridge line ``n_P x n_P'``
(shared/subdivision/extraordinary.py, §2.4). Where the surface folds back on itself (a fin: the
stored human four-chamber template's pulmonary rim meets the crista's free bottom faces in the
AV plane, normals (0, 0, +1) and (0, 0, -1)) that cross product is zero: the spoke's derivative
was projected to zero (det J = 0 along the edge), and after any rigid move the round-off of the
normals picked a random ridge line (up to 14.6 mm of change in twelve elements for a shift by
(1, 2, 3) mm). Such spokes are now projected onto the common tangent plane.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shared.subdivision import derive
from shared.templates.anatomical import anatomical_control

SHIFT = np.array([1.0, 2.0, 3.0])  # mm


def _values(control):
    mesh, _ = derive(control)
    return mesh.element_values()  # (E, 64, 3): 8 corners x 8 slots (position, d1, d2, d12, d3, ...)


def test_the_derivation_commutes_with_a_translation_on_the_human_four_chamber_heart():
    control = anatomical_control("four-chamber", "human")
    X = _values(control)
    Xt = _values(replace(control, nodes=np.asarray(control.nodes) + SHIFT))
    position = np.zeros(64, dtype=bool)
    position[::8] = True
    expected = X + np.where(position[None, :, None], SHIFT, 0.0)
    # the derivation is translation-equivariant by construction (differences and fits of node
    # positions); what is left is round-off of ~1e-11 mm on a 100-mm heart (measured 1.6e-11)
    np.testing.assert_allclose(Xt, expected, rtol=0, atol=1e-8)
    # and no first derivative along an element edge vanishes (the fin's spokes were zero):
    # the smallest is a few mm on this mesh, the zero ones were exactly 0
    first = np.concatenate([X[:, c * 8 + np.array([1, 2, 4])] for c in range(8)], axis=1)
    assert np.linalg.norm(first, axis=-1).min() > 0.5
