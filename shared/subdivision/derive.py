"""Control mesh → cubic-Hermite mesh: the pipeline of §4.6.

1. classify nodes and curves (:mod:`.classify`); 2. subdivide ``levels`` times (:mod:`.refine`)
and, for V1 points, regularise (:mod:`.regularise`);
3. fit element DOFs to each element's lattice (:mod:`.fit`); 4. project at extraordinary nodes
(:mod:`.extraordinary`); 5. reconcile ordinary nodes (:mod:`.reconcile`); 6. ensemble maps at
extraordinary nodes; 7. emit the global parameters and the local-to-global map; 8. quality.

:func:`derive` gives a :class:`~shared.documents.mesh_document.MeshDocument` (hex control meshes),
:func:`derive_surface` a :class:`~.hermite_surface.HermiteSurface` (quad control meshes); both
carry the control mesh's sets, which keep their meaning because the Hermite mesh has the same
nodes and elements. :func:`derive_hermite` returns every intermediate, for tests and tools.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import LABEL_CODE, MeshDocument
from ..numerics.local_to_global import ElementMap
from .classify import Exterior, Lines, element_lines, exterior
from .control_mesh import ControlMesh
from .extraordinary import EnsembleFrames, ensemble_coefficients, project_extraordinary
from .fit import fit_elements
from .hermite_surface import HermiteSurface
from .keys import lookup_rows, sorted_rows
from .orient import orient
from .quality import QualityReport, g1_summary, scaled_jacobians
from .reconcile import Reconciled, crease_versions, reconcile
from .refine import REGULARISE_SWEEPS, Subdivision, feature_curves, regularised, subdivide

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
EV_LABELS = np.array([LABEL_CODE[n] for n in ("x", "g1", "g2", "g3")], dtype=np.int64)


@dataclass(frozen=True)
class Derivation:
    """Everything the pipeline computed (see the module docstring)."""

    control: ControlMesh
    subdivision: Subdivision
    lines: Lines
    exterior: Exterior
    curves: IntArray
    fitted: FloatArray  # (E, 2^D, 2^D, 3) raw per-element fit
    element_dofs: FloatArray  # final element DOFs, same shape
    frames: EnsembleFrames
    reconciled: Reconciled
    ensemble: FloatArray  # m (E, 2^D, 2^D, 3)
    parameters: FloatArray
    parameter_node: IntArray
    parameter_label: IntArray
    parameter_version: IntArray
    element_map: ElementMap
    reoriented: IntArray  # control elements whose local numbering was reflected (see .orient)
    timings: dict[str, float]

    @property
    def dim(self) -> int:
        return self.control.dim

    def element_values(self, parameters: FloatArray | None = None) -> FloatArray:
        """Element values (E, 4**D, 3) in the MeshDocument layout ``a = node * 2**D + slot``."""
        par = self.parameters if parameters is None else parameters
        nv = 4**self.dim
        E = self.control.n_elements
        flat = np.asarray(par, dtype=np.float64).reshape(par.shape[0], -1)
        out = np.empty((E * nv, flat.shape[1]))
        for c in range(flat.shape[1]):
            out[:, c] = np.bincount(
                self.element_map.rows,
                weights=self.element_map.weights * flat[self.element_map.params, c],
                minlength=E * nv,
            )
        return out.reshape(E, nv, *np.shape(par)[1:])


def derive_hermite(
    control: ControlMesh,
    *,
    levels: int = 2,
    cross_derivatives: str = "derived",
    scheme: str = "auto",
    min_block: int = 2,
    regularise_sweeps: int | None = None,
) -> Derivation:
    """Run the pipeline; see :func:`derive` for the parameters."""
    if levels < 2:
        raise DocumentError("levels", f"deriving Hermite DOFs needs at least 2 levels, got {levels}")
    t: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        t[name] = now - clock
        clock = now

    control, reoriented = orient(control)
    cells = control.cells
    n = control.n_nodes
    lines = element_lines(cells, n)
    ext = exterior(cells, lines)
    curves = feature_curves(control, ext)
    lap("classify")
    sub = regularised(
        subdivide(control, levels, scheme, min_block),
        REGULARISE_SWEEPS if regularise_sweeps is None else regularise_sweeps,
    )
    lap("subdivide")
    fitted = fit_elements(sub.points, sub.lattice, levels)
    lap("fit")
    X, frames = project_extraordinary(fitted, cells, control.nodes, lines, ext, curves)
    lap("project")
    crease_ids = (
        lookup_rows(lines.edges, sorted_rows(control.crease_edges))
        if control.crease_edges.size
        else np.zeros(0, dtype=np.int64)
    )
    X, rec = reconcile(X, cells, control.nodes, lines, crease_versions(cells, lines, crease_ids))
    lap("reconcile")
    m, X = ensemble_coefficients(X, cells, frames, cross_derivatives)
    lap("ensemble")
    params, pnode, plabel, pversion, emap = _assemble(control, lines, rec, frames, m)
    finite = np.isfinite(params).all(axis=1)
    if not finite.all() or not np.isfinite(emap.weights).all():
        # a zero scale factor (an element collapsed to a point) leaves 0/0 in the cross derivatives
        where = np.flatnonzero(~finite)
        bad = (
            int(pnode[where[0]])
            if where.size
            else int(cells.reshape(-1)[emap.rows[~np.isfinite(emap.weights)][0] // cells.shape[1]])
        )
        raise DocumentError(
            f"nodes[{bad}]",
            "degenerate control mesh near this node (coincident nodes or a "
            "zero-length edge): its derivatives are undefined",
        )
    lap("assemble")
    return Derivation(
        control=control,
        subdivision=sub,
        lines=lines,
        exterior=ext,
        curves=curves,
        fitted=fitted,
        element_dofs=X,
        frames=frames,
        reconciled=rec,
        ensemble=m,
        parameters=params,
        parameter_node=pnode,
        parameter_label=plabel,
        parameter_version=pversion,
        element_map=emap,
        reoriented=reoriented,
        timings=t,
    )


def _assemble(
    control: ControlMesh, lines: Lines, rec: Reconciled, frames: EnsembleFrames, m: FloatArray
) -> tuple[FloatArray, IntArray, IntArray, IntArray, ElementMap]:
    """Global parameters (ordinary rows from ``rec``, then x, g1..g3 per EV) and the COO map."""
    cells = control.cells
    E, nc = cells.shape
    ev = frames.nodes
    n_o = rec.values.shape[0]
    first_ev = n_o + 4 * np.arange(ev.size)
    ev_rows = np.concatenate([control.nodes[ev][:, None, :], np.transpose(frames.frames, (0, 2, 1))], axis=1)
    params = np.vstack([rec.values, ev_rows.reshape(-1, 3)])
    pnode = np.concatenate([rec.param_node, np.repeat(ev, 4)])
    plabel = np.concatenate([rec.param_label, np.tile(EV_LABELS, ev.size)])
    pversion = np.concatenate([rec.param_version, np.zeros(4 * ev.size, dtype=np.int64)])
    # parameters sorted by node, then label and version: the document's natural order
    order = np.lexsort((pversion, plabel, pnode))
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)

    base = (np.arange(E)[:, None] * nc + np.arange(nc)[None, :]) * nc  # (E, nc) first row of each corner
    rows, cols, wts = [], [], []
    e_o, c_o = np.nonzero(lines.ordinary[cells])
    rows.append((base[e_o, c_o][:, None] + np.arange(nc)[None, :]).reshape(-1))
    cols.append(rec.index[e_o, c_o].reshape(-1))
    wts.append(rec.weight[e_o, c_o].reshape(-1))
    where = np.full(control.n_nodes, -1, dtype=np.int64)
    where[ev] = np.arange(ev.size)
    e_x, c_x = np.nonzero(~lines.ordinary[cells])
    f_x = first_ev[where[cells[e_x, c_x]]]
    rows.append(base[e_x, c_x])
    cols.append(f_x)
    wts.append(np.ones(e_x.size))
    for j in range(3):
        w = m[e_x, c_x, 1:, j]  # (k, nc-1)
        r = base[e_x, c_x][:, None] + np.arange(1, nc)[None, :]
        nz = w != 0.0
        rows.append(r[nz])
        cols.append(np.broadcast_to(f_x[:, None] + 1 + j, w.shape)[nz])
        wts.append(w[nz])
    emap = ElementMap(
        rows=np.concatenate(rows).astype(np.int64),
        params=rank[np.concatenate(cols)].astype(np.int64),
        weights=np.concatenate(wts),
    )
    return params[order], pnode[order], plabel[order], pversion[order], emap


def quality_report(d: Derivation) -> QualityReport:
    """The §5 quality figures of a derivation."""
    clock = time.perf_counter()
    X = d.element_values()
    if d.dim == 3:
        smin, smean = scaled_jacobians(X)
    else:
        smin = smean = np.zeros(0)
    g = g1_summary(X, d.exterior, d.curves, d.lines.ordinary)
    timings = dict(d.timings)
    timings["quality"] = time.perf_counter() - clock
    return QualityReport(
        n_nodes=d.control.n_nodes,
        n_elements=d.control.n_elements,
        n_extraordinary=int(d.frames.nodes.size),
        scheme=d.subdivision.scheme,
        levels=d.subdivision.levels,
        min_scaled_jacobian=smin,
        mean_scaled_jacobian=smean,
        inverted=[int(i) for i in np.flatnonzero(smin <= 0)],
        skewed=[int(i) for i in np.flatnonzero((smin > 0) & (smin < 0.1))],
        g1_ordinary_max_deg=g[0],
        g1_ordinary_mean_deg=g[1],
        n_ordinary_edges=g[2],
        g1_extraordinary_max_deg=g[3],
        g1_extraordinary_mean_deg=g[4],
        n_extraordinary_edges=g[5],
        arc_length_iterations=d.reconciled.iterations,
        timings_s=timings,
    )


def _metadata(d: Derivation, cross: str) -> dict[str, Any]:
    meta = {k: v for k, v in d.control.metadata.items() if k in ("template", "source_digest")}
    meta.update(
        {
            "generator": "hermite-heart derive",
            "control_digest": d.control.digest(),
            "levels": d.subdivision.levels,
            "scheme": d.subdivision.scheme,
            "cross_derivatives": cross,
        }
    )
    if d.reoriented.size:
        meta["reoriented_elements"] = d.reoriented.tolist()
    region = d.subdivision.region
    if region is not None:  # hybrid: how the mesh was split (§3.5)
        meta["layered_blocks"] = int(region.max()) + 1 if region.size else 0
        meta["junction_elements"] = np.flatnonzero(region < 0).tolist()
    return meta


def derive(
    control: ControlMesh,
    *,
    levels: int = 2,
    cross_derivatives: str = "derived",
    scheme: str = "auto",
    min_block: int = 2,
    regularise_sweeps: int | None = None,
) -> tuple[MeshDocument, QualityReport]:
    """Derive the tricubic-Hermite mesh of a hex control mesh.

    Parameters
    ----------
    control : ControlMesh
        With hexes.
    levels : int
        Subdivision levels before the fit (>= 2; the fit samples xi = 0, 1/4, 3/4, 1, which are
        the same lattice points at any level >= 2, so more levels only change V1's interior).
    cross_derivatives : {"derived", "zero"}
        Cross derivatives at extraordinary nodes (§2.5).
    scheme : {"auto", "layered", "hybrid", "linear"}
        Volumetric scheme (§3.5; see :func:`.refine.subdivide`).
    min_block : int
        Hybrid scheme: the smallest layered block refined by V2.
    regularise_sweeps : int, optional
        V1 step 4 (:mod:`.regularise`); default ``REGULARISE_SWEEPS``, 0 turns it off.

    Returns
    -------
    MeshDocument, QualityReport
    """
    if control.dim != 3:
        raise DocumentError("hexes", "derive needs a hex control mesh; use derive_surface for quads")
    d = derive_hermite(
        control,
        levels=levels,
        cross_derivatives=cross_derivatives,
        scheme=scheme,
        min_block=min_block,
        regularise_sweeps=regularise_sweeps,
    )
    report = quality_report(d)
    control = d.control  # oriented: reflected elements have their new local numbering
    doc = MeshDocument(
        n_nodes=control.n_nodes,
        parameters=d.parameters,
        parameter_node=d.parameter_node,
        parameter_label=d.parameter_label,
        parameter_version=d.parameter_version,
        elements=control.hexes,
        element_map=d.element_map,
        node_sets=dict(control.node_sets),
        face_sets=dict(control.face_sets),
        element_sets=dict(control.element_sets),
        cavities=dict(control.cavities),
        metadata=_metadata(d, cross_derivatives),
    )
    return doc, report


def derive_surface(
    control: ControlMesh, *, levels: int = 2, cross_derivatives: str = "derived"
) -> tuple[HermiteSurface, QualityReport]:
    """Derive the bicubic-Hermite surface of a quad control mesh (see :func:`derive`)."""
    if control.dim != 2:
        raise DocumentError("quads", "derive_surface needs a quad control mesh")
    d = derive_hermite(control, levels=levels, cross_derivatives=cross_derivatives)
    report = quality_report(d)
    control = d.control
    surf = HermiteSurface(
        n_nodes=control.n_nodes,
        parameters=d.parameters,
        parameter_node=d.parameter_node,
        parameter_label=d.parameter_label,
        parameter_version=d.parameter_version,
        elements=control.quads,
        map_rows=d.element_map.rows,
        map_params=d.element_map.params,
        map_weights=d.element_map.weights,
        node_sets=dict(control.node_sets),
        element_sets=dict(control.element_sets),
        metadata=_metadata(d, cross_derivatives),
    )
    return surf, report
