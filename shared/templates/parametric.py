"""Tricubic-Hermite meshes of analytic maps x(v, eta, t), with collapsed poles.

A template is an analytic map from three parametric coordinates to space (for the LV:
circumferential angle, apex-to-base position, endo-to-epi position). Evaluating it on
:class:`shared.numerics.jets.Jet` numbers gives the exact value and the seven mixed derivatives of
every grid node, i.e. every tricubic-Hermite DOF, with no fitting error.

Ordinary nodes store derivatives with respect to arc length (unit first derivatives) and
element scale factors ``S_i = Delta p_i * |dx/dp_i|`` (node-based, so the field is C1;
``../shared/docs/hermite-subdivision.md`` §1.3, the arithmetic-mean choice).

Poles (a row of the grid where the map collapses a whole ring of v to one point, the LV
apex) become *collapsed nodes*: one global node with a position and three ensemble
derivatives ``g_1..g_3`` (initially the Cartesian axes), and every element meeting it
maps its local derivatives to them with coefficients ``m[e, b, j] = e_j . X^e_b`` (§2.3 with
Q = I). That is the same linear machinery as at extraordinary nodes. Why this rather than
an extraordinary-node cap: it keeps the template's analytic parameterisation (and its
exact derivatives) right up to the apex, reproduces the reference exactly (Q Q^T = I), is
affine-exact (the patch test holds at the apex) and is G1 at the apex by construction; the
only price is the classical degenerate xi1 direction there, which Gauss points never touch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..documents.mesh_document import LABEL_CODE
from ..numerics.jets import Jet
from ..numerics.local_to_global import ElementMap

Mapping = Callable[[Jet, Jet, Jet], tuple[Jet, Jet, Jet]]


@dataclass(frozen=True)
class ParametricMesh:
    """Core arrays of a mesh built from a parametric map, plus its grid bookkeeping.

    Attributes
    ----------
    n_nodes, parameters, parameter_node, parameter_label, parameter_version, elements,
    element_map :
        As in :class:`shared.documents.mesh_document.MeshDocument`.
    element_grid : ndarray, shape (E, 3)
        Grid index (i, j, k) of each element's first corner.
    node_grid : ndarray, shape (n_v_nodes, n_eta_nodes, n_t_nodes)
        Global node of each grid point (poles share one node per t).
    """

    n_nodes: int
    parameters: NDArray[np.float64]
    parameter_node: NDArray[np.int64]
    parameter_label: NDArray[np.int64]
    parameter_version: NDArray[np.int64]
    elements: NDArray[np.int64]
    element_map: ElementMap
    element_grid: NDArray[np.int64]
    node_grid: NDArray[np.int64]


def _jets_at(
    mapping: Mapping, v: NDArray[np.float64], eta: NDArray[np.float64], t: NDArray[np.float64]
) -> NDArray[np.float64]:
    """All 8 slot derivatives of the map at points, shape (8, n, 3)."""
    x, y, z = mapping(Jet.variable(v, 0), Jet.variable(eta, 1), Jet.variable(t, 2))
    return np.stack([x.c, y.c, z.c], axis=-1)


def build_parametric_mesh(
    mapping: Mapping,
    v_nodes: NDArray[np.float64],
    eta_nodes: NDArray[np.float64],
    t_nodes: NDArray[np.float64],
    *,
    periodic_v: bool,
    collapse: tuple[bool, bool] = (False, False),
) -> ParametricMesh:
    """Build a tricubic-Hermite mesh of ``mapping`` on a tensor grid.

    Parameters
    ----------
    mapping : callable
        ``(v, eta, t) -> (x, y, z)`` written with jet arithmetic (:mod:`shared.numerics.jets`), mm.
        Must be right-handed: ``det d(x,y,z)/d(v,eta,t) > 0``.
    v_nodes, eta_nodes, t_nodes : ndarray
        Increasing grid coordinates. For ``periodic_v`` the last v value is the first
        plus the period and names the same nodes.
    periodic_v : bool
    collapse : (bool, bool)
        Whether the rows ``eta = eta_nodes[0]`` / ``eta_nodes[-1]`` are poles.
    """
    nv, ne, nt = len(v_nodes) - 1, len(eta_nodes) - 1, len(t_nodes) - 1
    nvn = nv if periodic_v else nv + 1  # distinct v node columns
    # ---- global node numbering
    node_grid = np.empty((nv + 1, ne + 1, nt + 1), dtype=np.int64)
    is_pole_row = np.zeros(ne + 1, dtype=bool)
    is_pole_row[0], is_pole_row[-1] = collapse
    count = 0
    for k in range(nt + 1):
        for j in range(ne + 1):
            if is_pole_row[j]:
                node_grid[:, j, k] = count
                count += 1
            else:
                node_grid[:nvn, j, k] = count + np.arange(nvn)
                count += nvn
    if periodic_v:
        node_grid[nv] = node_grid[0]
    n_nodes = count

    # ---- nodal derivatives with respect to the parameters, at every grid point
    V, H, T = np.meshgrid(v_nodes, eta_nodes, t_nodes, indexing="ij")
    D = _jets_at(mapping, V.reshape(-1), H.reshape(-1), T.reshape(-1))
    D = D.reshape(8, nv + 1, ne + 1, nt + 1, 3)

    # ---- global parameters
    par_rows: list[NDArray[np.float64]] = []
    par_node: list[NDArray[np.int64]] = []
    par_label: list[NDArray[np.int64]] = []
    first_param = np.empty(n_nodes, dtype=np.int64)  # index of the node's first parameter
    norms = np.ones((n_nodes, 3))  # |dx/dp_i| at ordinary nodes
    seen = np.zeros(n_nodes, dtype=bool)
    offset = 0
    for k in range(nt + 1):
        for j in range(ne + 1):
            for i in range(nvn if not is_pole_row[j] else 1):
                node = node_grid[i, j, k]
                if seen[node]:
                    continue
                seen[node] = True
                first_param[node] = offset
                d = D[:, i, j, k]
                if is_pole_row[j]:
                    par_rows.append(np.vstack([d[0], np.eye(3)]))
                    par_label.append(np.array([LABEL_CODE[n] for n in ("x", "g1", "g2", "g3")]))
                    par_node.append(np.full(4, node))
                    offset += 4
                else:
                    n = np.linalg.norm(d[[1, 2, 4]], axis=1)
                    if np.any(n <= 0):
                        raise ValueError(f"degenerate map at grid point {(i, j, k)} outside a pole row")
                    norms[node] = n
                    scale = np.array([np.prod(n[[a for a in range(3) if (b >> a) & 1]]) for b in range(8)])
                    par_rows.append(d / scale[:, None])
                    par_label.append(np.arange(8))
                    par_node.append(np.full(8, node))
                    offset += 8
    parameters = np.vstack(par_rows)
    parameter_node = np.concatenate(par_node)
    parameter_label = np.concatenate(par_label)

    # ---- elements and their map
    ei, ej, ek = np.meshgrid(np.arange(nv), np.arange(ne), np.arange(nt), indexing="ij")
    grid = np.stack([ei.reshape(-1), ej.reshape(-1), ek.reshape(-1)], axis=1)
    order = np.lexsort((grid[:, 0], grid[:, 1], grid[:, 2]))  # i fastest, then j, then k
    grid = grid[order]
    E = grid.shape[0]
    corners = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)])
    gi = grid[:, None, :] + corners[None]  # (E, 8, 3)
    elements = node_grid[gi[..., 0], gi[..., 1], gi[..., 2]]
    delta = np.stack(
        [np.diff(v_nodes)[grid[:, 0]], np.diff(eta_nodes)[grid[:, 1]], np.diff(t_nodes)[grid[:, 2]]], axis=1
    )  # (E, 3)
    slot_scale = np.ones((E, 8))
    for b in range(8):
        for a in range(3):
            if (b >> a) & 1:
                slot_scale[:, b] *= delta[:, a]
    # element values X^e_{c,b} = D_b(corner) * prod(delta): (E, 8 nodes, 8 slots, 3)
    Xe = np.moveaxis(D[:, gi[..., 0], gi[..., 1], gi[..., 2]], 0, 2) * slot_scale[:, None, :, None]

    rows, cols, wts = [], [], []
    base_rows = (
        np.arange(E)[:, None, None] * 64 + np.arange(8)[None, :, None] * 8 + np.arange(8)[None, None, :]
    )
    pole = is_pole_row[gi[..., 1]]  # (E, 8)
    # ordinary local nodes: one term per slot
    e_o, c_o = np.nonzero(~pole)
    nodes_o = elements[e_o, c_o]
    nslot = norms[nodes_o]  # (k, 3)
    node_scale = np.ones((len(e_o), 8))
    for b in range(8):
        for a in range(3):
            if (b >> a) & 1:
                node_scale[:, b] *= nslot[:, a]
    rows.append(base_rows[e_o, c_o].reshape(-1))
    cols.append((first_param[nodes_o][:, None] + np.arange(8)).reshape(-1))
    wts.append((slot_scale[e_o] * node_scale).reshape(-1))
    # collapsed local nodes: position + ensemble sums
    e_p, c_p = np.nonzero(pole)
    nodes_p = elements[e_p, c_p]
    rows.append(base_rows[e_p, c_p, 0])
    cols.append(first_param[nodes_p])
    wts.append(np.ones(len(e_p)))
    m = Xe[e_p, c_p]  # (k, 8, 3): m[b, j] = e_j . X^e_b
    for b in range(1, 8):
        for jj in range(3):
            w = m[:, b, jj]
            nz = np.abs(w) > 0
            rows.append(base_rows[e_p, c_p, b][nz])
            cols.append(first_param[nodes_p][nz] + 1 + jj)
            wts.append(w[nz])
    element_map = ElementMap(
        rows=np.concatenate(rows).astype(np.int64),
        params=np.concatenate(cols).astype(np.int64),
        weights=np.concatenate(wts),
    )
    return ParametricMesh(
        n_nodes=n_nodes,
        parameters=parameters,
        parameter_node=parameter_node.astype(np.int64),
        parameter_label=parameter_label.astype(np.int64),
        parameter_version=np.zeros(len(parameter_node), dtype=np.int64),
        elements=elements.astype(np.int64),
        element_map=element_map,
        element_grid=grid,
        node_grid=node_grid,
    )
