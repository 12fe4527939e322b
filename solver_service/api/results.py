"""A finished job's result in each format the API serves: JSON, NPZ, VTU, XDMF, CSV.

The stored form is the solution document's NPZ encoding (shared.document_files); everything
else is derived on request. VTU goes through the lead's :func:`solver_service.export.export_mesh`;
the XDMF series is written here with meshio's XML data format, so one self-contained file can
be downloaded, or (``heavy=hdf5``, :func:`xdmf_hdf5`) as a zip of ``<id>.xdmf`` and ``<id>.h5``:
the light XML names datasets of the HDF5 file, which holds the points, the hexahedra and one
displacement array per step in binary. Temporary files get server-made names in a private
temporary directory; no client text reaches the filesystem.
"""

from __future__ import annotations

import csv
import io
import json
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import HTTPException

from shared.document_files import dumps_json, loads_npz
from shared.mesh_document import MeshDocument
from shared.solution_document import SolutionDocument

from ..jobs.store import Job, JobStore


def solution_bytes(store: JobStore, job: Job) -> bytes:
    path = store.result_path(job.id)
    if not path.exists():
        from .schemas import public_failure

        failure = public_failure(job.failure)
        why = f": {failure.get('message') or failure.get('reason')}" if failure else ""
        raise HTTPException(404, f"simulation {job.id} is {job.state} and has no result{why}")
    return path.read_bytes()


def as_json(blob: bytes) -> bytes:
    return dumps_json(loads_npz(blob)).encode()


def _documents(store: JobStore, job: Job) -> tuple[MeshDocument, SolutionDocument]:
    solution = SolutionDocument.from_dict(loads_npz(solution_bytes(store, job)))
    if solution.n_steps == 0:
        raise HTTPException(409, f"simulation {job.id} has no converged load step to export")
    request = json.loads(store.request_path(job.id).read_bytes())
    return MeshDocument.from_dict(request["mesh"]), solution


def vtu(store: JobStore, job: Job, resolution: int) -> bytes:
    """The last converged state, sampled ``resolution`` times per element edge."""
    from ..export import export_mesh

    mesh, solution = _documents(store, job)
    with tempfile.TemporaryDirectory(prefix="hermite-heart-") as tmp:
        path = Path(tmp) / "result.vtu"
        export_mesh(mesh, path, resolution=resolution, parameters=solution.parameters[-1])
        return path.read_bytes()


def _sampler(sampling: Any, resolution: int) -> Callable[[np.ndarray], np.ndarray]:
    """``X (E, 64, 3) -> positions (N, 3)`` at the welded samples, the basis evaluated once.

    Every sample sits on the (n+1)^3 lattice of its element, so the 64 basis values come
    from one table of (n+1)^3 rows instead of a basis (and gradient) evaluation per sample
    per step, which was 97 % of an export (0.5 M samples at resolution 8, 2.2 s per step).
    """
    from shared.tricubic import tricubic_basis

    n = resolution
    s = np.linspace(0.0, 1.0, n + 1)
    g3, g2, g1 = np.meshgrid(s, s, s, indexing="ij")
    lattice = np.stack([g1.reshape(-1), g2.reshape(-1), g3.reshape(-1)], axis=1)  # xi1 fastest
    table = tricubic_basis(lattice)[0]  # (m, 64)
    ijk = np.rint(np.asarray(sampling.xi) * n).astype(np.int64)
    phi = table[ijk[:, 0] + (n + 1) * ijk[:, 1] + (n + 1) ** 2 * ijk[:, 2]]
    element = np.asarray(sampling.element)

    def positions(X: np.ndarray) -> np.ndarray:
        return np.einsum("ka,kac->kc", phi, X[element])

    return positions


def xdmf(store: JobStore, job: Job, resolution: int) -> bytes:
    """Every converged step as an XDMF time series (time = load fraction), data inline as XML."""
    import meshio

    from ..export import sample_volume

    mesh, solution = _documents(store, job)
    sampling = sample_volume(mesh, resolution)
    positions = _sampler(sampling, resolution)
    reference = positions(mesh.element_values())
    with tempfile.TemporaryDirectory(prefix="hermite-heart-") as tmp:
        path = Path(tmp) / "result.xdmf"
        with meshio.xdmf.TimeSeriesWriter(path, data_format="XML") as writer:
            writer.write_points_cells(reference, [("hexahedron", sampling.hexes)])
            for fraction, par in zip(solution.load_fraction, solution.parameters, strict=False):
                current = positions(mesh.element_values(par))
                writer.write_data(float(fraction), point_data={"displacement": current - reference})
        return path.read_bytes()


_XDMF_ITEM = (
    '<DataItem Dimensions="{dims}" NumberType="{kind}" Precision="8" Format="HDF">{h5}:/{name}</DataItem>'
)


def xdmf_hdf5(store: JobStore, job: Job, resolution: int) -> bytes:
    """Every converged step as XDMF with HDF5 heavy data: a zip of ``<id>.xdmf`` + ``<id>.h5``.

    Written with h5py directly (meshio's HDF writer puts the ``.h5`` file in the process's
    working directory, which a server must not do). One copy of the points and hexahedra;
    one ``displacement/<k>`` dataset (N, 3) float64 per step; ``Time`` = load fraction. The
    zip is stored uncompressed: float data barely deflates and the time goes into zlib.
    """
    import h5py

    from ..export import sample_volume

    mesh, solution = _documents(store, job)
    sampling = sample_volume(mesh, resolution)
    positions = _sampler(sampling, resolution)
    reference = positions(mesh.element_values())
    hexes = np.asarray(sampling.hexes, dtype=np.int64)
    h5name = f"{job.id}.h5"
    n, m = reference.shape[0], hexes.shape[0]
    grids = []
    with tempfile.TemporaryDirectory(prefix="hermite-heart-") as tmp:
        h5path = Path(tmp) / "result.h5"
        with h5py.File(h5path, "w") as h5:
            h5.create_dataset("mesh/points", data=reference)
            h5.create_dataset("mesh/hexahedra", data=hexes)
            for k, (fraction, par) in enumerate(
                zip(solution.load_fraction, solution.parameters, strict=False)
            ):
                current = positions(mesh.element_values(par))
                h5.create_dataset(f"displacement/{k}", data=current - reference)
                grids.append(
                    f'<Grid Name="step {k + 1}" GridType="Uniform"><Time Value="{float(fraction)!r}"/>'
                    f'<Topology TopologyType="Hexahedron" NumberOfElements="{m}">'
                    + _XDMF_ITEM.format(dims=f"{m} 8", kind="Int", h5=h5name, name="mesh/hexahedra")
                    + '</Topology><Geometry GeometryType="XYZ">'
                    + _XDMF_ITEM.format(dims=f"{n} 3", kind="Float", h5=h5name, name="mesh/points")
                    + '</Geometry><Attribute Name="displacement" AttributeType="Vector" Center="Node">'
                    + _XDMF_ITEM.format(dims=f"{n} 3", kind="Float", h5=h5name, name=f"displacement/{k}")
                    + "</Attribute></Grid>"
                )
        light = (
            '<?xml version="1.0"?>\n<Xdmf Version="3.0"><Domain>'
            '<Grid Name="TimeSeries" GridType="Collection" CollectionType="Temporal">\n'
            + "\n".join(grids)
            + "\n</Grid></Domain></Xdmf>\n"
        )
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_STORED) as zf:
            zf.writestr(f"{job.id}.xdmf", light)
            zf.write(h5path, h5name)
        return out.getvalue()


def series_csv(blob: bytes) -> str:
    """One row per converged load step: loads (kPa), cavity volumes (mm³), probe positions (mm)."""
    s = SolutionDocument.from_dict(loads_npz(blob))
    header = ["step", "load_fraction", "newton_iterations"]
    header += [f"load.{n}_kPa" for n in s.loads]
    header += [f"cavity_volume.{n}_mm3" for n in s.cavity_volumes]
    header += [f"probe.{n}.{c}_mm" for n in s.probes for c in "xyz"]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for k in range(s.n_steps):
        row: list[object] = [k + 1, repr(float(s.load_fraction[k])), int(s.newton_iterations[k])]
        row += [repr(float(v[k])) for v in s.loads.values()]
        row += [repr(float(v[k])) for v in s.cavity_volumes.values()]
        row += [repr(float(x)) for v in s.probes.values() for x in v[k]]
        w.writerow(row)
    return out.getvalue()


def sweep_csv(store: JobStore, jobs: list[Job], grid: dict[str, object]) -> str:
    """One row per job of a sweep: its grid values, state, and its last converged step."""
    summaries = []
    for job in jobs:
        path = store.result_path(job.id)
        s = SolutionDocument.from_dict(loads_npz(path.read_bytes())) if path.exists() else None
        summaries.append((job, s))
    vols = sorted({n for _, s in summaries if s is not None for n in s.cavity_volumes})
    probes = sorted({n for _, s in summaries if s is not None for n in s.probes})
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(
        ["job", *grid, "state", "steps", "load_fraction"]
        + [f"cavity_volume.{n}_mm3" for n in vols]
        + [f"probe.{n}.{c}_mm" for n in probes for c in "xyz"]
    )
    for job, s in summaries:
        row: list[object] = [job.id, *((job.parameters or {}).get(k, "") for k in grid), job.state]
        if s is None or s.n_steps == 0:
            w.writerow(row + [0, ""] + [""] * (len(vols) + 3 * len(probes)))
            continue
        row += [s.n_steps, repr(float(s.load_fraction[-1]))]
        row += [repr(float(s.cavity_volumes[n][-1])) if n in s.cavity_volumes else "" for n in vols]
        for n in probes:
            row += [repr(float(x)) for x in s.probes[n][-1]] if n in s.probes else ["", "", ""]
        w.writerow(row)
    return out.getvalue()
