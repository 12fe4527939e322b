"""ParaView series through meshio: PVD + VTU per state, and XDMF with HDF5 heavy data."""

import meshio
import numpy as np
from numpy.testing import assert_allclose

from shared.documents.mesh_document import LABEL_CODE
from shared.templates import beam
from solver_service.export import export_series, sample_volume


def _states(doc):
    stretched = doc.parameters.copy()
    is_x = doc.parameter_label == LABEL_CODE["x"]
    stretched[is_x, 0] *= 1.5  # x -> 1.5 x, an affine stretch
    stretched[~is_x, 0] *= 1.5
    return [doc.parameters, stretched]


def test_pvd_series_has_the_displacement_of_each_state(tmp_path):
    doc = beam(nx=2, ny=1, nz=1)
    files = export_series(doc, _states(doc), tmp_path / "beam.pvd", times=[0.0, 1.0], resolution=2)
    assert files[0].read_text().count("<DataSet") == 2
    last = meshio.read(files[-1])
    ref = last.points - last.point_data["displacement"]
    assert_allclose(last.point_data["displacement"][:, 0], 0.5 * ref[:, 0], atol=1e-12)
    # 2 elements x 2^3 sub-hexes, welded along the shared face
    assert last.cells_dict["hexahedron"].shape == (16, 8)
    assert last.points.shape[0] == 5 * 3 * 3


def test_xdmf_series_reads_back(tmp_path, monkeypatch):
    # meshio's reader opens the .h5 relative to the working directory (ParaView: to the .xdmf).
    monkeypatch.chdir(tmp_path)
    doc = beam(nx=2, ny=1, nz=1)
    files = export_series(doc, _states(doc), tmp_path / "beam.xdmf", resolution=1)
    assert all(f.exists() for f in files)  # the .h5 sits beside the .xdmf
    with meshio.xdmf.TimeSeriesReader(tmp_path / "beam.xdmf") as reader:
        points, _ = reader.read_points_cells()
        disp = [reader.read_data(k)[1]["displacement"] for k in range(reader.num_steps)]
    assert len(disp) == 2
    assert_allclose(disp[0], 0.0, atol=1e-14)
    assert_allclose(disp[1][:, 0], 0.5 * points[:, 0], atol=1e-12)


def test_sampling_welds_shared_points():
    doc = beam(nx=3, ny=2, nz=1)
    s = sample_volume(doc, resolution=1)
    assert s.element.shape[0] == doc.n_nodes  # resolution 1 samples exactly the nodes
    assert np.unique(s.hexes).size == doc.n_nodes


def test_vtu_series_carries_fibres_and_the_fibre_strain_of_a_uniaxial_stretch(tmp_path):
    """A homogeneous stretch λ along x of a beam whose fibres run along x: E_ff = (λ² − 1)/2."""
    import meshio

    from shared.physiology.fibres import with_frames
    from shared.templates import beam
    from solver_service.export import export_series

    doc = beam(nx=2, ny=1, nz=1)
    frames = np.broadcast_to(np.eye(3), (doc.n_nodes, 3, 3)).copy()
    doc = with_frames(doc, frames)
    lam = 1.1
    stretched = doc.parameters * np.array([lam, 1.0, 1.0])  # x and every derivative scale by λ in x
    files = export_series(doc, [doc.parameters, stretched], tmp_path / "s.pvd", times=[0.0, 0.25])
    assert 'timestep="0.25"' in files[0].read_text()  # seconds, not step numbers
    m = meshio.read(files[2])
    np.testing.assert_allclose(
        m.point_data["fibre"], np.tile([1.0, 0.0, 0.0], (len(m.points), 1)), atol=1e-12
    )
    np.testing.assert_allclose(m.point_data["fibre_strain"], 0.5 * (lam**2 - 1), rtol=1e-10)
