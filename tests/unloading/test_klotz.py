"""Klotz EDPVR against physiology.md §4.1's reference table and its defining properties."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from solver_service.unloading import klotz_edpvr
from solver_service.unloading.klotz import AN

# §4.1: (EDV mL, EDP mmHg) -> V0 (mL), V30 (mL), β, P at 1.1·EDV on the normalised curve (mmHg).
# Printed to 0.01 mL / 1e-4 / 0.01 mmHg: the tolerances are half a printed unit.
TABLE = [
    (120, 8, 66.24, 150.64, 5.8124, 13.95),
    (120, 10, 64.80, 144.73, 5.8630, 17.21),
    (150, 12, 79.20, 175.17, 5.9078, 20.39),
    (90, 8, 49.68, 112.98, 5.8124, 13.95),
]


@pytest.mark.parametrize(("edv", "edp", "v0", "v30", "beta", "p11"), TABLE)
def test_reference_table(edv, edp, v0, v30, beta, p11):
    k = klotz_edpvr(edv, edp)
    assert k.v0 == pytest.approx(v0, abs=0.005)
    assert k.v30 == pytest.approx(v30, abs=0.005)
    assert k.beta == pytest.approx(beta, abs=5e-5)
    assert float(k.pressure(1.1 * edv)) == pytest.approx(p11, abs=0.005)


@pytest.mark.parametrize(("edv", "edp"), [(120, 8), (90, 20), (150, 25), (140, 30)])
def test_curves_pass_through_their_defining_points(edv, edp):
    k = klotz_edpvr(edv, edp)
    assert float(k.pressure(edv)) == pytest.approx(edp, rel=1e-12)
    # At V30 the normalised volume is 1, so P = An = 27.78 mmHg: §4.1's "passes through (V30, 30)"
    # holds only approximately (Klotz's An is a fit constant, not 30).
    assert float(k.pressure(k.v30)) == pytest.approx(AN, rel=1e-12)
    assert float(k.pressure(k.v0)) == 0.0
    assert float(k.volume(edp)) == pytest.approx(edv, rel=1e-12)
    # Power law: through (EDV, EDP) in both branches; through (V30, 30) for EDP ≤ 22, through
    # (V15, 15) with V15 = 0.8(V30 − V0) + V0 above.
    assert float(k.power_law_pressure(edv)) == pytest.approx(edp, rel=1e-12)
    if edp <= 22:
        assert float(k.power_law_pressure(k.v30)) == pytest.approx(30.0, rel=1e-12)
    else:
        assert float(k.power_law_pressure(0.8 * (k.v30 - k.v0) + k.v0)) == pytest.approx(15.0, rel=1e-12)
    v = np.linspace(k.v0, 1.2 * edv, 50)
    assert np.all(np.diff(k.pressure(v)) > 0)


def test_paper_back_calculation():
    # §4.1 "Back-calculation for the paper": LV V0 = 49 mL at EDP 8 / 10 / 12 -> EDV 88.8 / 90.7 / 92.8 mL.
    for edp, edv in ((8, 88.8), (10, 90.7), (12, 92.8)):
        assert klotz_edpvr(edv, edp).v0 == pytest.approx(49.0, abs=0.05)


def test_bad_input_names_the_field():
    with pytest.raises(DocumentError, match=r"lv\.edv"):
        klotz_edpvr(-1.0, 8.0, path="lv")
    with pytest.raises(DocumentError, match="edp"):
        klotz_edpvr(120.0, 0.0)
    with pytest.raises(DocumentError, match="edp"):
        klotz_edpvr(120.0, float("nan"))
    with pytest.raises(ValueError, match="non-negative"):
        klotz_edpvr(120.0, 8.0).volume(-1.0)
