"""Reduced (transversely isotropic) Holzapfel–Ogden law, ``../shared/docs/physiology.md`` §1.2–§1.4.

W = a/(2b)[exp(b(I1−3)) − 1] + af/(2bf)[exp(bf(I4f−1)²) − 1] H(I4f − 1), non-split form
(the fibre term is never split, §1.6). The fibre term acts only in tension; its tangent
jumps at I4f = 1, evaluated per point from the current iterate (§1.6 "fibre switch").
Per-region parameters come from one instance per element set (atria: a, af doubled, §1.2).
:meth:`HolzapfelOgden.compiled` is the same law as a numba point loop (the compiled element
path); the numpy :meth:`HolzapfelOgden.stress_tangent` is the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.physiology.defaults import HO_JAFARI

from ..voigt import ONE, PAIRS, stress_to_voigt
from .exponent_caps import HO_EXP_MAX as _EXP_MAX


@dataclass(frozen=True)
class HolzapfelOgden:
    """``a``, ``af`` (kPa), ``b``, ``bf`` dimensionless; defaults are the ventricular row of §1.2."""

    a: float = HO_JAFARI.a
    b: float = HO_JAFARI.b
    af: float = HO_JAFARI.af
    bf: float = HO_JAFARI.bf

    def _invariants(self, C: NDArray[np.float64], frame: NDArray[np.float64] | None):
        if frame is None:
            raise ValueError("the Holzapfel–Ogden material needs a fibre frame")
        f = frame[:, :, 0]
        i1 = np.trace(C, axis1=-2, axis2=-1)
        i4 = np.einsum("ni,nij,nj->n", f, C, f)
        return i1, i4, f

    def compiled(
        self,
        C: NDArray[np.float64],
        frame: NDArray[np.float64] | None,
        S: NDArray[np.float64],
        D: NDArray[np.float64] | None,
    ) -> None:
        """S (n, 3, 3) and, unless ``D`` is None, D (n, 6, 6) written in place (numba);
        the same values as :meth:`stress_tangent` to round-off."""
        if frame is None:
            raise ValueError("the Holzapfel–Ogden material needs a fibre frame")
        from .compiled import ho_points

        ho_points(
            np.ascontiguousarray(C),
            np.ascontiguousarray(frame),
            float(self.a),
            float(self.b),
            float(self.af),
            float(self.bf),
            D is not None,
            PAIRS,
            S,
            np.zeros((1, 6, 6)) if D is None else D,
        )

    def energy(self, C: NDArray[np.float64], frame: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        i1, i4, _ = self._invariants(C, frame)
        w = self.a / (2 * self.b) * (np.exp(np.minimum(self.b * (i1 - 3), _EXP_MAX)) - 1)
        d = np.maximum(i4 - 1.0, 0.0)
        return w + self.af / (2 * self.bf) * (np.exp(np.minimum(self.bf * d * d, _EXP_MAX)) - 1)

    def stress_tangent(
        self, C: NDArray[np.float64], frame: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        i1, i4, f = self._invariants(C, frame)
        e1 = np.exp(np.minimum(self.b * (i1 - 3.0), _EXP_MAX))
        d = np.maximum(i4 - 1.0, 0.0)  # H(I4f − 1)(I4f − 1)
        e4 = np.exp(np.minimum(self.bf * d * d, _EXP_MAX))
        psi1 = 0.5 * self.a * e1
        psi4 = self.af * d * e4
        psi11 = 0.5 * self.a * self.b * e1
        psi44 = np.where(i4 > 1.0, self.af * (1.0 + 2.0 * self.bf * d * d) * e4, 0.0)
        M = f[:, :, None] * f[:, None, :]
        S = 2.0 * psi1[:, None, None] * np.eye(3) + 2.0 * psi4[:, None, None] * M
        m = stress_to_voigt(M)
        D = (
            4.0 * psi11[:, None, None] * np.outer(ONE, ONE)
            + 4.0 * psi44[:, None, None] * m[:, :, None] * m[:, None, :]
        )
        return S, D
