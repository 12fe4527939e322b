"""Hyperelastic materials: frozen dataclasses with closed-form S and tangent D = dS/dE.

Every material has ``stress_tangent(C, frame) -> (S, D)`` on stacked points: ``C`` (n, 3, 3)
right Cauchy–Green tensors, ``frame`` (n, 3, 3) with the unit fibre, sheet and normal
directions as columns (ignored by isotropic laws); ``S`` (n, 3, 3) second Piola–Kirchhoff
stress (kPa), ``D`` (n, 6, 6) Voigt tangent (kPa). ``energy(C, frame)`` gives W (kPa) for the
finite-difference checks. The volumetric part (pressure or penalty) is added by
:mod:`solver_service.mechanics.incompressibility`, so these are the isochoric-model parts of
``../shared/docs/physiology.md`` §1.3 in their non-split form.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .guccione import Guccione
from .holzapfel_ogden import HolzapfelOgden
from .mooney_rivlin import MooneyRivlin
from .neo_hookean import NeoHookean

MATERIALS = {
    "neo_hookean": NeoHookean,
    "mooney_rivlin": MooneyRivlin,
    "guccione": Guccione,
    "holzapfel_ogden": HolzapfelOgden,
}


class Material(Protocol):
    """What the assembly and the probes need of a material (the module docstring's contract)."""

    def stress_tangent(
        self, C: NDArray[np.float64], frame: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """S (n, 3, 3) and the Voigt tangent D (n, 6, 6), kPa, at C (n, 3, 3)."""
        ...


__all__ = ["MATERIALS", "Guccione", "HolzapfelOgden", "Material", "MooneyRivlin", "NeoHookean"]
