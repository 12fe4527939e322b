"""Guccione transversely isotropic law (``../shared/docs/verification-benchmarks.md`` §1).

W = (C/2)(exp Q − 1), Q = b_f E_ff² + b_t (E_ss² + E_nn² + 2E_sn²) + b_fs (2E_fs² + 2E_fn²),
with E = ½(C − I) taken in the local (f, s, n) frame. Written as Q = Σ_IJ B_IJ E'_IJ², so
S' = C e^Q (B∘E') and D' = C e^Q [2 (B∘E')⊗(B∘E') + diag(B)] in engineering Voigt form
(shear diagonal entries ½ B_IJ), then rotated back with :func:`~..voigt.frame_transform`.

Two implementations of the same formulas: the numpy methods (the reference, vectorised over
points) and :meth:`Guccione.compiled`, a numba loop over points that the compiled
element path calls (no (n, 6, 6) einsum temporaries; the frame rotation ``Tᵀ D' T`` written
as Σ_w d_w t_w t_wᵀ + 2 (Tᵀ s')(Tᵀ s')ᵀ, with D' = 2 s' s'ᵀ + diag(d)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..voigt import PAIRS, frame_transform, strain_to_voigt, stress_to_voigt, voigt_to_tensor
from .exponent_caps import GUCCIONE_Q_MAX as _Q_MAX


@dataclass(frozen=True)
class Guccione:
    """``C`` (kPa) and the dimensionless ``bf``, ``bt``, ``bfs`` (Land 2015: 2, 8, 2, 4)."""

    C: float
    bf: float
    bt: float
    bfs: float

    def _coefficients(self) -> NDArray[np.float64]:
        """B in Voigt order (11, 22, 33, 23, 13, 12) = (ff, ss, nn, sn, fn, fs)."""
        return np.array([self.bf, self.bt, self.bt, self.bt, self.bfs, self.bfs])

    def compiled(
        self,
        C: NDArray[np.float64],
        frame: NDArray[np.float64] | None,
        S: NDArray[np.float64],
        D: NDArray[np.float64] | None,
    ) -> None:
        """S (n, 3, 3) and, unless ``D`` is None, D (n, 6, 6) written in place (numba);
        the same values as :meth:`stress_tangent` to round-off. ``C``, ``frame`` (n, 3, 3)."""
        if frame is None:
            if not self.isotropic:
                raise ValueError("an anisotropic Guccione material needs a fibre frame")
            frame = np.broadcast_to(np.eye(3), C.shape)
        from .compiled import guccione_points

        guccione_points(
            np.ascontiguousarray(C),
            np.ascontiguousarray(frame),
            float(self.C),
            float(self.bf),
            float(self.bt),
            float(self.bfs),
            D is not None,
            PAIRS,
            S,
            np.zeros((1, 6, 6)) if D is None else D,
        )

    @property
    def isotropic(self) -> bool:
        return self.bf == self.bt == self.bfs

    def _local_strain(self, C: NDArray[np.float64], frame: NDArray[np.float64] | None):
        E = 0.5 * (C - np.eye(3))
        if self.isotropic or frame is None:
            if not self.isotropic:
                raise ValueError("an anisotropic Guccione material needs a fibre frame")
            return stress_to_voigt(E), None
        T = frame_transform(frame)
        return np.einsum("nab,nb->na", T, strain_to_voigt(E)) * np.array([1, 1, 1, 0.5, 0.5, 0.5]), T

    def energy(self, C: NDArray[np.float64], frame: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        e, _ = self._local_strain(C, frame)  # tensor components in the local frame
        B = self._coefficients()
        mult = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])  # off-diagonal pairs appear twice
        Q = np.einsum("na,a->n", e * e, B * mult)
        return 0.5 * self.C * (np.exp(np.minimum(Q, _Q_MAX)) - 1.0)

    def stress(self, C: NDArray[np.float64], frame: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """S (n, 3, 3) alone, the same operations as :meth:`stress_tangent`: a residual-only
        evaluation (the line search) skips the rotated tangent, most of this law's cost."""
        e, T = self._local_strain(C, frame)
        be = self._coefficients() * e
        mult = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
        Q = np.einsum("na,a->n", e * be, mult)
        s_local = (self.C * np.exp(np.minimum(Q, _Q_MAX)))[:, None] * be
        if T is None:
            return voigt_to_tensor(s_local)
        return voigt_to_tensor(np.einsum("nba,nb->na", T, s_local))

    def stress_tangent(
        self, C: NDArray[np.float64], frame: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        e, T = self._local_strain(C, frame)
        B = self._coefficients()
        be = B * e  # (B∘E') tensor components
        mult = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
        Q = np.einsum("na,a->n", e * be, mult)
        scale = self.C * np.exp(np.minimum(Q, _Q_MAX))
        s_local = scale[:, None] * be
        diag = B * np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
        D_local = scale[:, None, None] * (2.0 * be[:, :, None] * be[:, None, :] + np.diag(diag))
        if T is None:
            return voigt_to_tensor(s_local), D_local
        s = np.einsum("nba,nb->na", T, s_local)
        D = np.einsum("nba,nbc,ncd->nad", T, D_local, T, optimize=True)
        return voigt_to_tensor(s), D
