"""Per-beat metrics and loop work (physiology.md §5.1) on exact loops; activation φ(t) (§3.1)."""

from __future__ import annotations

import numpy as np
import pytest

from solver_service.circulation.activation import activation
from solver_service.circulation.metrics import (
    MMHG_TO_KPA,
    beat_slices,
    chamber_metrics,
    loop_work,
    time_mean,
)


def test_rectangle_loop_work_is_its_area_and_sign_follows_direction():
    # Counter-clockwise in (V, p): fill at 10 mmHg from 50 to 120 mL, isovolumic rise to 100,
    # eject at 100 back to 50 mL, isovolumic fall. W = −∮ p dV = 90 mmHg × 70 mL, exact for a
    # polygon with the trapezoid rule.
    v = np.array([50.0, 120.0, 120.0, 50.0, 50.0])
    p = np.array([10.0, 10.0, 100.0, 100.0, 10.0])
    assert loop_work(v, p) == pytest.approx(90 * 70, rel=1e-14)
    assert loop_work(v[::-1], p[::-1]) == pytest.approx(-90 * 70, rel=1e-14)
    # The closing segment is added when the last sample is not the first one again.
    assert loop_work(v[:-1], p[:-1]) == pytest.approx(90 * 70, rel=1e-14)


def test_ellipse_loop_work_converges_to_its_area_at_second_order():
    errors = []
    for n in (64, 128, 256):
        s = np.linspace(0.0, 2 * np.pi, n + 1)
        v, p = 90 + 35 * np.cos(s), 60 + 50 * np.sin(s)  # counter-clockwise
        errors.append(abs(loop_work(v, p) / (np.pi * 35 * 50) - 1))
    # Polygon area of an inscribed n-gon: 1 − sin(2π/n)/(2π/n) ≈ (2π/n)²/6.
    assert errors[0] == pytest.approx((2 * np.pi / 64) ** 2 / 6, rel=1e-2)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=1e-2)


def test_chamber_metrics_in_kpa_and_mmhg():
    s = np.linspace(0.0, 2 * np.pi, 401)
    v, p = 90 + 35 * np.cos(s), 60 + 50 * np.sin(s)
    a = chamber_metrics(v, p)
    b = chamber_metrics(v, p * MMHG_TO_KPA, pressure_unit="kPa")
    assert a.edv == 125.0 and a.esv == pytest.approx(55.0, rel=1e-12)
    assert a.sv == pytest.approx(70.0) and a.ef == pytest.approx(70 / 125)
    assert a.edp == pytest.approx(60.0)  # p at the sample of max V (s = 0)
    assert a.peak_pressure == pytest.approx(110.0, rel=1e-6)
    assert b.work_mmhg_ml == pytest.approx(a.work_mmhg_ml, rel=1e-12)
    assert a.work_kpa_ml == pytest.approx(a.work_mmhg_ml * 0.133322, rel=1e-14)
    with pytest.raises(ValueError, match="pressure_unit"):
        chamber_metrics(v, p, pressure_unit="Pa")


def test_beat_slices_on_non_uniform_times():
    t = np.concatenate([np.linspace(0, 0.4, 401), np.linspace(0.41, 0.8, 40), np.linspace(0.802, 2.0, 600)])
    sl = beat_slices(t, 0.8)
    assert len(sl) == 2  # [0, 0.8], [0.8, 1.6]; [1.6, 2.4] is incomplete
    assert t[sl[0]][0] == 0.0 and t[sl[0]][-1] == pytest.approx(0.8)
    assert t[sl[1]][0] == pytest.approx(0.8) and t[sl[1]][-1] <= 1.6 + 1e-12
    assert time_mean(np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0, 2.0])) == pytest.approx(5 / 3)


def test_activation_pulse():
    T = 0.8
    # Rise, peak at TC, fall to 0 at TC + TR, zero after, periodic; onset −0.12 s wraps to 0.68 s.
    assert activation(0.0, 0.0, 0.3, 0.15, T) == 0.0
    assert activation(0.15, 0.0, 0.3, 0.15, T) == pytest.approx(0.5)
    assert activation(0.3, 0.0, 0.3, 0.15, T) == pytest.approx(1.0)
    assert activation(0.375, 0.0, 0.3, 0.15, T) == pytest.approx(0.5)
    assert activation(0.45, 0.0, 0.3, 0.15, T) == pytest.approx(0.0, abs=1e-15)
    assert activation(0.6, 0.0, 0.3, 0.15, T) == 0.0
    t = np.linspace(0, 3 * T, 2401)
    phi = activation(t, -0.12, 0.1, 0.1, T)
    np.testing.assert_allclose(phi, activation(t + T, -0.12, 0.1, 0.1, T), atol=1e-12)
    assert activation(0.68 + 0.1, -0.12, 0.1, 0.1, T) == pytest.approx(1.0)
    assert np.max(np.abs(np.diff(phi))) < 0.05  # continuous: no jump at the phase boundaries
