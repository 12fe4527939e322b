"""Passive inflation of the heart templates converges (benchmark: minutes on 2 cores, not in the default run).

Reduced Holzapfel–Ogden (Jafari 2019), nodal helix/atrial fibres, LV 1 kPa, RV/LA/RA 0.5 kPa, base
(BiV) or AV plane (four-chamber) fixed; the requests are those of benchmarks/heart_inflation.py.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.benchmark

_SPEC = importlib.util.spec_from_file_location(
    "heart_inflation", Path(__file__).resolve().parents[2] / "benchmarks" / "heart_inflation.py"
)
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)


@pytest.mark.parametrize("name", ["lv-human", "biventricular", "four-chamber"])
def test_passive_inflation_converges(name):
    from solver_service.simulate import run_simulation

    mesh, loads, fixed, materials = bench.heart(name)
    sol = run_simulation(bench.request(mesh, loads, fixed, materials, steps=4))
    assert sol.converged
    for cav, v0 in sol.reference_cavity_volumes.items():
        # every cavity fills under its pressure (measured: LV 115.6 -> 170.7 mL, RV 128.7 -> 199.7 mL
        # for the BiV; human LV 50.2 -> 76.4 mL), and by less than a factor 2.5 at <= 1 kPa
        assert v0 < sol.cavity_volumes[cav][-1] < 2.5 * v0, cav
