"""The Lumens gate, scale and parameters (physiology.md §2.1–§2.3), checked on the kernel.

σ_f = σ_act·s·C·(Lsc − Lsc0)·(Ls − Lsc)/Lse_iso is on where the *contractile element* is longer
than Lsc0 (Lsc_{n+1} > Lsc0), not where the sarcomere is (Ls > Lsc0): the series element
Ls − Lsc is ~Lse_iso long, so the two gates differ on a band Lsc0 < Ls < Lsc0 + Lse_iso and during
fast stretches. Here the stress is compared with the closed form written out from §2.1/§2.3 on
points that straddle both gates; the contractility scale (0.1 in an infarct, §2.6) must scale the
stress and its tangent exactly and leave the history alone; and every parameter of
:class:`LumensParameters` must change the twitch (a parameter silently unused is a bug).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from solver_service.mechanics.lumens import LumensParameters, LumensState, active_fibre_stress, update


def _closed_form(lsc_n, c_next, ls, dt, p, scale):
    """§2.3's exact Lsc update and §2.1's stress, gated on Lsc_{n+1}."""
    rho = np.exp(-p.v_max * dt / p.lse_iso)
    lsc = (ls - p.lse_iso) + (lsc_n - ls + p.lse_iso) * rho
    k = p.sigma_act * p.sigma_scale * scale * c_next / p.lse_iso
    return lsc, np.where(lsc > p.lsc0, k * (lsc - p.lsc0) * (ls - lsc), 0.0)


def test_the_gate_is_on_the_contractile_element_not_the_sarcomere():
    p = LumensParameters()
    # Ls above Lsc0 while Lsc stays below it: a sarcomere stretched quickly from a short state
    lsc_n = np.array([1.40, 1.45, 1.48])
    ls = np.array([1.60, 1.56, 1.53])
    lsc, _, sigma, dsigma = update(lsc_n, np.full(3, 1.5), 0.1, 1e-3, ls, p)
    assert np.all(ls > p.lsc0) and np.all(lsc < p.lsc0)
    np.testing.assert_array_equal(sigma, 0.0)
    np.testing.assert_array_equal(dsigma, 0.0)


@pytest.mark.parametrize("dt", [1e-3, 5e-3])
def test_stress_across_the_gates_is_the_closed_form(dt):
    rng = np.random.default_rng(11)
    n = 400
    p = LumensParameters(sigma_scale=0.7)
    lsc_n = rng.uniform(1.40, 1.62, n)
    ls = lsc_n + rng.uniform(-0.02, 0.10, n)
    c_n = rng.uniform(0.02, 2.0, n)
    t = rng.uniform(0.0, 0.5, n)
    scale = rng.choice([1.0, 0.1], n)
    lsc, c, sigma, _ = update(lsc_n, c_n, t, dt, ls, p, scale)
    want_lsc, want = _closed_form(lsc_n, c, ls, dt, p, scale)
    np.testing.assert_allclose(lsc, want_lsc, rtol=1e-14)
    # the same arithmetic in another order: round-off only
    np.testing.assert_allclose(sigma, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    on_lsc, on_ls = lsc > p.lsc0, ls > p.lsc0
    assert np.sum(on_ls & ~on_lsc) > 20 and np.sum(on_lsc) > 50 and np.sum(~on_ls) > 20


def test_the_contractility_scale_multiplies_stress_and_tangent_and_leaves_the_history():
    rng = np.random.default_rng(2)
    n = 50
    p = LumensParameters()
    i4 = rng.uniform(0.95, 1.3, n)
    ls = p.ls_ref * np.sqrt(i4)
    state = LumensState(ls - rng.uniform(0.0, 0.06, n), rng.uniform(0.5, 2.0, n))
    t = rng.uniform(0.05, 0.4, n)
    healthy = active_fibre_stress(i4, state, t, 1e-3, p, 1.0)
    scale = np.where(np.arange(n) % 2 == 0, 0.1, 1.0)  # every other point infarcted
    sick = active_fibre_stress(i4, state, t, 1e-3, p, scale)
    assert np.abs(healthy[1]).max() > 10.0  # kPa: the points are contracting
    np.testing.assert_allclose(sick[1], scale * healthy[1], rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(sick[2], scale * healthy[2], rtol=1e-14, atol=0.0)
    np.testing.assert_array_equal(sick[0].lsc, healthy[0].lsc)
    np.testing.assert_array_equal(sick[0].c, healthy[0].c)


def _twitch(p: LumensParameters, dt: float = 1e-3) -> np.ndarray:
    """σ_f (kPa) of a twitch from rest over 0.6 s while the fibre shortens from stretch 1.12 to 1.0
    (a shortening twitch, so that the contractile element's velocity v_max matters too)."""
    stretch = np.linspace(1.12, 1.0, 600)
    state = LumensState(np.array([p.ls_ref * stretch[0] - p.lse_iso]), np.array([p.c_rest]))
    out = []
    for k in range(600):
        state, s, _ = active_fibre_stress(np.array([stretch[k] ** 2]), state, k * dt, dt, p)
        out.append(s[0])
    return np.array(out)


@pytest.mark.parametrize(
    "name", [f.name for f in dataclasses.fields(LumensParameters) if f.name != "c_update"]
)
def test_every_parameter_changes_the_twitch(name):
    base = LumensParameters()
    value = getattr(base, name)
    changed = dataclasses.replace(base, **{name: value * 1.1 if value else 0.05})
    a, b = _twitch(base), _twitch(changed)
    assert np.abs(a).max() > 10.0
    # a 10 % change moves the peak-normalised twitch by 0.1 % (C_rest) to 50 % (Ls_ref): far above
    # the round-off of 600 steps (~1e-13), so 2e-4 separates "used" from "silently unused"
    assert np.abs(a - b).max() > 2e-4 * np.abs(a).max(), name
    modes = _twitch(dataclasses.replace(base, c_update="exact"))
    assert np.abs(a - modes).max() > 1e-3 * np.abs(a).max()
