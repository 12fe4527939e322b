"""The biventricular mesh fitted to the HuBMAP ventricles (solver_service/anatomy/hubmap_fit.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.documents import document_files
from shared.modelling.surface_target import SurfaceTarget
from shared.subdivision.derive import derive
from solver_service.anatomy.hubmap_fit import fit_hubmap_biventricular, rv_layout, start_control

VENTRICLES = Path(__file__).resolve().parents[1] / "data" / "anatomy" / "hubmap_male_ventricles.npz"


def _target() -> SurfaceTarget:
    return SurfaceTarget.from_dict(document_files.load(VENTRICLES))


def test_rv_layout_and_start():
    # measured off the sections (docs/anatomy.md): the RV cavity spans about -47..+60 degrees
    # round the LV axis at mid-ventricle and reaches ~30 mm past the septum; the start sized
    # from them is a valid mesh (the fit's quality floor needs a start above it)
    t = _target()
    rv = rv_layout(t)
    assert 45.0 < rv["rv_half_angle"] < 65.0
    assert 0.0 < rv["rv_centre_deg"] < 15.0
    assert 20.0 < rv["rv_depth"] < 40.0
    _, quality = derive(start_control(t))
    assert float(np.min(quality.min_scaled_jacobian)) >= 0.2


@pytest.mark.benchmark
def test_fit_meets_the_bar_on_the_lv():
    # about 30 s CPU (2 busy cores: 60 s). The LV endocardium meets the bar (RMS <= 1 mm,
    # max <= 3 mm) and every element stays at scaled Jacobian >= 0.2; the RV and the epicardium
    # do not (docs/anatomy.md: the planar base against the RV's low inlet, the trabeculae), so
    # they are held to what the fit gives now plus 20 %, to catch a regression
    result = fit_hubmap_biventricular(_target())
    d = result.control.metadata["anatomy"]["distances_mm"]
    assert d["lv_endocardium"]["rms"] <= 1.0 and d["lv_endocardium"]["max"] <= 3.0
    assert d["rv_endocardium"]["rms"] <= 1.2 * 2.12 and d["epicardium"]["rms"] <= 1.2 * 0.98
    assert float(np.min(result.quality.min_scaled_jacobian)) >= 0.2


def test_four_chamber_start_on_the_mitral_leaflets():
    # the thin-plate warp is exact at its landmarks: the start's mitral ring is centred on the
    # leaflets' centre and has the capped radius (16 mm); the start derives with no element inverted
    # (its minimum scaled Jacobian is 0.19, just under the floor the fit keeps the rest above)
    from solver_service.anatomy.hubmap_fit import MITRAL_RADIUS_MM, four_chamber_start

    t = SurfaceTarget.from_dict(document_files.load(VENTRICLES.parent / "hubmap_male_heart.npz"))
    start = four_chamber_start(t)
    Q = start.nodes[start.node_sets["mitral_annulus"]]
    centre = np.array(t.metadata["valve_rings_mm"]["mitral_valve"]["centre"][:2])
    np.testing.assert_allclose(Q[:, :2].mean(axis=0), centre, atol=1e-6)
    radius = np.linalg.norm(Q[:, :2] - centre, axis=1).mean()
    assert radius == pytest.approx(
        min(MITRAL_RADIUS_MM, t.metadata["valve_rings_mm"]["mitral_valve"]["radius"])
    )
    _, quality = derive(start)
    assert quality.ok and float(np.min(quality.min_scaled_jacobian)) > 0.15
