"""Space mapping with a Broyden-updated correction: calibrating a fine model through its surrogate.

The fine model F (an FE heart; in the tests a 0D heart made different from its surrogate) maps
the log of the fitted quantities z (4,) to the log of the row it gives (4,); the coarse model C
(the FE-fitted 0D surrogate) does the same, fast. Each fine run k corrects the surrogate to

    S_k(z) = C(z) + d_k + E_k·(z − z_k),   d_k = F(z_k) − C(z_k),

so that S_k matches F at z_k in value and, as far as the runs so far tell, in slope: E_k
estimates J_F − J_C and is updated after each fine run by Broyden's rank-one rule
E_{k+1} = E_k + (Δd − E_k·s)·sᵀ/(sᵀs), s = z_{k+1} − z_k, Δd = d_{k+1} − d_k (E_0 = 0).
The next point solves S_k(z) = goal on the surrogate alone. With E ≡ 0 this is the output space
mapping the calibration used before, which converges only linearly, at the rate of the slope
mismatch (and does not converge where the mismatch exceeds the slope); with the update it is
Broyden's method on F whose Jacobian guess is the surrogate's own at every new point (manifold
mapping, Echeverría & Hemker 2005; Bandler et al. 2004, IEEE Trans. MTT 52:337, §IV), which
converges superlinearly when F − C is smooth. At a fixed point z_{k+1} = z_k, S_k(z_k) = F(z_k)
= goal: the fine model itself meets the goal, whatever the surrogate's error.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Vector = NDArray[np.float64]


def broyden_update(e: Vector, s: Vector, dd: Vector) -> Vector:
    """E + (Δd − E·s)·sᵀ/(sᵀs): the rank-one update that makes E·s = Δd ((m, n), (n,), (m,))."""
    s, dd = np.asarray(s, dtype=float), np.asarray(dd, dtype=float)
    ss = float(s @ s)
    if ss == 0.0:
        return np.array(e, dtype=float)
    return np.asarray(e, dtype=float) + np.outer(dd - e @ s, s) / ss


@dataclass
class Correction:
    """S(z) − C(z) = offset + matrix·(z − anchor): the surrogate's correction after a fine run."""

    offset: Vector
    matrix: Vector
    anchor: Vector

    def __call__(self, z: Vector) -> Vector:
        return self.offset + self.matrix @ (np.asarray(z, dtype=float) - self.anchor)

    def to_dict(self) -> dict[str, list]:
        return {k: getattr(self, k).tolist() for k in ("offset", "matrix", "anchor")}


@dataclass
class SpaceMapping:
    """The fine runs so far (their points, fine and coarse outputs) and the current correction.

    One fine run at a time (:meth:`add`), so the state can be carried between FE runs that take
    half an hour each; ``broyden=False`` keeps E = 0 (plain output space mapping).
    """

    broyden: bool = True
    points: list[Vector] = field(default_factory=list)
    fine: list[Vector] = field(default_factory=list)
    coarse: list[Vector] = field(default_factory=list)
    matrix: Vector | None = None

    def add(self, z: Vector, fine: Vector, coarse: Vector) -> Correction:
        """Record fine run (z, F(z)) with C(z); return the corrected surrogate's correction."""
        z, f, c = (np.asarray(a, dtype=float) for a in (z, fine, coarse))
        if self.matrix is None:
            self.matrix = np.zeros((f.size, z.size))
        elif self.broyden:
            s = z - self.points[-1]
            self.matrix = broyden_update(self.matrix, s, (f - c) - (self.fine[-1] - self.coarse[-1]))
        self.points.append(z)
        self.fine.append(f)
        self.coarse.append(c)
        return Correction(offset=f - c, matrix=self.matrix.copy(), anchor=z)


@dataclass(frozen=True)
class MappingResult:
    """Result of :func:`space_mapping`: the last point, its fine residual (∞-norm, log units),
    the fine runs made, and each run's residual."""

    z: Vector
    residual: float
    fine_runs: int
    converged: bool
    history: list[float]


def space_mapping(
    fine: Callable[[Vector], Vector],
    coarse: Callable[[Vector], Vector],
    solve: Callable[[Correction], Vector],
    z0: Vector,
    goal: Vector,
    tol: float = 1e-6,
    max_fine: int = 10,
    broyden: bool = True,
) -> MappingResult:
    """Find z with fine(z) = goal (∞-norm < ``tol``) through the surrogate ``coarse``.

    ``solve(correction)`` returns z with coarse(z) + correction(z) = goal (the 0D calibration);
    each iteration costs one fine evaluation. Stops after ``max_fine`` fine evaluations.
    """
    state = SpaceMapping(broyden=broyden)
    z = np.asarray(z0, dtype=float)
    goal = np.asarray(goal, dtype=float)
    history: list[float] = []
    for k in range(1, max_fine + 1):
        f = np.asarray(fine(z), dtype=float)
        history.append(float(np.max(np.abs(f - goal))))
        if history[-1] < tol:
            return MappingResult(z, history[-1], k, True, history)
        if k == max_fine:
            break
        z = np.asarray(solve(state.add(z, f, coarse(z))), dtype=float)
    return MappingResult(z, history[-1], max_fine, False, history)


__all__ = ["Correction", "MappingResult", "SpaceMapping", "broyden_update", "space_mapping"]
