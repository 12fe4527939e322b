"""Re-export of :mod:`solver_service.fem.voigt` (Voigt notation lives with the tensor algebra in fem/).

The materials and their tests import it from here; the finite-element layer never imports
mechanics (tests/contract/test_import_boundaries.py).
"""

from __future__ import annotations

from ..fem.voigt import (
    ONE,
    PAIRS,
    SHEAR,
    frame_transform,
    strain_to_voigt,
    stress_to_voigt,
    symmetric_product,
    voigt_to_tensor,
)

__all__ = [
    "ONE",
    "PAIRS",
    "SHEAR",
    "frame_transform",
    "strain_to_voigt",
    "stress_to_voigt",
    "symmetric_product",
    "voigt_to_tensor",
]
