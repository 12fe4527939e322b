"""Passive inflation of the human four-chamber template with its valve planes.

The four-chamber setup of examples/passive_inflation.py (reduced Holzapfel–Ogden of Jafari 2019,
atria twice as stiff, nodal fibres of the four-chamber rule, LV 1 kPa, RV/LA/RA 0.5 kPa, the
veins moving in their planes) on the fitted human mesh (226 elements, the RA as its own dome,
2 load steps). Its mitral and aortic rings share the curtain's nodes, and its tricuspid and
pulmonary rings the crista's, so the rigid AV rings are the mitral and tricuspid node sets, which
hold those shared nodes (the aortic and pulmonary rims' other nodes are left free). Up to minutes on
2 cores (measured 202 s at load 25 on an earlier fit; 32 s at load 3.5 on the
fit stored now, with the kernels cached), so benchmark-marked.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_SPEC = importlib.util.spec_from_file_location(
    "passive_inflation", Path(__file__).resolve().parents[2] / "examples" / "passive_inflation.py"
)
example = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(example)


@pytest.mark.benchmark
def test_human_four_chamber_inflation_with_valve_planes_converges():
    from shared.physiology.fibres import with_template_fibres
    from shared.templates.anatomical import anatomical
    from solver_service.simulate import run_simulation

    mesh = with_template_fibres(anatomical("four-chamber", "human"))
    loads = [
        ("lv_endocardium", 1.0),
        ("rv_endocardium", 0.5),
        ("la_endocardium", 0.5),
        ("ra_endocardium", 0.5),
    ]
    materials = [
        {"element_set": s, "model": "holzapfel_ogden", "parameters": example.HO} for s in ("LV", "RV")
    ]
    materials += [
        {"element_set": s, "model": "holzapfel_ogden", "parameters": example.ATRIAL_HO} for s in ("LA", "RA")
    ]
    constraints = [
        {"type": "valve_plane", "node_set": s, "motion": "rigid"}
        for s in ("mitral_annulus", "tricuspid_annulus")
    ]
    constraints += [{"type": "valve_plane", "node_set": s, "motion": "in_plane"} for s in example.VEINS]
    sol = run_simulation(example.request(mesh, loads, constraints, materials, steps=2))
    assert sol.converged
    for cav, v0 in sol.reference_cavity_volumes.items():
        # each cavity fills under its pressure, by less than a factor 2.5 at <= 1 kPa (measured
        # LV 141.8 -> 218.0, RV 125.5 -> 203.4, LA 46.8 -> 60.8, RA 47.8 -> 59.3 mL)
        assert v0 < sol.cavity_volumes[cav][-1] < 2.5 * v0, cav
    # every ring moves exactly rigidly (in plane for the veins): distances kept to round-off
    # (measured <= 1.4e-14 mm) although the AV rings turn (11-13 degrees on the fit stored before)
    assert max(example.ring_distortion(mesh, sol, constraints).values()) < 1e-8
    # Newton ends superlinearly in every step (measured last ratios 3.6e-6 .. 7.3e-5)
    for h in sol.residuals:
        assert h[-1] <= 1e-3 * h[-2], h
    assert (
        np.ravel(sol.newton_iterations).sum() <= 60
    )  # measured 36 (17 + 9 + 10; 30 and 39 on the fits before)
