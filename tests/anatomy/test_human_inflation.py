"""Passive inflation of the human biventricular template with its base valve plane.

The setup of examples/passive_inflation.py's biventricular case (reduced Holzapfel–Ogden of
Jafari 2019, nodal helix fibres, LV 1 kPa / RV 0.5 kPa, the base plane moving in plane, the apex
clamped) on the fitted mesh (152 elements, 2 load steps). It takes minutes on 2 cores (measured
134-225 s at load 18-25), so it is benchmark-marked like the full-size idealised inflations.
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
def test_human_biventricular_inflation_with_valve_plane_converges():
    from shared.physiology.fibres import with_template_fibres
    from shared.templates.anatomical import anatomical
    from solver_service.simulate import run_simulation

    mesh = with_template_fibres(anatomical("biventricular", "human"))
    loads = [("lv_endocardium", 1.0), ("rv_endocardium", 0.5)]
    constraints = example.valve_constraints(mesh, biventricular=True)
    materials = [{"element_set": None, "model": "holzapfel_ogden", "parameters": example.HO}]
    sol = run_simulation(example.request(mesh, loads, constraints, materials, steps=2))
    assert sol.converged
    for cav, v0 in sol.reference_cavity_volumes.items():
        # each cavity fills under its pressure, by less than a factor 2.5 at <= 1 kPa
        assert v0 < sol.cavity_volumes[cav][-1] < 2.5 * v0, cav
    # the base ring moves exactly rigidly in its plane (distances kept to round-off)
    assert example.ring_distortion(mesh, sol, constraints)["base"] < 1e-8
    # Newton ends superlinearly in every step: the last iteration cuts the residual by more than
    # 1000x (measured 4.6e-5 in the first step: 7.3e-5 -> 3.4e-9 from 5.3e3); the absolute
    # r_k+1 <= C r_k^2 of the idealised test depends on the units (C ~ 0.6 here)
    for h in sol.residuals:
        assert h[-1] <= 1e-3 * h[-2], h
    assert np.ravel(sol.newton_iterations).sum() <= 60
