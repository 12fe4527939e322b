"""The quality report of a derived mesh (§5 T10–T12, T18).

* scaled Jacobian ``det J / (|J_1| |J_2| |J_3|)`` per element at the 4 x 4 x 4 Gauss points
  (min and mean); elements with min <= 0 are *inverted*, with min < 0.1 *skewed* (T18);
* G1 mismatch: the angle between the normals of the two exterior faces along every exterior
  edge inside a smooth patch (not across a ridge or crease), at 11 points per edge, split into
  edges whose two ends are ordinary (exactly 0 in theory, T10) and edges touching an
  extraordinary node (bounded, T12–T13).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..numerics.geometry import at_reference_points
from ..numerics.quadrature import gauss_tensor
from ..numerics.topology import FACE_AXES, FACE_NORMAL_SIGN, face_xi
from ..numerics.tricubic import tensor_basis
from .classify import Exterior
from .keys import lookup_rows, quad_sides, sorted_rows, unique_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
SKEWED_BELOW = 0.1


@dataclass(frozen=True)
class QualityReport:
    """Quality of a derived Hermite mesh; :meth:`to_dict` is JSON-ready, :meth:`format_text` prints."""

    n_nodes: int
    n_elements: int
    n_extraordinary: int
    scheme: str
    levels: int
    min_scaled_jacobian: FloatArray
    mean_scaled_jacobian: FloatArray
    inverted: list[int]
    skewed: list[int]
    g1_ordinary_max_deg: float
    g1_ordinary_mean_deg: float
    g1_extraordinary_max_deg: float
    g1_extraordinary_mean_deg: float
    n_ordinary_edges: int
    n_extraordinary_edges: int
    arc_length_iterations: int
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """No inverted element (T18)."""
        return not self.inverted

    def to_dict(self) -> dict[str, Any]:
        sj = self.min_scaled_jacobian
        return {
            "n_nodes": self.n_nodes,
            "n_elements": self.n_elements,
            "n_extraordinary": self.n_extraordinary,
            "scheme": self.scheme,
            "levels": self.levels,
            "scaled_jacobian": {
                "min": float(sj.min()) if sj.size else None,
                "mean": float(self.mean_scaled_jacobian.mean()) if sj.size else None,
                "per_element_min": sj.tolist(),
                "per_element_mean": self.mean_scaled_jacobian.tolist(),
            },
            "inverted": list(self.inverted),
            "skewed": list(self.skewed),
            "g1_mismatch_deg": {
                "ordinary": {
                    "max": self.g1_ordinary_max_deg,
                    "mean": self.g1_ordinary_mean_deg,
                    "edges": self.n_ordinary_edges,
                },
                "extraordinary": {
                    "max": self.g1_extraordinary_max_deg,
                    "mean": self.g1_extraordinary_mean_deg,
                    "edges": self.n_extraordinary_edges,
                },
            },
            "arc_length_iterations": self.arc_length_iterations,
            "timings_s": dict(self.timings_s),
        }

    def format_text(self) -> str:
        sj = self.min_scaled_jacobian
        lines = [
            f"derived {self.n_elements} elements, {self.n_nodes} nodes "
            f"({self.n_extraordinary} extraordinary), scheme {self.scheme}, {self.levels} levels",
        ]
        if sj.size:
            lines.append(f"scaled Jacobian: min {sj.min():.4f}, mean {self.mean_scaled_jacobian.mean():.4f}")
            lines.append(f"inverted elements: {self.inverted or 'none'}")
            lines.append(f"skewed elements (min scaled Jacobian < {SKEWED_BELOW}): {self.skewed or 'none'}")
        lines.append(
            f"G1 mismatch, ordinary edges: max {self.g1_ordinary_max_deg:.3g} deg, mean "
            f"{self.g1_ordinary_mean_deg:.3g} deg ({self.n_ordinary_edges} edges)"
        )
        lines.append(
            f"G1 mismatch, extraordinary edges: max {self.g1_extraordinary_max_deg:.3g} deg, mean "
            f"{self.g1_extraordinary_mean_deg:.3g} deg ({self.n_extraordinary_edges} edges)"
        )
        if self.timings_s:
            lines.append("time: " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in self.timings_s.items()))
        return "\n".join(lines)


def scaled_jacobians(X: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Min and mean scaled Jacobian per element at 4 x 4 x 4 Gauss points, shapes (E,), (E,)."""
    quad = gauss_tensor(4)
    _, J = at_reference_points(X, quad.points)  # (E, q, 3, 3), J[..., a, i] = dx_a / dxi_i
    det = np.linalg.det(J)
    norms = np.linalg.norm(J, axis=2).prod(axis=-1)
    sj = det / np.where(norms > 0, norms, 1.0)
    return sj.min(axis=1), sj.mean(axis=1)


def boundary_points(n: int = 9) -> FloatArray:
    """Reference points on the faces and edges of the unit cube, corners excluded, shape (q, 3).

    An ``n`` x ``n`` lattice on each face (duplicates on shared edges removed), without the 8
    corners: at a corner the Jacobian is the three nodal derivatives themselves, and where a sheet's
    insertion line ends on the wall (the RV's two lower ends, the RA's upper ones) two of them are
    collinear by construction (the wall element's corner lies on a straight surface line), so the
    scaled Jacobian is exactly 0 there in every four-chamber template, idealised and human.
    """
    s = np.linspace(0.0, 1.0, n)
    g = np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3)
    on_face = np.any((g == 0.0) | (g == 1.0), axis=1)
    corner = np.all((g == 0.0) | (g == 1.0), axis=1)
    return g[on_face & ~corner]


def boundary_scaled_jacobians(X: FloatArray, n: int = 9) -> FloatArray:
    """Min scaled Jacobian per element over :func:`boundary_points` ``(n)``, shape (E,).

    The Gauss points of :func:`scaled_jacobians` lie inside the element, so an element can pass
    there and still fold along a face or an edge (det J < 0 on the boundary only): a sliver on the
    mesh's surface that the solve never samples but a render shows. ``X``: (E, 64, 3) element values.
    """
    _, J = at_reference_points(X, boundary_points(n))  # (E, q, 3, 3)
    det = np.linalg.det(J)
    norms = np.linalg.norm(J, axis=2).prod(axis=-1)
    return np.asarray((det / np.where(norms > 0, norms, 1.0)).min(axis=1))


def _edge_gradients(X: FloatArray, el: IntArray, ca: IntArray, cb: IntArray, samples: int) -> FloatArray:
    """xi-gradients at ``samples`` points from local corner ca to cb of elements ``el``, (k, samples, 3, D).

    The corners differ in one bit (an element edge), so every sample is one of a few fixed
    reference points: the basis is evaluated once per element edge and orientation.
    """
    dim = 3 if X.shape[1] == 64 else 2
    s = np.linspace(0.0, 1.0, samples)
    out = np.empty((el.size, samples, 3, dim))
    lo = np.minimum(ca, cb)
    axis = np.log2(ca ^ cb).astype(np.int64)
    for c0 in np.unique(lo):
        for i in range(dim):
            sel = np.flatnonzero((lo == c0) & (axis == i))
            if sel.size == 0:
                continue
            xi = np.tile([(c0 >> j) & 1 for j in range(dim)], (samples, 1)).astype(float)
            xi[:, i] = s
            Xe = X[el[sel]].transpose(0, 2, 1)  # (k, 3, 4**D)
            for d in range(dim):
                order = [0] * dim
                order[d] = 1
                dphi = tensor_basis(xi, order)  # (samples, 4**D)
                g = Xe @ dphi.T  # (k, 3, samples)
                flip = ca[sel] > cb[sel]
                g[flip] = g[flip][:, :, ::-1]
                out[sel, :, :, d] = g.transpose(0, 2, 1)
    return out


def edge_normal_angles(
    X: FloatArray, ext: Exterior, curves: IntArray, samples: int = 11
) -> tuple[IntArray, FloatArray]:
    """Normal angle (degrees) along every exterior edge inside a patch.

    Returns
    -------
    edges : ndarray of int, shape (k, 2)
    angles : ndarray, shape (k, samples)
    """
    dim = 2 if ext.faces[0, 1] < 0 else 3
    sides = quad_sides(ext.quads)
    sides_local = quad_sides(ext.corner_index)
    owner = np.repeat(np.arange(ext.quads.shape[0]), 4)
    first, inv, cnt = unique_rows(sorted_rows(sides))
    edges = sorted_rows(sides[first])
    keep = cnt == 2
    if curves.size:
        hit = lookup_rows(edges, sorted_rows(curves))
        keep[hit[hit >= 0]] = False
    order = np.argsort(inv, kind="stable")
    starts = np.searchsorted(inv[order], np.flatnonzero(keep))
    pair = np.stack([order[starts], order[starts + 1]], 1)  # rows into `sides`
    normals = []
    for k in (0, 1):
        row = pair[:, k]
        face = owner[row]
        lo_first = sides[row, 0] == edges[keep][:, 0]  # both faces sample from the lower node id
        ca = np.where(lo_first, sides_local[row, 0], sides_local[row, 1])
        cb = np.where(lo_first, sides_local[row, 1], sides_local[row, 0])
        g = _edge_gradients(X, ext.faces[face, 0], ca, cb, samples)  # (k, s, 3, D)
        if dim == 3:
            lf = ext.faces[face, 1]
            gp = np.take_along_axis(g, FACE_AXES[lf, 0][:, None, None, None], axis=3)[..., 0]
            gq = np.take_along_axis(g, FACE_AXES[lf, 1][:, None, None, None], axis=3)[..., 0]
            n = FACE_NORMAL_SIGN[lf][:, None, None] * np.cross(gp, gq)
        else:
            n = np.cross(g[..., 0], g[..., 1])
        normals.append(n)
    n1, n2 = normals
    ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(n1, n2), axis=-1), np.einsum("kij,kij->ki", n1, n2)))
    return edges[keep], ang


def g1_summary(
    X: FloatArray, ext: Exterior, curves: IntArray, ordinary: NDArray[np.bool_]
) -> tuple[float, float, int, float, float, int]:
    """(max, mean, count) of the per-edge max normal angle on ordinary, then extraordinary, edges."""
    edges, ang = edge_normal_angles(X, ext, curves)
    per_edge = ang.max(axis=1) if ang.size else np.zeros(0)
    both = ordinary[edges].all(axis=1) if edges.size else np.zeros(0, dtype=bool)
    out: list[float | int] = []
    for sel in (both, ~both):
        v = per_edge[sel]
        out += [float(v.max()) if v.size else 0.0, float(v.mean()) if v.size else 0.0, int(v.size)]
    return tuple(out)  # type: ignore[return-value]


def surface_points(X: FloatArray, ext: Exterior, n: int = 9) -> FloatArray:
    """Points on every exterior face at an n x n grid of face coordinates, shape (k, n*n, 3).

    ``X`` is (E, 64, 3) for hexes or (E, 16, 3) for a quad surface; faces as in ``ext``.
    """
    s = np.linspace(0.0, 1.0, n)
    st = np.stack(np.meshgrid(s, s, indexing="ij"), -1).reshape(-1, 2)
    out = np.empty((ext.faces.shape[0], n * n, 3))
    if X.shape[1] == 16:
        phi = tensor_basis(st)  # (n*n, 16)
        return np.einsum("qa,kac->kqc", phi, X[ext.faces[:, 0]])
    for lf in range(6):
        sel = np.flatnonzero(ext.faces[:, 1] == lf)
        if sel.size:
            phi = tensor_basis(face_xi(lf, st))
            out[sel] = np.einsum("qa,kac->kqc", phi, X[ext.faces[sel, 0]])
    return out
