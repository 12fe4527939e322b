"""The calibration's periodic 0D beat by Anderson-accelerated shooting
(:mod:`solver_service.reproduction.calibrate_periodic`) against plain beat iteration.

Both stop on the same criterion (every boundary volume within ``tol`` mL after one beat), so both
beats lie within about ``tol``/(1 − ρ) of the same periodic orbit, ρ the slowest mode's rate per
beat (≤ 0.99 here: plain iteration took up to 330 beats to 1e-9 mL). At tol 1e-10 mL that is
≤ 1e-8 mL on compartments of 50–3000 mL; 1e-7 mL and 1e-8 relative on the row leave a margin of
ten over it.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver_service.circulation.chamber_law import ChamberLaw
from solver_service.circulation.parameters import R1Parameters
from solver_service.circulation.surrogate import periodic_beat, stable_dt
from solver_service.reproduction.calibrate import row_of_beat, scaled_laws, with_fitted
from solver_service.reproduction.calibrate_periodic import anderson_periodic_beat
from solver_service.reproduction.protocol import CIRCULATION

KLOTZ = {  # the draft FE heart's fitted laws (tests/reproduction/test_calibrate.py)
    "lv": ChamberLaw(pc=6.96, pk=10.36, pb=0.2705, vref=82.42, ees=19.13, ves=32.32),
    "rv": ChamberLaw(pc=0.90, pk=7.40, pb=0.0879, vref=90.04, ees=4.035, ves=35.96),
}
TOL = 1e-10


@pytest.mark.parametrize(
    ("circ", "laws"),
    [
        ({}, None),  # R1's own elastance heart
        ({"sv": {"compliance": 5.0}, "pv": {"compliance": 40.0}}, "klotz"),  # the envelope's corner
        ({"sv": {"compliance": 110.0}, "pv": {"compliance": 5.0}}, "klotz"),
    ],
)
def test_anderson_periodic_beat_is_the_plain_iterations_beat_in_far_fewer_beats(circ, laws):
    params = R1Parameters.from_dict({**CIRCULATION, **circ})
    fitted = None
    if laws == "klotz":
        x = {"r_sys": 0.65, "c_sa": 1.5, "stressed_volume": 1600.0, "r_pul": 0.40}
        params, fitted = with_fitted(params, x), scaled_laws(KLOTZ, 1.115)
    dt = stable_dt(params, fitted)
    va, pa, na = periodic_beat(params, None, TOL, 4000, dt, fitted)
    vb, pb, nb = anderson_periodic_beat(params, None, TOL, 4000, dt, fitted)
    assert np.max(np.abs(vb[-1] - vb[0])) < TOL  # the returned beat is periodic itself
    assert np.max(np.abs(va - vb)) < 1e-7
    ra, rb = row_of_beat(va, pa), row_of_beat(vb, pb)
    for k in ra:
        assert rb[k] == pytest.approx(ra[k], rel=1e-8), k
    assert na >= 4 * nb, (na, nb)  # measured: 160-330 plain beats against 15-16


def test_anderson_periodic_beat_reports_no_periodic_state():
    params = R1Parameters.from_dict(CIRCULATION)
    with pytest.raises(RuntimeError, match="no periodic beat"):
        anderson_periodic_beat(params, None, 1e-12, 3, 1e-3)
