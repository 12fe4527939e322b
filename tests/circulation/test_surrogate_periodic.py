"""The compiled RK4 beats of the 0D surrogate (:func:`~solver_service.circulation.surrogate.rk4_beats`,
:func:`~solver_service.circulation.surrogate.periodic_beat`) against the interpreted R1 RK4 and the
published R1 reference beat (physiology.md §3.1)."""

from __future__ import annotations

import numpy as np
import pytest

from solver_service.circulation import r1
from solver_service.circulation.metrics import loop_work
from solver_service.circulation.parameters import R1Parameters
from solver_service.circulation.surrogate import periodic_beat, rk4_beats


def test_compiled_rk4_is_r1s_rk4():
    """The same scheme, the same operations: agreement to round-off (1e-10 mL over 3 beats)."""
    p = R1Parameters.from_dict({"heart_rate": 60, "rv": {"eact": 0.7}})
    ref = r1.run(p, beats=3, dt=1e-3, scheme="rk4")
    v, pr = rk4_beats(p, r1.initial_state(p).volumes, 3)
    assert np.abs(v - ref.volumes).max() < 1e-10
    assert np.abs(pr[1:] - ref.pressures[1:]).max() < 1e-10
    assert np.allclose(v.sum(axis=1), p.total_volume, rtol=0, atol=1e-9)  # blood is conserved


def test_periodic_beat_is_the_published_reference_beat():
    """§3.1 beat 25 (LSODA 1e-8; RK4 at 1 ms agrees to 0.01 mL): LV 128.9 / 58.3 mL, peak 124.3 mmHg,
    LV work 1027.9 kPa·mL, aortic min 77.7 mmHg. The periodic beat lies 0.0x mL from beat 25 (the
    transient decays x0.64 per beat), within the printed digits."""
    vol, pres, beats = periodic_beat(R1Parameters(), tol_ml=1e-8)
    assert 20 < beats < 200
    assert vol[:, 1].max() == pytest.approx(128.86, abs=0.05)
    assert vol[:, 1].min() == pytest.approx(58.29, abs=0.05)
    assert pres[:, 1].max() == pytest.approx(124.3, abs=0.05)
    assert 0.133322 * loop_work(vol[:, 1], pres[:, 1]) == pytest.approx(1027.9, rel=5e-4)
    assert pres[:, 2].min() == pytest.approx(77.7, abs=0.05)
    # periodic: one more beat from its end returns to the same boundary state
    again, _ = rk4_beats(R1Parameters(), vol[-1], 1)
    assert np.abs(again[-1] - vol[-1]).max() < 1e-8


def test_periodic_beat_reports_no_convergence():
    with pytest.raises(RuntimeError, match="no periodic beat"):
        periodic_beat(R1Parameters(), max_beats=2)
    with pytest.raises(ValueError, match="must divide"):
        rk4_beats(R1Parameters(), np.zeros(8), 1, dt=0.0007)


def test_without_numba_the_same_beats(monkeypatch):
    """The fallback (r1's Python-float RK4) when numba is missing gives the compiled beats."""
    from solver_service.circulation import surrogate

    p = R1Parameters()
    v0 = r1.initial_state(p).volumes
    fast = rk4_beats(p, v0, 2)
    monkeypatch.setattr(surrogate, "_KERNELS", {"beat": None})
    slow = rk4_beats(p, v0, 2)
    assert np.abs(fast[0] - slow[0]).max() < 1e-10 and np.abs(fast[1] - slow[1]).max() < 1e-10
