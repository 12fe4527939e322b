"""The bodies of the bordered 3D–0D coupling (:mod:`.coupling`): what its Newton needs of the
3D side (:class:`Body`), one evaluation of it (:class:`BodyEvaluation`), the FE model with its
cavities (:class:`FEBody`) and the §3.1 elastance law as a surrogate chamber
(:class:`ElastanceBody`, the test that the coupling reproduces a monolithic 0D run).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from shared.numerics.cavity import CavityPlan, cavity_plan

from ..fem.cavity_kernel import cavity_volume, compact_cavity

if TYPE_CHECKING:  # problem.py is imported where it is used (evaluate): only its type here
    from .problem import Problem


@dataclass
class BodyEvaluation:
    """One evaluation of a coupled body at (y, P).

    residual (n_free,), tangent (n_free, n_free) CSR or None, B (n_free, k) = ∂R/∂P,
    V (k,) cavity volumes (mm³), G (n_free, k) = ∂V/∂y, min_J (E,) smallest det F per element.
    """

    residual: NDArray[np.float64]
    tangent: sp.csr_matrix | None
    B: NDArray[np.float64]
    V: NDArray[np.float64]
    G: NDArray[np.float64]
    min_J: NDArray[np.float64]


class Body(Protocol):
    """What the bordered Newton needs of the 3D side."""

    @property
    def free(self) -> NDArray[np.bool_]:
        """Mask (n_dofs,) of the unknowns the Newton solves for."""
        ...

    def evaluate(self, x: NDArray[np.float64], P: NDArray[np.float64], with_tangent: bool) -> BodyEvaluation:
        """Residual, tangent, load vectors, volumes and their gradients at full unknowns x, pressures P."""
        ...

    def step(self, x: NDArray[np.float64], dy: NDArray[np.float64], alpha: float) -> NDArray[np.float64]:
        """The state after the correction ``alpha dy`` (free dofs) from ``x``."""
        ...


@dataclass
class FEBody:
    """The FE model with k coupled cavities.

    ``problem`` must have one :class:`~.problem.PressureLoad` per cavity, named ``loads[k]``
    (its ``value`` is unused: the pressure comes from ``P``); ``plans[k]`` the
    :class:`~shared.numerics.cavity.CavityPlan` of the cavity's face set (the same volume definition,
    lids included, as the reported volumes, physiology.md §5.1).
    """

    problem: Problem
    loads: Sequence[str]
    plans: Sequence[CavityPlan]
    # per cavity: (its elements (m,) ascending, its plan renumbered to them and compacted,
    # fem.cavity_kernel.CompactCavity), built on first use
    _local: list | None = field(default=None, init=False, repr=False)

    @property
    def free(self) -> NDArray[np.bool_]:
        return self.problem.dofmap.free

    def step(self, x: NDArray[np.float64], dy: NDArray[np.float64], alpha: float) -> NDArray[np.float64]:
        """x + α dy with the valve rings' masters retracted (:meth:`~..fem.dofmap.DofMap.step`)."""
        return self.problem.dofmap.step(x, dy, alpha)

    def volumes(self, x: NDArray[np.float64], gradient: bool = False):
        """Cavity volumes (k,) in mm³ at full unknowns x; with ``gradient`` also G (n_dofs, k)."""
        dm = self.problem.dofmap
        loc = dm.gather(x)
        E = loc.shape[0]
        xe = self.problem.space.X + loc[:, :192].reshape(E, 64, 3)
        V = np.empty(len(self.plans))
        local = self._local_plans()
        if not gradient:
            for k, (els, plan) in enumerate(local):
                V[k] = cavity_volume(plan, xe[els])
            return V
        G = np.empty((dm.n_dofs, len(self.plans)))
        for k, (els, plan) in enumerate(local):
            V[k], gX = cavity_volume(plan, xe[els], gradient=True)
            Re = np.zeros((els.size, loc.shape[1]))
            Re[:, :192] = gX.reshape(els.size, 192)
            G[:, k] = dm.vector(Re, els)  # Tᵀ dV/dX: the element map's transpose
        return V, G

    def _local_plans(self) -> list:
        """Each cavity's elements and its plan on them alone: the volume, its gradient and the
        scatter then touch the cavity's wall elements instead of every element (a four-chamber
        evaluation spent 3/4 of its time in the four volume gradients over all 230 elements).
        The same sums in the same order (the other elements only added zeros)."""
        if self._local is None:
            out = []
            for plan in self.plans:
                els = np.unique(np.concatenate([plan.face_el, plan.edge_el, plan.sample_el]))
                renum = {int(e): i for i, e in enumerate(els)}

                def idx(a, _r=renum):
                    return np.array([_r[int(e)] for e in a], dtype=np.int64)

                sub = dataclasses.replace(
                    plan, face_el=idx(plan.face_el), edge_el=idx(plan.edge_el), sample_el=idx(plan.sample_el)
                )
                out.append((els, compact_cavity(sub)))
            self._local = out
        return self._local

    def evaluate(self, x, P, with_tangent=True) -> BodyEvaluation:
        from .problem import evaluate

        ev = evaluate(
            self.problem,
            x,
            1.0,
            with_tangent,
            pressure_values={name: float(p) for name, p in zip(self.loads, P, strict=True)},
            load_vectors=True,
        )
        free = self.free
        V, G = self.volumes(x, gradient=True)
        assert ev.load_vectors is not None  # asked for above (load_vectors=True)
        B = np.column_stack([ev.load_vectors[name][free] for name in self.loads])
        return BodyEvaluation(ev.residual[free], ev.tangent, B, V, G[free], ev.min_J)


@dataclass
class ElastanceBody:
    """Surrogate chambers p = E (V − V0) pushed through the coupling (physiology.md §3.1, §3.4).

    Unknowns y = V (mm³, one per chamber); residual R = E (V − V0) − P (kPa); so K = E,
    B = −1, the cavity volume is y itself (G = 1). ``elastance`` (kPa/mm³) and ``v0`` (mm³)
    are per chamber and set by the caller for t_{n+1} before each step.
    """

    elastance: NDArray[np.float64]
    v0: NDArray[np.float64]

    @property
    def free(self) -> NDArray[np.bool_]:
        return np.ones(self.v0.size, dtype=bool)

    def step(self, x: NDArray[np.float64], dy: NDArray[np.float64], alpha: float) -> NDArray[np.float64]:
        return x + alpha * dy

    def evaluate(self, x, P, with_tangent=True) -> BodyEvaluation:
        k = self.v0.size
        R = self.elastance * (x - self.v0) - P
        K = sp.csr_matrix(np.diag(self.elastance)) if with_tangent else None
        return BodyEvaluation(R, K, -np.eye(k), x.copy(), np.eye(k), np.ones(1))


def fe_body(problem, cavities: dict[str, tuple[str, NDArray[np.int64]]], elements) -> FEBody:
    """An :class:`FEBody` from {chamber: (pressure load name, face set (k, 2))} (insertion order)."""
    names = list(cavities)
    return FEBody(
        problem,
        [cavities[c][0] for c in names],
        [cavity_plan(elements, cavities[c][1]) for c in names],
    )
