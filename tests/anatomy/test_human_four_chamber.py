"""The human four-chamber template: the valve-ring layout fitted to scaffoldmaker's "3D Heart 1"."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from shared.documents.mesh_summary import mesh_summary
from shared.modelling.surface_target import surface_distances
from shared.physiology.fibres import with_template_fibres
from shared.subdivision.derive import derive
from shared.templates.anatomical import anatomical, anatomical_control
from shared.templates.anatomical_four_chamber import anatomical_four_chamber_control

SURFACES = ("lv_endocardium", "rv_endocardium", "la_endocardium", "ra_endocardium", "epicardium")


@pytest.fixture(scope="module")
def target():
    pytest.importorskip("scaffoldmaker")
    from solver_service.anatomy.scaffold_target import four_chamber_target

    return four_chamber_target()


def test_derives_fast_with_valid_hexes_and_the_layout_sets():
    control = anatomical_control("four-chamber", "human")
    t0 = time.perf_counter()
    mesh, quality = derive(control)
    seconds = time.perf_counter() - t0
    assert seconds < 2.0, seconds  # the bar (measured 0.2 s at load 3)
    assert quality.ok and float(np.min(quality.min_scaled_jacobian)) >= 0.2  # the bar
    # the fit moved nodes only: the layout's hexes and sets (the RA as its own dome)
    assert control.metadata["template"]["ra"] == "dome"
    layout = anatomical_four_chamber_control(ra="dome")
    np.testing.assert_array_equal(control.hexes, layout.hexes)
    for kind in ("face_sets", "node_sets", "element_sets"):
        assert getattr(control, kind).keys() == getattr(layout, kind).keys(), kind
    assert control.cavities == layout.cavities
    # the AV plane stayed the plane z = 0, as the valve planes need
    assert np.abs(control.nodes[control.node_sets["av_plane"], 2]).max() == 0.0
    doc = with_template_fibres(mesh)
    f = doc.node_fields["fibre_frame"]
    assert f.shape == (mesh.n_nodes, 3, 3) and np.allclose(np.einsum("nij,nik->njk", f, f), np.eye(3))
    assert np.linalg.det(f).min() > 0


def test_cavities_are_adult_sized_and_the_aha_sets_are_there():
    """Cavities near the target's (measured: LV 141.8, RV 125.5, LA 46.8, RA 47.8 mL against
    146.0, 124.5, 49.7, 54.3): the LV and LA within 10 %, the RV within 15 % (1 % over; 4 % under
    on the fit stored before, 11 % on the dome fit before it: its outflow side ends at the free
    pulmonary top) and the RA within 25 % (12 % under, 16 % on the fit before: the dome covers
    the target's RA less far round than the sheet did, target -> surface RMS 4.8 mm; the sheet
    fit stored before had it within 1 %, docs/anatomy.md); every element in one chamber, the
    AHA-like LV regions non-empty."""
    mesh = anatomical("four-chamber", "human")
    s = mesh_summary(mesh)
    v = {c: x / 1e3 for c, x in s["cavities_mm3"].items()}
    target_ml = {"lv": 146.0, "rv": 124.5, "la": 49.7, "ra": 54.3}  # the target's, docs/anatomy.md
    within = {"lv": 0.10, "rv": 0.15, "la": 0.10, "ra": 0.25}
    for c, want in target_ml.items():
        assert abs(v[c] - want) < within[c] * want, (c, v[c])
    es = mesh.element_sets
    chambers = np.concatenate([es[c] for c in ("LV", "RV", "LA", "RA")])
    assert chambers.size == np.unique(chambers).size == mesh.n_elements
    for region in ("basal_anterior", "mid_septal", "apical_lateral", "rv_basal"):
        assert es[region].size > 0, region


def test_stored_distances_are_reproduced_on_a_regenerated_target(target):
    """The stored ``metadata.anatomy.distances_mm`` are what ``info --against`` measures on the
    target regenerated with scaffoldmaker, to 1e-3 mm (the nodes are stored to 0.1 µm). They do
    not meet the issue's goal on every surface (RMS <= 1 mm: all but the RA's 1.125 do): the
    bound here is the fit's own result, so that a worse fit fails, with the overall RMS under
    0.85 mm (the stored fit's 0.843; the fits stored before it 1.524, 1.630, the sheet fit 2.20)."""
    mesh = anatomical("four-chamber", "human")
    d = surface_distances(mesh, target, names=list(SURFACES))
    stored = mesh.metadata["anatomy"]["distances_mm"]
    for name, v in d.items():
        for key in ("rms", "max", "rms_back", "max_back"):
            assert abs(v[key] - stored[name][key]) < 1e-3, (name, key, v[key], stored[name][key])
    n = np.array([d[k]["points"] for k in SURFACES])
    overall = float(np.sqrt(np.sum(n * np.array([d[k]["rms"] ** 2 for k in SURFACES])) / n.sum()))
    assert overall < 0.85, overall  # 0.843 mm; the fits stored before this one: 1.524, 1.63, 2.20, 2.48


def test_cli_template_four_chamber_human(tmp_path):
    out = tmp_path / "h4.json"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "solver_service",
            "template",
            "four-chamber",
            "--anatomy",
            "human",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert doc["metadata"]["template"]["name"] == "four-chamber"
    assert "distances_mm" in doc["metadata"]["anatomy"]
    cmd = [sys.executable, "-m", "solver_service", "template", "four-chamber", "--anatomy", "human"]
    p = subprocess.run(
        [*cmd, "-o", "k=5", "--out", str(tmp_path / "x.json")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 2 and "fixed resolution" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.benchmark
def test_the_fits_defaults_give_the_stored_file(target):
    """``fit_four_chamber``'s defaults (what ``anatomy fit --heart four-chamber`` runs) give the
    stored control mesh: the same nodes to 1e-3 mm and the same stored distances (the nodes are
    rounded to 0.1 µm, so a run on another BLAS may differ in the last digits; the fit is
    deterministic on one machine: the CLI and this test gave the same file). 5-8 min on 2 cores
    (the constrained fit of session 12: 6.5 min wall at load 2 by the CLI, 328 s inside pytest at
    load 2-3, 479 s at load 4-5; fit_four_chamber keeps BLAS on one thread)."""
    from solver_service.anatomy.four_chamber_fit import fit_four_chamber

    stored = anatomical_control("four-chamber", "human")
    fitted = fit_four_chamber(target).control
    assert np.abs(fitted.nodes - stored.nodes).max() < 1e-3
    assert fitted.metadata["template"]["fit"] == stored.metadata["template"]["fit"]
    assert fitted.metadata["anatomy"]["distances_mm"] == stored.metadata["anatomy"]["distances_mm"]
