"""``reproduce jafari2019 --anatomy human``: the option's plumbing, no solve.

The beat itself (``--quick`` on the human template, minutes) is
``tests/anatomy/test_human_beat.py`` (benchmark). Here: the refusals are one line before any
solve, the mesh is the stored fit scaled about the base plane to a 49.8 mL LV, and the request
built on it is a valid beat request with the base as the valve plane and a 10-20 % infarct.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.templates.anatomical import anatomical
from solver_service.cli import main
from solver_service.reproduction import human_heart, jafari2019
from solver_service.reproduction.protocol import INFARCT_SET, jafari_request
from solver_service.unloading.unload import cavity_volumes_ml, wall_volume_mm3


@pytest.mark.parametrize(
    ("args", "message"),
    [
        # the human four-chamber heart runs (tests/reproduction/test_human_anatomy_four_chamber.py);
        # each human template has one resolution
        (["--anatomy", "human", "--resolution", "refined"], "four-chamber template has one resolution"),
        (["--anatomy", "human", "--convergence"], "four-chamber template has one resolution"),
        (["--anatomy", "human", "--mesh", "biventricular", "--resolution", "refined"], "one resolution"),
        (["--anatomy", "human", "--mesh", "biventricular", "--convergence"], "one resolution"),
    ],
)
def test_human_anatomy_refusals(tmp_path, capsys, args, message):
    rc = main(["reproduce", "jafari2019", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_library_refuses_before_any_solve(tmp_path):
    opts = jafari2019.Options(
        out=tmp_path / "o", mesh="biventricular", anatomy="human", quick=True, resolution="draft"
    )
    with pytest.raises(DocumentError, match="biventricular template has one resolution"):
        jafari2019.reproduce(opts)
    with pytest.raises(DocumentError, match="anatomy"):
        jafari2019.heart_mesh("biventricular", "coarse", "unloaded", "martian")
    opts = jafari2019.Options(out=tmp_path / "o", mesh="biventricular", anatomy="human", convergence=True)
    with pytest.raises(RuntimeError, match="no refinement"):
        jafari2019.finer_resolution(opts)


def test_human_unloaded_mesh_is_the_fit_scaled():
    ed = anatomical("biventricular", "human")
    mesh = jafari2019.heart_mesh("biventricular", "coarse", "unloaded", "human")
    s = mesh.metadata["anatomy"]["scale"]
    # --geometry ed: the stored fit itself
    ed_run = jafari2019.heart_mesh("biventricular", "coarse", "ed", "human")
    np.testing.assert_array_equal(ed_run.parameters, ed.parameters)
    assert "scale" not in ed_run.metadata["anatomy"]
    assert mesh.n_elements == ed.n_elements == 152
    # the subdivision is linear in the control nodes, so the derived mesh is the ED one times s
    # (element values: positions and scaled derivatives; the stored derivatives are per-arc-length
    # with separate scale factors) up to round-off; volumes go as s**3 in every cavity and the wall
    np.testing.assert_allclose(mesh.element_values(), s * ed.element_values(), rtol=0, atol=1e-9)
    v, v_ed = cavity_volumes_ml(mesh), cavity_volumes_ml(ed)
    assert v["lv"] == pytest.approx(human_heart.HUMAN_UNLOADED_LV_ML, rel=1e-12)
    assert v["rv"] / v_ed["rv"] == pytest.approx(s**3, rel=1e-10)
    assert wall_volume_mm3(mesh) / wall_volume_mm3(ed) == pytest.approx(s**3, rel=1e-10)
    assert 0.69 < s < 0.71  # (49.8 / 145.47) ** (1/3)
    # scaled about the origin: the base plane z = 0 (the beat's valve plane) stays the top
    for m in (mesh, ed):
        at = m.parameter_label == 0  # nodal positions ("x")
        z = m.parameters[at, 2]
        on_base = np.isin(m.parameter_node[at], m.node_sets["base"])
        assert z.max() == pytest.approx(0.0, abs=1e-6)
        np.testing.assert_allclose(z[on_base], 0.0, atol=1e-6)
    assert mesh.node_fields["fibre_frame"].shape[0] == mesh.n_nodes  # the template rule's fibres


def test_human_request():
    opts = jafari2019.Options(out=Path("unused"), mesh="biventricular", anatomy="human")
    mesh, region, info = jafari2019.prepare(opts)
    assert 0.10 < region["fraction"] < 0.20 and region["source"].startswith("grown")
    assert info["volumes_ml"]["lv_unloaded_ml"] == pytest.approx(49.8, rel=1e-9)
    req = jafari_request(mesh, beats=1, infarct_set=INFARCT_SET, fit="first-beat")
    SimulationRequest.from_dict(req)  # validated as the worker does
    (fixed,) = req["constraints"]
    assert fixed["face_set"] == "base" and fixed["components"] == [0, 1, 2]
    assert set(req["mesh"]["cavities"]) == {"lv", "rv"}
    idealised, _, _ = jafari2019.prepare(
        jafari2019.Options(out=Path("unused"), mesh="biventricular", anatomy="idealised")
    )
    assert idealised.n_elements == 108 and mesh.digest() != idealised.digest()
